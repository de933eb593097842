"""The 3-D validator on closed-form curves, and curves that break a bound between samples."""

import math

import numpy as np
import pytest
from scipy.special import fresnel

from stingnlp.errors import InputError
from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.path3d import Path3D
from stingnlp.probe import Probe
from stingnlp.validate3d import geometric_curvature, validate3d
from stingnlp.volume import Volume

#: Chord-turning κ on a helix sampled at 0.5 mm: relative error O((κh)²) ≈ 1e-4.
KAPPA_REL = 1e-3
#: Slack on the bounds for "passes at 2 % above the true value, fails at 2 % below".
MARGIN = 0.02


@pytest.fixture(scope="module")
def free_volume():
    """A free 122 mm box (2 mm voxels) centred on the origin; avoid only outside."""
    A = np.diag([2.0, 2.0, 2.0, 1.0])
    A[:3, 3] = -60.0
    return Volume.from_array(np.zeros((61, 61, 61), np.uint8), A)


def helix(r, c, L, ds=0.5):
    a = math.hypot(r, c)
    s = np.linspace(0.0, L, int(round(L / ds)) + 1)
    u = s / a
    P = np.c_[r * np.cos(u) - r, r * np.sin(u), c * u - 20]
    T = np.c_[-r * np.sin(u), r * np.cos(u), np.full_like(u, c)] / a
    K = np.c_[-r * np.cos(u), -r * np.sin(u), np.zeros_like(u)] / a ** 2
    return Path3D.from_frames(s, P, T, K)


def clothoid(rate, L, ds=0.5, plane=np.eye(3)):
    """κ(s) = rate·s in a plane: x = √(π/a) C(s√(a/π)), y = √(π/a) S(s√(a/π))."""
    s = np.linspace(0.0, L, int(round(L / ds)) + 1)
    f = math.sqrt(math.pi / rate)
    S, C = fresnel(s / f)
    th = 0.5 * rate * s * s
    P2 = np.c_[f * C, f * S, np.zeros_like(s)]
    T2 = np.c_[np.cos(th), np.sin(th), np.zeros_like(s)]
    K2 = (rate * s)[:, None] * np.c_[-np.sin(th), np.cos(th), np.zeros_like(s)]
    R = plane
    return Path3D.from_frames(s, P2 @ R.T - [20, 0, 0], T2 @ R.T, K2 @ R.T)


def _query(p):
    return Pose3D(*p.points[0], *p.tangents[0]), Target3D(*p.points[-1])


def test_helix_curvature_and_rate_closed_form(free_volume):
    r, c = 20.0, 5.0
    kappa = r / (r * r + c * c)
    tau = c / (r * r + c * c)
    p = helix(r, c, 60.0)
    _, kg, _, rate = geometric_curvature(p.points, p.s)
    assert np.allclose(np.linalg.norm(kg, axis=1), kappa, rtol=KAPPA_REL)
    assert np.allclose(rate, kappa * tau, rtol=KAPPA_REL)
    st, tg = _query(p)
    ok = validate3d(p, free_volume, Probe(rmin=(1 - MARGIN) / kappa, kappa_rate_max=(1 + MARGIN) * kappa * tau), st, tg)
    assert ok.ok, str(ok)
    assert ok.measured["max_kappa_rate"] == pytest.approx(kappa * tau, rel=KAPPA_REL)
    tight_k = validate3d(p, free_volume, Probe(rmin=(1 + MARGIN) / kappa, kappa_rate_max=1.0), st, tg)
    assert "kappa" in tight_k.kinds()
    tight_r = validate3d(p, free_volume, Probe(rmin=10.0, kappa_rate_max=(1 - MARGIN) * kappa * tau), st, tg)
    assert "kappa_rate" in tight_r.kinds()
    assert "kappa_rate" not in validate3d(p, free_volume, Probe(rmin=10.0, kappa_rate_max=(1 - MARGIN) * kappa * tau),
                                          st, tg, waive=("kappa_rate",)).kinds()


def test_planar_circle_has_zero_rate(free_volume):
    p = helix(25.0, 0.0, 70.0)
    _, kg, _, rate = geometric_curvature(p.points, p.s)
    assert np.max(rate) < 1e-9
    st, tg = _query(p)
    rep = validate3d(p, free_volume, Probe(rmin=25.0 * (1 - MARGIN), kappa_rate_max=1e-6), st, tg)
    assert rep.ok, str(rep)


