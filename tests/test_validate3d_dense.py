"""validate3d's ``dense=`` hook: a planner's own curve, checked between the path's samples.

Each failing case is a curve whose coarse samples (the path, 2 mm apart) pass alone, and
whose dense curve breaks a bound between two of them — so the test shows the hook sees
what the samples cannot.  Curves at the bounds pass at several dense spacings.
"""

import math

import numpy as np
import pytest
from scipy.special import fresnel

from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.path3d import Path3D
from stingnlp.probe import Probe
from stingnlp.validate import dense_step
from stingnlp.validate3d import validate3d
from stingnlp.volume import Volume
from test_validate3d import helix as helix_path

RMIN = 35.0
KMAX = 1.0 / RMIN
#: Output spacing of the coarse paths (mm) and the dense spacing of the failing cases.
DS, H = 2.0, 0.05
#: A tilted plane, so that nothing lies along the axes.
PLANE = np.linalg.qr(np.array([[1.0, 0.3, 0.2], [0.1, 1.0, -0.4], [0.2, 0.1, 1.0]]))[0]


@pytest.fixture(scope="module")
def free_volume():
    """A free 122 mm box (2 mm voxels) centred on the origin."""
    A = np.diag([2.0, 2.0, 2.0, 1.0])
    A[:3, 3] = -60.0
    return Volume.from_array(np.zeros((61, 61, 61), np.uint8), A)


def planar(kappa, h, origin=(-15.0, 0.0, 0.0), kinks=()):
    """Exact arcs of curvature ``kappa[j]`` over steps of ``h`` in the tilted plane, plus
    tangent jumps ``kinks`` = [(step index, angle)]: (s, points, tangents, curvature)."""
    kappa = np.asarray(kappa, float)
    turn = kappa * h
    for j, a in kinks:
        turn[j] += a
    th = np.concatenate([[0.0], np.cumsum(turn)])
    mid = th[:-1] + 0.5 * kappa * h
    step = h * np.sinc(kappa * h / (2 * math.pi))
    xy = np.vstack([[0.0, 0.0], np.cumsum(np.c_[step * np.cos(mid), step * np.sin(mid)], axis=0)])
    k = np.append(kappa, kappa[-1])
    P = np.c_[xy, np.zeros(len(xy))] @ PLANE.T + origin
    T = np.c_[np.cos(th), np.sin(th), np.zeros(len(th))] @ PLANE.T
    K = (k[:, None] * np.c_[-np.sin(th), np.cos(th), np.zeros(len(th))]) @ PLANE.T
    return np.arange(len(th)) * h, P, T, K


def coarse(dense, ds=DS):
    """The path: the dense curve at every ds (a multiple of its step)."""
    s, P, T, K = dense
    q = int(round(ds / (s[1] - s[0])))
    return Path3D.from_frames(s[::q], P[::q], T[::q], K[::q])


def query(path):
    return Pose3D(*path.points[0], *path.tangents[0]), Target3D(*path.points[-1])


def check(path, vol, probe, dense=None):
    st, tg = query(path)
    return validate3d(path, vol, probe, st, tg, dense=dense)


def blip(n, kappa, length):
    """κ = +kappa then −kappa, each over ``length`` mm, inside an inner step (no net turn)."""
    k = np.zeros(n)
    i, w = int(round(16.3 / H)), int(round(length / H))            # the step (16, 18) mm
    k[i:i + w], k[i + w:i + 2 * w] = kappa, -kappa
    return k


def case_spike(n):
    """κ = ±3 κmax over 2 × 0.1 mm inside an inner step (κ bound only: κ′ unbounded)."""
    k = blip(n, 3 * KMAX, 0.1)
    return planar(k, H), Probe(rmin=RMIN, kappa_rate_max=1.0), {"kappa"}


#: A kink is seen as chord turning beyond κmax or, where the chords straddle it, as chord
#: turning the stored κ (0) does not account for.
KINK_KINDS = {"kappa", "kappa_consistency"}


