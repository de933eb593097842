"""The 2-D NLP's per-query savings (issue 10): the corridor search only goes round the
components that the quick route's certificate left open, and the solver settings
(``NLPOptions.derivatives``, ``NLPOptions.ipopt``) reach the transcription.  Same
optimum as the full search, every returned path valid, deterministic."""

from __future__ import annotations

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners.corridors import class_generators, corridor_warm_starts
from stingnlp.planners.nlp import NLPOptions, NLPPlanner
from stingnlp.planners.nlp_quick import arc_guess, certify

from conftest import MAPS
from test_search import maze, two_corridors

#: The coronal map's default query (benchmarks/cases.json "coronal/default"): the arc's
#: solution is not certified (a small island beside it), the corridor search runs.
DEFAULT = ((12.0, 52.0, 0.412486), (48.0, 94.0), 35.0)


@pytest.fixture(scope="module")
def default_query():
    cs = sn.ConfigurationSpace.from_image(MAPS / "coronal.png")
    start, target, rmin = DEFAULT
    return cs, sn.Probe(rmin=rmin), sn.Pose(*start), sn.Target(*target)


def _quick_solution(cs, probe, start, target):
    pl = NLPPlanner(cs, probe)
    arc = arc_guess(cs, probe, start, target, 0.5)
    assert arc is not None
    res = pl.plan(start, target, initial=[arc])
    assert res.ok
    d = float(np.hypot(target.x - start.x, target.y - start.y))
    return pl, res, d


def test_certificate_leaves_open_only_generator_components(default_query):
    cs, probe, start, target = default_query
    pl, res, d = _quick_solution(cs, probe, start, target)
    ok, open_px = certify(cs, res.path, res.info["objective"], target, pl.weights, d)
    assert not ok and open_px is not None and open_px.any()
    assert not np.any(open_px & ~class_generators(cs, pl.weights))
    # an objective every class beats: all open; one none can beat: certified, none open
    ok_lo, open_lo = certify(cs, res.path, -1e9, target, pl.weights, d)
    assert ok_lo and not open_lo.any()
    ok_hi, open_hi = certify(cs, res.path, 1e9, target, pl.weights, d)
    assert not ok_hi and open_hi.sum() > open_px.sum()


def test_open_pixels_restrict_the_cuts_searched(default_query):
    cs, probe, start, target = default_query
    full, none, part = [], [], []
    a = corridor_warm_starts(cs, probe, start, target, k=3, log=full)
    b = corridor_warm_starts(cs, probe, start, target, k=3, log=none, open_pixels=np.zeros(cs.shape, bool))
    pl, res, d = _quick_solution(cs, probe, start, target)
    _, open_px = certify(cs, res.path, res.info["objective"], target, pl.weights, d)
    corridor_warm_starts(cs, probe, start, target, k=3, log=part, open_pixels=open_px)
    assert len(full) > len(part) > len(none) == 1         # the first (uncut) search always runs
    assert [c["cut"] for c in none] == [None]
    np.testing.assert_array_equal(a[0].points, b[0].points)   # the cheapest corridor is the same


def test_a_cut_the_cheapest_path_keeps_off_is_not_searched(default_query, monkeypatch):
    """The default query's open island lies in the start's disc, which cuts leave free:
    its cut does not reach the cheapest path, so it is not searched (the search would
    find that path again); searching it anyway gives the same corridors."""
    import stingnlp.planners.corridors as corridors

    cs, probe, start, target = default_query
    pl, res, d = _quick_solution(cs, probe, start, target)
    _, open_px = certify(cs, res.path, res.info["objective"], target, pl.weights, d)
    log, log_all = [], []
    got = corridor_warm_starts(cs, probe, start, target, k=3, log=log, open_pixels=open_px)
    assert any(e.get("skipped") for e in log)
    assert sum("expansions" in e for e in log) == 1               # the uncut search alone
    band = corridors.path_band
    monkeypatch.setattr(corridors, "path_band", lambda cs_, p, half=0: np.ones(cs_.shape, bool) if half else band(cs_, p, half))
    every = corridor_warm_starts(cs, probe, start, target, k=3, log=log_all, open_pixels=open_px)
    assert sum("expansions" in e for e in log_all) > 1 and not any(e.get("skipped") for e in log_all)
    assert len(got) == len(every)
    for a, b in zip(got, every):
        np.testing.assert_array_equal(a.points, b.points)