@pytest.mark.parametrize("angle", [0.0, 0.9])
def test_planar_clothoid_rate_is_dk_ds(free_volume, angle):
    a = 5e-4
    R = np.array([[1, 0, 0], [0, math.cos(angle), -math.sin(angle)], [0, math.sin(angle), math.cos(angle)]])
    p = clothoid(a, 50.0, plane=R)
    _, _, _, rate = geometric_curvature(p.points, p.s)
    assert np.allclose(rate, a, rtol=1e-2)
    st, tg = _query(p)
    ok = validate3d(p, free_volume, Probe(rmin=30.0, kappa_rate_max=a * (1 + MARGIN)), st, tg)
    assert ok.ok, str(ok)
    assert "kappa_rate" in validate3d(p, free_volume, Probe(rmin=30.0, kappa_rate_max=a * (1 - MARGIN)), st, tg).kinds()


def _straight(L=20.0, ds=0.5, start=(-10.0, 0, 0)):
    s = np.linspace(0, L, int(L / ds) + 1)
    P = np.asarray(start) + s[:, None] * [1.0, 0, 0]
    return s, P, np.tile([1.0, 0, 0], (len(s), 1)), np.zeros((len(s), 3))


def test_kink_in_first_step_fails(free_volume):
    """Tangent 0 = start direction, but the first chord leaves at 0.05 rad: the probe must
    have bent inside the first step (κ ≥ 2·0.05/0.5 = 0.2/mm), which no interior sample sees."""
    s, P, T, K = _straight()
    d = np.array([math.cos(0.05), math.sin(0.05), 0.0])
    st = Pose3D(*P[0], *d)
    T = T.copy()
    T[0] = d
    p = Path3D.from_frames(s, P, T, K)
    rep = validate3d(p, free_volume, Probe(rmin=30.0), st, Target3D(*P[-1]))
    assert "kappa" in rep.kinds()
    assert any(v.kind == "kappa" and v.s == 0.0 for v in rep.violations)