def case_kink(where):
    def make(n):
        q = int(DS / H)
        j = {"first": q // 2, "last": n - q // 2, "inner": int(round(17.0 / H))}[where]
        return planar(np.zeros(n), H, kinks=[(j, 0.004)]), Probe(rmin=RMIN, kappa_rate_max=1.0), KINK_KINDS
    return make


def case_rate_break(n):
    """κ steps 0 → 0.2 κmax → −0.2 κmax → 0 over 2 × 0.5 mm inside an inner step: κ
    stays within its bound, κ′ breaks there."""
    k = blip(n, 0.2 * KMAX, 0.5)
    return planar(k, H), Probe(rmin=RMIN, kappa_rate_max=0.002), {"kappa_rate"}


@pytest.mark.parametrize("make", [case_spike, case_kink("first"), case_kink("last"), case_kink("inner"),
                                  case_rate_break], ids=["kappa_spike", "kink_first", "kink_last", "kink_inner",
                                                         "kappa_rate_break"])
def test_break_between_samples_fails_only_with_the_dense_curve(free_volume, make):
    dense, probe, kinds = make(int(30.0 / H))
    path = coarse(dense)
    alone = check(path, free_volume, probe)
    assert alone.ok, str(alone)                             # the samples cannot see it
    rep = check(path, free_volume, probe, dense=dense)
    assert not rep.ok and kinds & rep.kinds(), str(rep)
    assert any("dense curve" in v.detail for v in rep.violations)


def test_dense_collision_between_samples(free_volume):
    """A dense curve that leaves the volume (collision) while the path stays inside."""
    s, P, T, K = planar(np.zeros(int(30.0 / H)), H)
    path = coarse((s, P, T, K))
    P2 = P.copy()
    P2[len(P) // 2 + 5] += [0.0, 0.0, 200.0]                # one dense sample far outside
    rep = check(path, free_volume, Probe(rmin=RMIN, kappa_rate_max=1.0), dense=(s, P2, T, K))
    assert "collision" in rep.kinds()


@pytest.mark.parametrize("h", [0.01, 0.05])
def test_dense_collision_of_a_short_stretch_on_a_fine_curve(free_volume, h):
    """On a fine dense curve the collision test runs on its points < CLEARANCE_STEP
    apart, not on every point: a stretch of CLEARANCE_STEP outside the volume between two
    path samples is still seen, wherever it starts."""
    from stingnlp.validate3d import CLEARANCE_STEP

    s, P, T, K = planar(np.zeros(int(round(30.0 / h))), h)
    path = coarse((s, P, T, K))
    probe = Probe(rmin=RMIN, kappa_rate_max=1.0)
    w = int(round(CLEARANCE_STEP / h))
    for j in range(len(s) // 2, len(s) // 2 + w + 1):       # every phase against the picks
        P2 = P.copy()
        P2[j:j + w] += [0.0, 0.0, 200.0]
        assert "collision" in check(path, free_volume, probe, dense=(s, P2, T, K)).kinds()


def test_collision_points_of_a_dense_curve():
    from stingnlp.validate3d import CLEARANCE_STEP, _at_clearance_step

    s = np.linspace(0.0, 7.3, 731)
    P = np.c_[s, np.zeros_like(s), np.zeros_like(s)]
    ss, PP = _at_clearance_step(s, P)
    assert ss[0] == 0.0 and ss[-1] == s[-1] and np.diff(ss).max() < CLEARANCE_STEP
    assert len(ss) < len(s) / 4 and np.array_equal(PP[:, 0], ss)         # points of the curve
    s2 = np.append(s, s[-1] + 0.2)                # a step over CLEARANCE_STEP / 2: every point
    assert len(_at_clearance_step(s2, np.c_[s2, s2, s2])[0]) == len(s2)


def circle(r, L, h):
    return planar(np.full(int(round(L / h)), 1.0 / r), h)


def helix(r, c, L, h):
    p = helix_path(r, c, L, ds=h)              # test_validate3d's closed form
    return p.s, p.points, p.tangents, p.curvature


def clothoid(rate, L, h):
    """κ(s) = rate·s (a κ′ ramp at the bound), in the tilted plane."""
    s = np.linspace(0.0, L, int(round(L / h)) + 1)
    f = math.sqrt(math.pi / rate)
    S, C = fresnel(s / f)
    th = 0.5 * rate * s * s
    P = np.c_[f * C, f * S, np.zeros_like(s)] @ PLANE.T - [20, 0, 0]
    T = np.c_[np.cos(th), np.sin(th), np.zeros_like(s)] @ PLANE.T
    K = ((rate * s)[:, None] * np.c_[-np.sin(th), np.cos(th), np.zeros_like(s)]) @ PLANE.T
    return s, P, T, K


#: (name, dense curve at spacing h, probe exactly at its bounds)
AT_BOUND = [
    ("circle", lambda h: circle(RMIN, 60.0, h), Probe(rmin=RMIN, kappa_rate_max=0.002)),
    ("helix", lambda h: helix(20.0, 5.0, 60.0, h), Probe(rmin=(20.0 ** 2 + 5.0 ** 2) / 20.0,
                                                         kappa_rate_max=20.0 * 5.0 / (20.0 ** 2 + 5.0 ** 2) ** 2)),
    ("clothoid", lambda h: clothoid(0.002, 14.0, h), Probe(rmin=1.0 / (0.002 * 14.0), kappa_rate_max=0.002)),
]


#: 1/70 mm is dense_step at rmin 35 mm, κ′max 0.002 (what the planners use): the
#: checker's 0.1 mm chords are then 7 or 8 samples, which must not bias the rate.
@pytest.mark.parametrize("h", [0.001, 0.01, 1.0 / 70.0, 0.03, 0.1])
@pytest.mark.parametrize("name,make,probe", AT_BOUND, ids=[a[0] for a in AT_BOUND])
def test_curves_at_the_bounds_pass_densely(free_volume, name, make, probe, h):
    dense = make(h)
    path = coarse(dense, ds=0.5)
    rep = check(path, free_volume, probe, dense=dense)
    assert rep.ok, f"{name} at h = {h}: {rep}"
    assert rep.measured["max_kappa"] == pytest.approx(probe.kappa_max, rel=2e-3)


def test_dense_step_is_fine_enough_for_the_spike():
    """The planners validate at dense_step(probe): finer than the spike tested above."""
    assert dense_step(Probe(rmin=RMIN, kappa_rate_max=0.002)) <= 0.3


def test_dense_curve_must_start_at_the_start(free_volume):
    s, P, T, K = circle(RMIN, 30.0, 0.1)
    path = coarse((s, P, T, K), ds=0.5)
    rep = check(path, free_volume, Probe(rmin=RMIN), dense=(s, P + [0.0, 0.5, 0.0], T, K))
    assert "start" in rep.kinds()


@pytest.mark.parametrize("method", ["rgrrt3d", "smooth3d"])
def test_3d_planners_hand_over_their_dense_curve(free_volume, monkeypatch, method):
    """The arc and smoothed planners have their own curve validated at dense_step."""
    import stingnlp.validate3d as v3
    from stingnlp.planners.rrt3d import plan_rgrrt3d
    from stingnlp.planners.smooth3d import plan_smooth3d

    seen = []
    real = v3.validate3d

    def spy(*args, dense=None, **kw):
        if dense is not None:
            seen.append(np.diff(_s(dense)).max())
        return real(*args, dense=dense, **kw)

    monkeypatch.setattr(v3, "validate3d", spy)
    probe = Probe(rmin=RMIN)
    plan = {"rgrrt3d": plan_rgrrt3d, "smooth3d": plan_smooth3d}[method]
    res = plan(free_volume, probe, Pose3D(0.0, 0.0, 30.0, 0.0, 0.0, -1.0), Target3D(8.0, 3.0, -10.0), rng=0, ds=0.5)
    assert res.ok, res.message
    assert seen and max(seen) <= dense_step(probe, res.path.length) * (1 + 1e-9)


def _s(dense):
    return dense[0] if isinstance(dense, (tuple, list)) else dense.s
