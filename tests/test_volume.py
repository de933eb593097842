"""Volumes: NIfTI frames, label tables, the 3-D configuration space and its fields."""

import math

import nibabel as nib
import numpy as np
import pytest

from stingnlp.errors import InputError
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.probe import Probe
from stingnlp.volume import ASEG_TABLE, Volume, apply_labels, check_affine, load_label_table

#: Trilinear clearance against the exact distance: the field is exact at voxel centres
#: and 1-Lipschitz between them, so half a voxel diagonal bounds the error; at the
#: centres it is float32-exact.
CENTRE_TOL = 1e-4


def _rot(ax, ang):
    c, s = math.cos(ang), math.sin(ang)
    R = np.eye(3)
    i, j = [k for k in range(3) if k != ax]
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _ball_volume(shape=(40, 36, 30), spacing=(1.0, 1.2, 1.5), R=None, radius=5.0):
    """Free box, one avoid voxel at the centre, avoid outside; affine with rotation R."""
    data = np.zeros(shape, np.uint8)
    c = tuple(n // 2 for n in shape)
    data[c] = 255
    A = np.eye(4)
    A[:3, :3] = (R if R is not None else np.eye(3)) * np.asarray(spacing)
    A[:3, 3] = [-10.0, 20.0, 5.0]
    return Volume.from_array(data, A, probe_diameter=2.0), c


def test_frames_round_trip_with_rotation_and_anisotropy():
    R = _rot(2, 0.3) @ _rot(0, -0.7)
    vol, c = _ball_volume(R=R)
    ijk = np.array([[0, 0, 0], [3.5, 2.0, 7.25], list(c)])
    xyz = vol.voxel_to_world(ijk)
    assert np.allclose(vol.world_to_voxel(xyz), ijk, atol=1e-12)
    assert np.allclose(vol.spacing, [1.0, 1.2, 1.5])
    assert np.allclose(np.linalg.norm(xyz[1] - xyz[0]), np.linalg.norm(ijk[1] * [1.0, 1.2, 1.5]))
    lo, hi = vol.bounds
    assert vol.inside(xyz).all() and np.all(xyz >= lo) and np.all(xyz <= hi)
    assert not vol.inside(hi + 1.0)


def test_clearance_is_exact_distance_in_mm_under_rotation():
    """clearance = |x − avoid centre| − half the smallest spacing − probe radius, in mm,
    whatever the rotation and spacing (the avoid voxel is a point-like obstacle)."""
    R = _rot(1, 0.4) @ _rot(2, 1.1)
    vol, c = _ball_volume(R=R)
    centre = vol.voxel_to_world(np.array(c, float))
    ijk = np.array([[c[0] + 3, c[1], c[2]], [c[0], c[1] - 2, c[2] + 1], [c[0] + 1, c[1] + 1, c[2] + 1]])
    xyz = vol.voxel_to_world(ijk)
    want = np.linalg.norm(xyz - centre, axis=1) - 0.5 * 1.0 - 1.0
    assert np.allclose(vol.clearance(xyz), want, atol=CENTRE_TOL)
    # the avoid voxel itself and everything outside the box are obstacles
    assert vol.clearance(centre) < 0 and vol.in_avoid(centre)
    far = vol.voxel_to_world(np.array([-30.0, 5, 5]))
    assert vol.clearance(far) < -20 and vol.in_avoid(far) and vol.risk(far) == 1.0


def test_dilation_radius_in_mm_on_anisotropic_spacing():
    vol, c = _ball_volume(spacing=(0.5, 1.0, 2.0))
    # obstacle voxels: centres within radius + half-min-spacing of the avoid centre, in mm
    ii, jj, kk = np.indices(vol.shape)
    d = np.sqrt(((ii - c[0]) * 0.5) ** 2 + ((jj - c[1]) * 1.0) ** 2 + ((kk - c[2]) * 2.0) ** 2)
    interior = (ii > 6) & (ii < vol.shape[0] - 7) & (jj > 6) & (jj < vol.shape[1] - 7) & (kk > 3) & (kk < vol.shape[2] - 4)
    assert np.array_equal(vol.obstacle[interior], (d <= 1.0 + 0.25 + 1e-6)[interior])


def test_casadi_fields_follow_the_trilinear_fields():
    vol, c = _ball_volume(R=_rot(0, 0.5))
    clear_fn, risk_fn = vol.casadi_fields()
    assert vol.casadi_fields()[0] is clear_fn  # cached
    centre = vol.voxel_to_world(np.array(c, float))
    rng = np.random.default_rng(0)
    pts = centre + rng.uniform(-8, 8, size=(40, 3))
    want = vol.clearance(pts)
    got = np.array([float(clear_fn(p)) for p in pts])
    # cubic B-spline through a 1-Lipschitz field sampled at 1 mm: within 0.3 mm
    assert np.max(np.abs(got - want)) < 0.3
    r = np.array([float(risk_fn(p)) for p in pts])
    assert np.all((r > -0.05) & (r < 1.05))
    # outside the volume the spline keeps saying "obstacle, risky"
    out = vol.voxel_to_world(np.array([-2.0, c[1], c[2]]))
    assert float(clear_fn(out)) < 0 and float(risk_fn(out)) > 0.5  # smoothed by 1.5 mm


def test_nifti_sform_qform_and_gz(tmp_path):
    data = np.zeros((12, 10, 8), np.uint8)
    data[6, 5, 4] = 255
    A = np.diag([-1.0, 1.0, 2.0, 1.0])
    A[:3, 3] = [5, -3, 1]
    img = nib.Nifti1Image(data, A)
    f = tmp_path / "v.nii.gz"
    nib.save(img, f)
    vol = Volume.from_nifti(f)
    assert np.allclose(vol.affine, A) and vol.name == "v.nii.gz"
    # no sform: the qform is used
    img2 = nib.Nifti1Image(data, None)
    img2.set_qform(A, code=1)
    img2.set_sform(np.eye(4), code=0)
    f2 = tmp_path / "q.nii"
    nib.save(img2, f2)
    assert np.allclose(Volume.from_nifti(f2).affine, A)


def test_label_volume_with_aseg_table():
    tab = load_label_table(ASEG_TABLE)
    assert tab[4] == 5 and tab[43] == 5 and tab[2] == 0 and tab[16] == 5 and tab[10] == 4 and tab[0] == 5
    labels = np.full((10, 10, 10), 2, np.int16)
    labels[0] = 0
    labels[5, 5, 5] = 4
    labels[2, 2, 2] = 3
    vol = Volume.from_array(labels, np.eye(4), labels="aseg")
    assert vol.levels[5, 5, 5] == 5 and vol.levels[2, 2, 2] == 3 and vol.levels[4, 4, 4] == 0
    assert vol.avoid[0].all()
    # a plain dict works too
    lv = apply_labels(labels, {0: 5, 2: 0, 3: 3, 4: 5})
    assert np.array_equal(lv, vol.levels)


def test_no_avoid_is_fine_and_all_avoid_builds():
    free = Volume.from_array(np.zeros((8, 8, 8), np.uint8), np.eye(4))
    assert not free.avoid.any() and free.clearance(np.array([3.5, 3.5, 3.5])) > 2.0
    full = Volume.from_array(np.full((8, 8, 8), 255, np.uint8), np.eye(4))
    assert full.obstacle.all() and full.clearance(np.array([3.0, 3, 3])) < 0


# ---------------------------------------------------------------------------- bad input
def test_shear_affine_refused():
    A = np.eye(4)
    A[0, 1] = 0.2
    with pytest.raises(InputError, match="shear"):
        check_affine(A)
    with pytest.raises(InputError, match="shear"):
        Volume.from_array(np.zeros((4, 4, 4), np.uint8), A)


def test_4d_volume_refused(tmp_path):
    with pytest.raises(InputError, match="3-D"):
        Volume.from_array(np.zeros((4, 4, 4, 2), np.uint8), np.eye(4))
    f = tmp_path / "four.nii.gz"
    nib.save(nib.Nifti1Image(np.zeros((4, 4, 4, 3), np.uint8), np.eye(4)), f)
    with pytest.raises(InputError, match="expected a 3-D NIfTI volume"):
        Volume.from_nifti(f)


def test_label_missing_from_table_refused():
    labels = np.zeros((4, 4, 4), np.int32)
    labels[1, 1, 1] = 9999
    with pytest.raises(InputError, match="9999"):
        Volume.from_array(labels, np.eye(4), labels="aseg")
    with pytest.raises(InputError, match="level in 0..5"):
        load_label_table({1: 7})


@pytest.mark.parametrize("bad", [np.full((4, 4, 4), 300.0), np.full((4, 4, 4), np.nan), np.zeros((4, 4))])
def test_bad_gray_values_refused(bad):
    with pytest.raises(InputError):
        Volume.from_array(bad, np.eye(4))


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        Volume.from_nifti(tmp_path / "nope.nii.gz")
    f = tmp_path / "junk.nii"
    f.write_text("not a nifti")
    with pytest.raises(InputError, match="nibabel"):
        Volume.from_nifti(f)


def test_query_checks_outside_and_in_avoid():
    vol, c = _ball_volume()
    centre = vol.voxel_to_world(np.array(c, float))
    inside = vol.voxel_to_world(np.array([5.0, 5, 5]))
    far = vol.voxel_to_world(np.array([-50.0, 5, 5]))
    with pytest.raises(InputError, match="start: expected a point inside the volume"):
        vol.check_query(Pose3D(*far, 1, 0, 0), Target3D(*inside))
    with pytest.raises(InputError, match="target: expected a point inside the volume"):
        vol.check_query(Pose3D(*inside, 1, 0, 0), Target3D(*far))
    with pytest.raises(InputError, match="target: expected a point in free space"):
        vol.check_query(Pose3D(*inside, 1, 0, 0), Target3D(*centre))
    with pytest.raises(InputError, match="start: expected a point outside 'avoid'"):
        vol.check_query(Pose3D(*centre, 1, 0, 0), Target3D(*inside))
    edge = vol.voxel_to_world(np.array([0.0, 10, 10]))
    out_dir = vol.voxel_to_world(np.array([-1.0, 10, 10])) - edge
    with pytest.raises(InputError, match="direction into the brain"):
        vol.check_query(Pose3D(*edge, *out_dir), Target3D(*inside))
    with pytest.raises(InputError, match="diameter"):
        vol.check_query(Pose3D(*inside, 1, 0, 0), Target3D(*inside + 3), Probe(rmin=30, diameter=3.0))
    s, t = vol.check_query(Pose3D(*edge, *-out_dir), Target3D(*inside), Probe(rmin=30))
    assert np.allclose(s.direction @ s.direction, 1.0)


def test_surface_points_point_inwards():
    data = np.full((30, 30, 30), 255, np.uint8)
    ii, jj, kk = np.indices(data.shape)
    data[(ii - 15) ** 2 + (jj - 15) ** 2 + (kk - 15) ** 2 < 100] = 0
    vol = Volume.from_array(data, np.eye(4))
    pts, nrm = vol.surface_points()
    assert len(pts) > 100
    inward = (np.array([15.0, 15, 15]) - pts)
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    assert np.median(np.sum(inward * nrm, axis=1)) > 0.95


def test_casadi_fields_on_a_region_agree_with_the_whole():
    vol, c = _ball_volume()
    centre = vol.voxel_to_world(np.array(c, float))
    whole = vol.casadi_fields()
    part = vol.casadi_fields(region=(centre - 4, centre + 4))
    assert vol.casadi_fields(region=(centre - 4, centre + 4))[0] is part[0]  # cached per box
    rng = np.random.default_rng(1)
    for p in centre + rng.uniform(-4, 4, size=(20, 3)):
        # interpolating coefficients feel the box's ends with weight 0.268^n at n nodes:
        # FIELD_PAD + 1 = 5 nodes of margin leave ~1e-3 of a node value, ~1e-5 mm here
        assert float(part[0](p)) == pytest.approx(float(whole[0](p)), abs=1e-3)
        assert float(part[1](p)) == pytest.approx(float(whole[1](p)), abs=1e-3)
    with pytest.raises(InputError, match="region"):
        vol.casadi_fields(region=(centre + 1, centre - 1))


def test_signed_clearance_against_two_exact_transforms():
    """Free voxels: exactly the distance to the nearest avoid centre (less half the
    smallest spacing and the probe radius); avoid voxels: within one voxel of minus their
    exact depth, and always negative."""
    from scipy import ndimage

    rng = np.random.default_rng(3)
    blobs = ndimage.gaussian_filter(rng.random((30, 26, 22)), 2.0)
    avoid = blobs > np.quantile(blobs, 0.6)
    sp = np.array([0.7, 1.0, 1.3])
    vol = Volume.from_array(np.where(avoid, 255, 0).astype(np.uint8), np.diag([*sp, 1.0]), probe_diameter=1.0)
    ijk = np.argwhere(np.ones(avoid.shape, bool))
    got = vol.clearance(vol.voxel_to_world(ijk)).reshape(avoid.shape)
    padded = np.pad(avoid, 8, constant_values=True)  # outside is avoid
    crop = (slice(8, -8),) * 3
    d_out = ndimage.distance_transform_edt(~padded, sampling=sp)[crop]
    d_in = ndimage.distance_transform_edt(padded, sampling=sp)[crop]
    half, r = 0.35, 0.5
    assert np.allclose(got[~avoid], d_out[~avoid] - half - r, atol=1e-5)
    exact_in = half - d_in[avoid] - r
    assert np.all(got[avoid] < 0)
    assert np.all(np.abs(got[avoid] - exact_in) <= sp.max() + 1e-5)


def test_risk_field_follows_the_smoothed_risk():
    """The risk B-spline (2 mm nodes) against the risk smoothed at full resolution, on
    sharp 4 mm blocks of random levels: within 0.03 (measured 0.009; the Gaussian of
    1.5 mm leaves ~6 % of a level step, 0.2, at the 2 mm grid's Nyquist frequency)."""
    from scipy import ndimage

    from stingnlp.volume import RISK_SIGMA_MM

    rng = np.random.default_rng(4)
    levels = np.kron(rng.integers(0, 5, (10, 10, 10)), np.ones((4, 4, 4))).astype(float)  # sharp 4 mm blocks
    vol = Volume.from_array((levels * 51).astype(np.uint8), np.eye(4))
    smooth = ndimage.gaussian_filter(levels / 5.0, RISK_SIGMA_MM, mode="nearest")
    _, risk_fn = vol.casadi_fields()
    pts = rng.uniform(8, 31, size=(60, 3))
    want = ndimage.map_coordinates(smooth, pts.T, order=1)
    got = np.array([float(risk_fn(p)) for p in pts])
    assert np.max(np.abs(got - want)) < 0.03
    assert np.ptp(want) > 0.3  # the test volume has structure to follow


def test_label_nifti_file_with_a_json_table(tmp_path):
    labels = np.full((8, 8, 8), 2, np.int16)
    labels[0], labels[4, 4, 4] = 0, 10  # outside; a thalamus voxel
    f = tmp_path / "aseg.nii.gz"
    nib.save(nib.Nifti1Image(labels, np.eye(4)), f)
    table = tmp_path / "table.json"
    table.write_text('{"0": 5, "2": 0, "10": 4}')
    vol = Volume.from_nifti(f, labels=table)
    assert vol.levels[4, 4, 4] == 4 and vol.avoid[0].all() and vol.levels[2, 2, 2] == 0
    assert np.array_equal(Volume.from_nifti(f, labels="aseg").levels, vol.levels)
    table.write_text("{not json")
    with pytest.raises(InputError, match="readable JSON"):
        Volume.from_nifti(f, labels=table)
