"""The validator on hand-made paths: each defect fails with the right reason."""

import math

import numpy as np
import pytest

import stingnlp as sn

PROBE = sn.Probe(rmin=35.0, diameter=2.0, kappa_rate_max=0.002)


@pytest.fixture(scope="module")
def box():
    """100×100 mm open box (1 mm/px) with a 20×10 obstacle block."""
    img = np.zeros((100, 100), np.uint8)
    img[:, :3] = 255
    img[40:60, 60:70] = 255
    return sn.ConfigurationSpace.from_array(img)


def integrate(kappa_of_s, length, start, h=0.01):
    """Dense exact-enough samples of the curve with curvature κ(s) from a start pose."""
    s = np.linspace(0.0, length, int(round(length / h)) + 1)
    k = kappa_of_s(s)
    th = start[2] + np.concatenate([[0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(s))])
    mid = 0.5 * (th[1:] + th[:-1])
    x = start[0] + np.concatenate([[0], np.cumsum(np.cos(mid) * np.diff(s))])
    y = start[1] + np.concatenate([[0], np.cumsum(np.sin(mid) * np.diff(s))])
    return s, x, y, th, k


def arc(R, length, start=(5.0, 20.0, 0.0)):
    """An exact circular arc of radius R (positive: turning towards +θ)."""
    s = np.linspace(0.0, length, 2001)
    th = start[2] + s / R
    x = start[0] + R * (np.sin(th) - math.sin(start[2]))
    y = start[1] - R * (np.cos(th) - math.cos(start[2]))
    return sn.Path.from_samples(s, x, y, th, np.full_like(s, 1 / R), ds=0.5)


def line(start, length):
    s = np.linspace(0.0, length, 11)
    return sn.Path.from_samples(s, start[0] + s * math.cos(start[2]), start[1] + s * math.sin(start[2]),
                                np.full_like(s, start[2]), np.zeros_like(s), ds=0.5)


def end(path):
    return (path.x[-1], path.y[-1])


def test_straight_line_passes(box):
    p = line((5.0, 20.0, 0.0), 50.0)
    rep = sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), (55.0, 20.0), ds=0.5)
    assert rep.ok, rep
    assert rep.measured["max_kappa"] < 1e-9
    assert p.ds == pytest.approx(0.5)


def test_arc_wider_than_rmin_passes(box):
    p = arc(40.0, 40.0)
    rep = sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), end(p))
    assert rep.ok, rep
    assert rep.measured["max_kappa"] == pytest.approx(1 / 40.0, rel=1e-6)


def test_arc_tighter_than_rmin_fails_on_kappa(box):
    p = arc(20.0, 30.0)
    rep = sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), end(p))
    assert rep.kinds() == {"kappa"}
    v = rep.violations[0]
    assert v.value == pytest.approx(1 / 20.0, rel=1e-6) and v.limit == pytest.approx(1 / 35.0)


def test_path_through_an_obstacle_fails_on_collision(box):
    p = line((5.0, 50.0, 0.0), 85.0)
    rep = sn.validate(p, box, PROBE, (5.0, 50.0, 0.0), (90.0, 50.0))
    assert rep.kinds() == {"collision"}
    # the dilated block starts at x = 58.5 (column 59 is its first pixel)
    assert rep.violations[0].s == pytest.approx(60.0, abs=2.0)


def test_a_dense_curve_in_the_obstacle_fails_on_collision_where_the_path_is_clear(box):
    """The planner's dense curve bulges 12 mm into the block between the path's samples
    (which pass beside it): a collision of the dense curve, at the bulge, valued by its
    clearance (not the path's)."""
    start = (30.0, 36.0, 0.0)
    p = line(start, 50.0)                                   # y = 36: clear of the dilated block
    s = np.linspace(0.0, 50.0, 5001)
    y = 36.0 + 12.0 * np.exp(-((s - 35.0) / 3.0) ** 2)      # up to y = 48, inside the block
    dense = (s, start[0] + s, y, np.zeros_like(s), np.zeros_like(s))
    assert sn.validate(p, box, PROBE, start, end(p), check_kappa_rate=False).ok
    rep = sn.validate(p, box, PROBE, start, end(p), dense=dense, check_kappa_rate=False)
    hits = [v for v in rep.violations if v.kind == "collision"]
    assert hits and all("dense curve" in v.detail for v in hits)
    assert all(30.0 <= v.s <= 40.0 for v in hits)
    assert all(np.isfinite(v.value) and v.value > 0 for v in hits)     # -clearance, inside
    assert rep.measured["min_clearance"] == pytest.approx(
        sn.validate(p, box, PROBE, start, end(p), check_kappa_rate=False).measured["min_clearance"])