def test_restricted_search_finds_the_full_searchs_optimum(default_query):
    cs, probe, start, target = default_query
    res = NLPPlanner(cs, probe).plan(start, target, rng=0)
    assert res.ok and sn.validate(res.path, cs, probe, start, target, ds=0.5).ok
    assert "arc: not certified, corridor search" in res.info["attempts"]
    # every corridor of the unrestricted search, solved: none is better
    found = corridor_warm_starts(cs, probe, start, target, k=3)
    best = NLPPlanner(cs, probe).plan(start, target, initial=found, rng=0)
    assert best.ok
    assert res.info["objective"] <= best.info["objective"] + 1e-6
    again = NLPPlanner(cs, probe).plan(start, target, rng=5)
    np.testing.assert_array_equal(again.path.points, res.path.points)


def test_without_a_clear_arc_the_search_path_starts_the_quick_route():
    cs, probe, start, target = maze()
    assert arc_guess(cs, probe, start, target, 0.5) is None
    res = NLPPlanner(cs, probe).plan(start, target, rng=0)
    full = NLPPlanner(cs, probe, options=NLPOptions(quick=False)).plan(start, target, rng=0)
    assert res.ok and full.ok and sn.validate(res.path, cs, probe, start, target, ds=0.5).ok
    assert "search path: certified, no cheaper corridor" in res.info["attempts"]
    assert len(res.info["corridors"]) == 1                  # the uncut search only: no cut searched
    assert res.info["objective"] == pytest.approx(full.info["objective"], rel=1e-9)


def test_a_fresh_mesh_is_reported_as_build_not_query_time(default_query):
    cs, probe, start, target = default_query
    pl = NLPPlanner(cs, probe)
    res = pl.plan(start, target, rng=0)             # the quick route builds its mesh's solvers
    built = sum(pl.transcription(n).build_time for n in pl._solvers)
    assert res.ok and res.timings.get("build", 0.0) >= built


def test_two_corridors_still_take_the_cheaper_longer_one():
    cs, probe, start, target = two_corridors()
    for seed in (0, 1):
        res = NLPPlanner(cs, probe).plan(start, target, rng=seed)
        assert res.ok and sn.validate(res.path, cs, probe, start, target, ds=0.5).ok
        assert res.path.y.max() > 100.0                    # the lower, longer corridor


def test_derivatives_and_ipopt_settings_reach_the_solver(default_query, monkeypatch):
    import stingnlp.planners.nlp as nlp_module

    cs, probe, start, target = default_query
    arc = arc_guess(cs, probe, start, target, 0.5)
    js = {}
    for der, numpy_data in (("mx", True), ("taylor", True), ("taylor", False)):
        monkeypatch.setattr(nlp_module, "FIELD_DATA_NUMPY", numpy_data)
        pl = NLPPlanner(cs, probe, options=NLPOptions(derivatives=der))
        assert (pl._field_data() is not None) == (der == "taylor" and numpy_data)
        js[der, numpy_data] = pl.plan(start, target, initial=[arc]).info["objective"]
    assert js["mx", True] == pytest.approx(js["taylor", True], rel=1e-8)
    assert js["mx", True] == pytest.approx(js["taylor", False], rel=1e-8)
    capped = NLPPlanner(cs, probe, options=NLPOptions(ipopt={"max_iter": 2})).plan(start, target, initial=[arc])
    assert capped.info["last_attempt"].status == "Maximum_Iterations_Exceeded"


@pytest.mark.parametrize("kw", [{"derivatives": "fd"}, {"ipopt": 3}, {"ipopt": {1: 2}}])
def test_bad_solver_options_are_input_errors(kw):
    with pytest.raises(sn.InputError, match="expected"):
        NLPOptions(**kw)


def test_relaxed_free_disc_matches_the_whole_grid_formula(default_query):
    """The certificate's free pixels round an end point (the disc computed in its bounding
    box only) equal the disc over the whole grid, at the map's corners and edges, half a
    pixel off them and beyond them."""
    from stingnlp.planners.nlp_quick import _relaxed_free

    cs = default_query[0]
    h, w = cs.shape
    res = cs.resolution
    ii, jj = np.ogrid[0:h, 0:w]
    radius = cs.probe_diameter + 2 * res
    for row, col in [(0, 0), (h - 1, w - 1), (0.5, w - 1.5), (h / 2, -1.7), (-2.2, w / 3), (h + 1.4, w + 0.6),
                     (h / 2 + 0.3, w / 2 - 0.2)]:
        x, y = cs.pixel_to_world(row, col)
        r, c = cs.world_to_pixel(x, y)
        ref = ~np.asarray(cs.obstacle, bool) | (np.hypot((ii - r) * res, (jj - c) * res) <= radius)
        got = _relaxed_free(cs, [(float(x), float(y))])
        assert np.array_equal(got, ref), (row, col)