def test_kink_in_last_step_fails(free_volume):
    s, P, T, K = _straight()
    T = T.copy()
    T[-1] = [math.cos(0.05), 0.0, math.sin(0.05)]
    p = Path3D.from_frames(s, P, T, K)
    rep = validate3d(p, free_volume, Probe(rmin=30.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
    assert any(v.kind == "kappa" and v.s == s[-1] for v in rep.violations)


def test_stored_curvature_spike_at_the_end_fails(free_volume):
    s, P, T, K = _straight()
    K = K.copy()
    K[-1] = [0, 0.1, 0]
    p = Path3D.from_frames(s, P, T, K)
    rep = validate3d(p, free_volume, Probe(rmin=30.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
    assert {"kappa", "kappa_rate"} <= rep.kinds()


def test_curvature_jump_in_first_step_fails_rate(free_volume):
    """An arc of κ = 1/40 from s = 0 while the start is straight would be fine for κ,
    but κ jumps from 0 to 1/40 within the first step: a rate of ≈ 0.05/mm² ≫ 0.002."""
    r = 40.0
    s = np.linspace(0, 20, 41)
    u = s / r
    P = np.c_[r * np.sin(u), r - r * np.cos(u), 0 * u]
    T = np.c_[np.cos(u), np.sin(u), 0 * u]
    K = np.c_[-np.sin(u), np.cos(u), 0 * u] / r
    K[0] = 0.0  # a planner claiming it starts straight
    p = Path3D.from_frames(s, P, T, K)
    rep = validate3d(p, free_volume, Probe(rmin=35.0, kappa_rate_max=0.002), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
    assert "kappa_rate" in rep.kinds()
    waived = validate3d(p, free_volume, Probe(rmin=35.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]),
                        waive=("kappa_rate",))
    assert waived.ok and waived.waived == ("kappa_rate",)


def test_curvature_jump_after_a_straight_first_step_fails_at_the_end_step(free_volume):
    """Straight for the first 0.5 mm step, then an arc of radius r = 40: the first chord
    leaves along the start direction (κ 0 at the start), the turn of the next chords
    against it reads κ/2, so κ jumps by κ/2 within the end step h: κ' ≈ 1/(2 r h) =
    0.025 ≫ 0.002, which the end-step check reports at s = 0."""
    r, h = 40.0, 0.5
    s = np.arange(0.0, 20.0 + 1e-9, h)
    u = np.clip(s - h, 0.0, None) / r
    P = np.c_[h + r * np.sin(u), r - r * np.cos(u), 0 * u]
    P[0] = 0.0
    T = np.c_[np.cos(u), np.sin(u), 0 * u]
    K = np.c_[-np.sin(u), np.cos(u), 0 * u] / r
    K[0] = 0.0
    rep = validate3d(Path3D.from_frames(s, P, T, K), free_volume, Probe(rmin=35.0, kappa_rate_max=0.002),
                     Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
    end = [v for v in rep.violations if v.detail == "curvature jump within the end step"]
    assert len(end) == 1 and end[0].s == 0.0 and end[0].kind == "kappa_rate"
    assert end[0].value == pytest.approx(1 / r / (2 * h), rel=0.01)


def test_start_target_and_arrival_direction(free_volume):
    s, P, T, K = _straight()
    p = Path3D.from_frames(s, P, T, K)
    probe = Probe(rmin=30.0)
    assert validate3d(p, free_volume, probe, Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1], direction=(1, 0, 0))).ok
    assert "start" in validate3d(p, free_volume, probe, Pose3D(*(P[0] + [0, 1e-3, 0]), 1, 0, 0), Target3D(*P[-1])).kinds()
    assert "start" in validate3d(p, free_volume, probe, Pose3D(*P[0], 1, 0.01, 0), Target3D(*P[-1])).kinds()
    assert "target" in validate3d(p, free_volume, probe, Pose3D(*P[0], 1, 0, 0), Target3D(*(P[-1] + [0, 0.6, 0]))).kinds()
    tilted = (1.0, math.tan(0.2), 0.0)  # 0.2 rad off the arrival tangent
    assert "target_direction" in validate3d(p, free_volume, probe, Pose3D(*P[0], 1, 0, 0),
                                            Target3D(*P[-1], direction=tilted)).kinds()
    assert validate3d(p, free_volume, probe, Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1], direction=tilted, cone=0.25)).ok
    with pytest.raises(InputError, match="waive"):
        validate3d(p, free_volume, probe, Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]), waive=("collision",))


@pytest.fixture(scope="module")
def plate_volume():
    """1 mm voxels, free, with a one-voxel-thick avoid plate at i = 20 (x = 20 mm) for |y|, |z| ≤ 5 mm."""
    data = np.zeros((41, 41, 41), np.uint8)
    data[20, 15:26, 15:26] = 255
    A = np.eye(4)
    A[:3, 3] = [0.0, -20.0, -20.0]
    return Volume.from_array(data, A, probe_diameter=2.0)