def test_two_arcs_joined_fail_on_kappa_rate_only(box):
    start = (5.0, 20.0, 0.0)
    s, x, y, th, k = integrate(lambda s: np.where(s < 20.0, 1 / 40.0, -1 / 40.0), 40.0, start)
    p = sn.Path.from_samples(s, x, y, th, k, ds=0.5)
    rep = sn.validate(p, box, PROBE, start, end(p))
    assert rep.kinds() == {"kappa_rate"}
    assert rep.violations[0].s == pytest.approx(20.0, abs=0.6)
    waived = sn.validate(p, box, PROBE, start, end(p), check_kappa_rate=False)
    assert waived.ok and waived.waived == ("kappa_rate",)


def test_clothoid_ramp_within_rate_passes(box):
    start = (5.0, 20.0, 0.0)
    s, x, y, th, k = integrate(lambda s: np.minimum(0.0019 * s, 1 / 40.0), 40.0, start)
    p = sn.Path.from_samples(s, x, y, th, k, ds=0.5)
    rep = sn.validate(p, box, PROBE, start, end(p))
    assert rep.ok, rep
    assert rep.measured["max_kappa_rate"] == pytest.approx(0.0019, rel=0.02)


def test_missing_the_target_fails(box):
    p = line((5.0, 20.0, 0.0), 50.0)
    rep = sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), (55.0, 21.0))
    assert rep.kinds() == {"target"}
    assert rep.violations[0].value == pytest.approx(1.0)
    assert sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), sn.Target(55.0, 20.4)).ok


def test_wrong_start_pose_fails(box):
    p = line((5.0, 20.0, 0.0), 50.0)
    rep = sn.validate(p, box, PROBE, (5.0, 20.0, 0.1), (55.0, 20.0))
    assert rep.kinds() == {"start"}


def test_target_heading(box):
    p = arc(40.0, 40.0)
    th_end = p.theta[-1]
    assert sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), sn.Target(*end(p), heading=th_end)).ok
    bad = sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), sn.Target(*end(p), heading=th_end + 0.1))
    assert bad.kinds() == {"target_heading"}
    assert sn.validate(p, box, PROBE, (5.0, 20.0, 0.0),
                       sn.Target(*end(p), heading_range=(th_end - 0.2, th_end + 0.01))).ok


def test_stored_kappa_and_theta_must_match_the_geometry(box):
    p = arc(40.0, 40.0)
    flat = sn.Path(p.s, np.column_stack([p.x, p.y, p.theta, np.zeros_like(p.s)]))
    assert "kappa_consistency" in sn.validate(flat, box, PROBE, (5.0, 20.0, 0.0), end(p)).kinds()
    skew = sn.Path(p.s, np.column_stack([p.x, p.y, p.theta + 0.05, p.kappa]))
    assert "theta_consistency" in sn.validate(skew, box, PROBE, (5.0, 20.0, 0.05), end(p)).kinds()


def test_non_uniform_spacing_fails(box):
    p = line((5.0, 20.0, 0.0), 50.0)
    s = p.s.copy()
    s[5:] += 0.2
    x = 5.0 + s
    bad = sn.Path(s, np.column_stack([x, np.full_like(s, 20.0), np.zeros_like(s), np.zeros_like(s)]))
    rep = sn.validate(bad, box, PROBE, (5.0, 20.0, 0.0), (x[-1], 20.0))
    assert "spacing" in rep.kinds()
    assert "spacing" in sn.validate(p, box, PROBE, (5.0, 20.0, 0.0), (55.0, 20.0), ds=0.25).kinds()


def test_entry_margin_waiver():
    """Within the first `diameter` mm only raw avoid counts (README "Conventions in brief")."""
    img = np.zeros((60, 60), np.uint8)
    img[:, :10] = 255                      # skull: avoid up to x = 9.5
    cs = sn.ConfigurationSpace.from_array(img)
    start = (10.0, 30.0, 0.0)              # first free pixel, inside the dilated margin
    p = line(start, 30.0)
    assert sn.validate(p, cs, PROBE, start, (40.0, 30.0)).ok
    # a path that runs along the skull beyond the entry length collides
    p2 = line((10.0, 5.0, math.pi / 2), 30.0)
    assert "collision" in sn.validate(p2, cs, PROBE, (10.0, 5.0, math.pi / 2), (10.0, 35.0)).kinds()


def test_max_length():
    img = np.zeros((60, 60), np.uint8)
    cs = sn.ConfigurationSpace.from_array(img)
    probe = sn.Probe(rmin=35.0, max_length=20.0)
    p = line((5.0, 30.0, 0.0), 30.0)
    assert sn.validate(p, cs, probe, (5.0, 30.0, 0.0), (35.0, 30.0)).kinds() == {"length"}


def test_the_probe_must_match_the_configuration_space(box):
    p = line((5.0, 20.0, 0.0), 50.0)
    with pytest.raises(sn.InputError, match="diameter"):
        sn.validate(p, box, sn.Probe(rmin=35.0, diameter=6.0), (5.0, 20.0, 0.0), (55.0, 20.0))
    with pytest.raises(sn.InputError, match="diameter"):
        sn.path_costs(p, box, sn.Probe(rmin=35.0, diameter=6.0))