def test_nearest_pixels_are_each_components_least_off_the_guard_first_in_raster_order():
    """The certificate's ray origins: per component, the pixel of the least distance off
    the path's guard band (distance 0 only where the component has no other pixel), the
    first in raster order among equal distances (many ties: integer distances)."""
    from stingnlp.planners.nlp_quick import _nearest_pixels

    rng = np.random.default_rng(3)
    labels = rng.integers(0, 7, (23, 31)).astype(np.int32)
    dist = rng.integers(0, 4, labels.shape).astype(np.float32)
    labels[0, 0], dist[0, 0] = 7, 0.0                          # a component all under the band
    ids = np.array([5, 1, 3, 6, 7])
    rows, cols = _nearest_pixels(dist, labels, ids, 8)
    for k, lab in enumerate(ids):
        where = np.flatnonzero((labels == lab).ravel())
        d = dist.ravel()[where]
        off = where[d >= 1.0]
        best = off[np.argmin(dist.ravel()[off])] if off.size else where[np.argmin(d)]   # the first of the least
        assert (rows[k], cols[k]) == np.unravel_index(best, labels.shape)
    assert dist[rows[-1], cols[-1]] == 0.0 and dist[rows[:-1], cols[:-1]].min() >= 1.0


def test_rays_stop_where_every_sample_is_off_the_map():
    """The certificate's rays are cut at the corner farthest from any origin: the samples
    of the full-length rays (a map diagonal) past the cut are all off the map, and the
    ones before it are the same pixels."""
    import math

    from stingnlp.planners.nlp_quick import RAY_DIRECTIONS, _rays_from, _ray_steps

    h, w = 37, 53
    full = _ray_steps(int(math.ceil(math.hypot(h, w))) + 1)
    for rows, cols in (([0], [0]), ([h - 1], [w // 2]), ([18, 20], [26, 30]), ([5, 36], [52, 1])):
        ri, ci = _rays_from(np.array(rows), np.array(cols), h, w)
        m = ri.shape[2]
        assert ri.shape == (len(rows), RAY_DIRECTIONS, m) and m <= full[0].shape[1]
        fr = np.rint(np.asarray(rows, float)[:, None, None] + full[0]).astype(int)
        fc = np.rint(np.asarray(cols, float)[:, None, None] + full[1]).astype(int)
        assert np.array_equal(ri, fr[:, :, :m]) and np.array_equal(ci, fc[:, :, :m])
        past = (fr[:, :, m:] >= 0) & (fr[:, :, m:] < h) & (fc[:, :, m:] >= 0) & (fc[:, :, m:] < w)
        assert not past.any(), (rows, cols)


def test_an_obstacle_next_to_the_path_still_gets_a_bound():
    """A path passing within a pixel of an obstacle island (under its guard band): the
    island's rays start off the band, and the class round its other side is bounded
    (the long way round is dearer than the path), not −inf; the ray origin on the band
    (the old rule) bounded nothing."""
    from stingnlp.path import Path as SnPath
    from stingnlp.planners import nlp_quick

    img = np.full((80, 160), 51, np.uint8)
    img[5:75, 5:155] = 0                                       # accessible tissue
    img[30:70, 70:90] = 255                                    # an island below the path
    cs = sn.ConfigurationSpace.from_array(img, probe_diameter=2.0)
    top = 10 + int(np.flatnonzero(np.asarray(cs.obstacle, bool)[10:, 80])[0])   # the island's dilated top row
    y = cs.pixel_to_world(top - 0.6, 0)[1]
    x = np.linspace(20.0, 140.0, 241)
    path = SnPath.from_samples(x - x[0], x, np.full_like(x, y), np.zeros_like(x), np.zeros_like(x), ds=0.5)
    target = sn.Target(140.0, float(y))
    weights = NLPPlanner(cs, sn.Probe(rmin=35.0)).weights
    bounds, (labels, ids) = nlp_quick.class_bounds(cs, path, target, weights, components=True)
    island = labels[top + 5, 80]
    b = bounds[list(ids).index(island)]
    assert np.isfinite(b) and b > weights[0] * 120.0, b