def test_thin_plate_between_coarse_samples_is_a_collision(plate_volume):
    """A probe of diameter 0 (no margin); samples 1.25 mm apart at x = 19.4 and 20.65
    are both clear of the 1 mm plate (x = 19.5 .. 20.5), but the chord between them
    crosses it: the validator's 0.1 mm densification of the chords finds it."""
    vol = plate_volume.with_diameter(0.0)
    s = np.arange(0, 30.01, 1.25)
    P = np.c_[1.9 + s, 0 * s, 0 * s]
    assert vol.clearance(P).min() > 0  # every sample is clear
    p = Path3D.from_frames(s, P, np.tile([1.0, 0, 0], (len(s), 1)), np.zeros((len(s), 3)))
    rep = validate3d(p, vol, Probe(rmin=30.0, diameter=0.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
    assert "collision" in rep.kinds()
    assert any(19.5 - 1.9 <= v.s <= 20.5 - 1.9 for v in rep.violations if v.kind == "collision")


@pytest.mark.parametrize("offset, ok", [(7.0, True), (6.2, False)])
def test_clearance_margin_beside_the_plate(plate_volume, offset, ok):
    """A line along x at y = offset passes the plate's edge (y = 5.5 mm face) at offset − 5.5;
    the probe's radius is 1 mm, so 1.5 mm of gap is clear and 0.7 mm is not."""
    s = np.arange(0, 30.01, 0.5)
    P = np.c_[5.0 + s, np.full_like(s, offset), 0 * s]
    p = Path3D.from_frames(s, P, np.tile([1.0, 0, 0], (len(s), 1)), np.zeros((len(s), 3)))
    rep = validate3d(p, plate_volume, Probe(rmin=30.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
    assert rep.ok == ok, str(rep)
    assert rep.measured["min_clearance"] == pytest.approx(offset - 5.5 - 1.0, abs=0.05)


def test_entry_exemption(plate_volume):
    """Starting on the plate's face (x = 20.5) going away: the first 2 mm lie in the dilated
    margin but not in raw avoid (waived); starting inside the plate is a violation."""
    s = np.arange(0, 15.01, 0.5)
    for x0, ok in ((20.55, True), (20.2, False)):
        P = np.c_[x0 + s, 0 * s, 0 * s]
        p = Path3D.from_frames(s, P, np.tile([1.0, 0, 0], (len(s), 1)), np.zeros((len(s), 3)))
        rep = validate3d(p, plate_volume, Probe(rmin=30.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
        assert rep.ok == ok, str(rep)
        if not ok:
            assert {"start", "collision"} <= rep.kinds()  # the start point itself is in 'avoid'


def test_probe_of_another_diameter_refused(free_volume):
    s, P, T, K = _straight()
    p = Path3D.from_frames(s, P, T, K)
    with pytest.raises(InputError, match="diameter"):
        validate3d(p, free_volume, Probe(rmin=30.0, diameter=3.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))


def test_path_leaving_the_volume_is_a_collision(free_volume):
    """Outside the volume is 'avoid': a straight path running out of the box fails."""
    s, P, T, K = _straight(L=30.0, start=(45.0, 0, 0))  # the box ends at x = 61 mm
    p = Path3D.from_frames(s, P, T, K)
    rep = validate3d(p, free_volume, Probe(rmin=30.0), Pose3D(*P[0], 1, 0, 0), Target3D(*P[-1]))
    assert "collision" in rep.kinds()


def test_the_tangent_angle_shortcut_decides_as_the_exact_angle():
    """The tangent-consistency check computes the arctangent only where the angle may
    exceed its limit; it flags exactly the pairs the exact angle flags (random pairs
    around the limit, opposite and zero vectors included)."""
    from stingnlp.validate3d import _angle, _angles_above

    rng = np.random.default_rng(3)
    m = 20000
    a = rng.normal(size=(m, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    perp = np.cross(a, rng.normal(size=(m, 3)))
    perp /= np.linalg.norm(perp, axis=1, keepdims=True)
    limit = rng.uniform(1e-4, 0.5, m)
    ang = limit * rng.uniform(0.5, 1.5, m)                  # about half above the limit
    ang[:200] = rng.uniform(1.6, 3.1, 200)                   # obtuse pairs
    b = np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * perp
    b[200:210] = 0.0                                         # zero vectors (angle 0)
    exact = _angle(a, b)
    got, above = _angles_above(a, b, limit)
    assert np.array_equal(above, exact > limit)
    assert 0.3 * m < above.sum() < 0.7 * m
    assert np.array_equal(got[above], exact[above])


def test_stored_tangents_off_the_chords_fail(free_volume):
    """Stored tangents turned away from the positions' chords by more than TANGENT_TOL
    (between the first and last samples, about the binormal) fail the consistency check
    and are reported with the angle; within it they pass."""
    from stingnlp.validate3d import TANGENT_TOL

    p = helix(20.0, 5.0, 40.0)
    st, tg = _query(p)
    probe = Probe(rmin=10.0, kappa_rate_max=1.0)
    for turn, ok in ((0.5 * TANGENT_TOL, True), (3 * TANGENT_TOL, False)):
        T = p.tangents.copy()
        B = np.cross(T, p.curvature)
        B /= np.linalg.norm(B, axis=1, keepdims=True)
        T[20:40] = math.cos(turn) * T[20:40] + math.sin(turn) * B[20:40]
        q = Path3D.from_frames(p.s, p.points, T, p.curvature)
        rep = validate3d(q, free_volume, probe, st, tg)
        assert ("tangent_consistency" not in rep.kinds()) == ok, str(rep)
        if not ok:
            worst = max(v.value for v in rep.violations if v.kind == "tangent_consistency")
            assert worst == pytest.approx(turn, rel=0.1)
