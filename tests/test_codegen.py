"""The NLP's SX functions compiled once per installation (stingnlp.nlp.codegen)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import stingnlp as sn
from stingnlp.errors import InputError
from stingnlp.nlp import codegen

needs_cc = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder of its own (``$STINGNLP_CACHE_DIR``)."""
    monkeypatch.setenv("STINGNLP_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def small_function():
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    f = ca.vertcat(ca.sin(x[0]) * x[1] ** 2 + p[0], ca.exp(-x[2] * p[1]), ca.fmax(x[0], x[2]) / (1 + x[1] ** 2))
    return ca.Function("small_fn", [x, p], [f, ca.jacobian(f, x)])


def evaluate(f, args):
    return [np.asarray(v) for v in f(*args)]


@needs_cc
def test_a_compiled_function_gives_the_same_numbers_and_is_loaded_from_the_cache(cache, monkeypatch):
    f = small_function()
    # no cache folder yet: "cached" hands the function back, nothing hashed or compiled
    assert codegen.compiled([f], "cached")[0] is f
    assert not cache.exists()
    g = codegen.compiled([f], "compile")[0]
    assert g.class_name() == "External" and f.class_name() == "SXFunction"
    assert len(list(codegen.cache_dir().glob("small_fn-*.so"))) == 1
    rng = np.random.default_rng(0)
    for _ in range(20):
        args = [rng.normal(size=3), rng.normal(size=2)]
        for a, b in zip(evaluate(f, args), evaluate(g, args)):
            assert np.array_equal(a, b)             # bit for bit
    # a later process finds it: loaded, not compiled again
    monkeypatch.setattr(codegen, "_compile", lambda *a: pytest.fail("compiled again"))
    for mode in ("cached", "compile"):
        assert codegen.compiled([f], mode)[0].class_name() == "External"
    assert codegen.compiled([f], "off")[0] is f
    # one the cache cannot hold (no file of its name and sizes) is not even hashed
    other = ca.Function("other_fn", [ca.SX.sym("x", 2)], [ca.SX.sym("x", 2) * 0 + 1])
    with monkeypatch.context() as mp:
        mp.setattr(codegen, "key", lambda g: pytest.fail(f"{g.name()} hashed"))
        assert codegen.compiled([other], "cached")[0] is other
    # another function is another file
    h = ca.Function("small_fn", [ca.SX.sym("x", 3), ca.SX.sym("p", 2)], [ca.SX(1), ca.SX(2)])
    assert codegen.key(h) != codegen.key(f)
    assert codegen.compiled([h], "cached")[0] is h


def test_no_compiler_warns_and_runs_uncompiled(cache, monkeypatch):
    f = small_function()
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        assert codegen.compiled([f], "compile")[0] is f


def test_a_failed_compilation_warns_and_runs_uncompiled(cache, monkeypatch):
    f = small_function()
    monkeypatch.setattr(codegen, "compiler", lambda: "false")        # exits 1, writes nothing
    with pytest.warns(RuntimeWarning, match="compiling the NLP's functions failed"):
        assert codegen.compiled([f], "compile")[0] is f
    assert not list(cache.rglob("*.so")) and not list(cache.rglob("*.tmp"))


def test_a_cache_folder_that_cannot_be_written_warns_and_runs_uncompiled(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("STINGNLP_CACHE_DIR", str(blocker / "cache"))      # under a file: no mkdir
    f = small_function()
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    with pytest.warns(RuntimeWarning, match="could not compile"):
        assert codegen.compiled([f], "compile")[0] is f


def test_the_mode_is_checked():
    with pytest.raises(InputError, match="codegen"):
        sn.NLPOptions(codegen="fast")
    with pytest.raises(ValueError, match="codegen"):
        codegen.compiled([small_function()], "fast")


@needs_cc
def test_the_compiled_spline_kernel_is_the_virtual_machine_s_bit_for_bit(cache, coronal):
    cs = coronal[0]
    data, m = cs.fields_data, 21
    pts = np.random.default_rng(1).uniform(-10, 160, size=(m, 2))        # in and around the map
    vm, fast, ref = (np.full((m, 2 + 14), np.nan) for _ in range(3))
    data.filler(m, "off", vm=True)(pts, vm)
    data.filler(m, "compile")(pts, fast)
    data.fill(pts, ref)                                                 # numpy's
    assert np.array_equal(vm, fast, equal_nan=True)
    assert np.allclose(fast[:, 2:], ref[:, 2:], rtol=0, atol=1e-12 * np.abs(ref[:, 2:]).max())
    # uncompiled, the filler is numpy's own
    assert data.filler(m, "off") == data.fill


@needs_cc
def test_a_planner_with_compiled_functions_plans_what_the_uncompiled_one_does(cache, coronal, monkeypatch):
    cs, probe, start, target = coronal
    # a coarse mesh (N = 8) compiles in a few seconds
    mesh = {"spacing": 20.0, "n_min": 8}
    plain = sn.NLPPlanner(cs, probe, options=sn.NLPOptions(codegen="off", **mesh)).plan(start, target, rng=0)
    built = sn.NLPPlanner(cs, probe, options=sn.NLPOptions(codegen="compile", **mesh)).plan(start, target, rng=0)
    assert plain.ok and built.ok
    assert sorted(p.name.split("-")[0] for p in codegen.cache_dir().glob("*.so")) >= [
        "grad_f_sx", "jac_g_sx", "kinematics", "nlp_fg_sx", "nlp_hess_sx"]
    assert sn.validate(built.path, cs, probe, start, target, ds=0.5).ok
    # the same solve to rounding (the compiled spline kernel sums in another order than numpy)
    assert built.info["attempts"] == plain.info["attempts"]
    assert built.info["attempt"].iterations == plain.info["attempt"].iterations
    assert built.info["objective"] == pytest.approx(plain.info["objective"], rel=1e-9)
    assert np.allclose(built.path.points, plain.path.points, rtol=0, atol=1e-6)
    # the compiled functions have no derivatives: nothing is built through them (no
    # gradient of the Lagrangian for the parameters' multipliers, which nothing reads;
    # building it by finite differences took 12 s at N = 96)
    planner = sn.NLPPlanner(cs, probe, options=sn.NLPOptions(**mesh))
    with pytest.raises(RuntimeError):
        planner.transcription(built.info["attempt"].n).solver.get_function("nlp_grad")
    # a new process finds everything compiled: the same plan bit for bit, nothing compiled
    monkeypatch.setattr(codegen, "_compile", lambda *a: pytest.fail("compiled again"))
    again = sn.NLPPlanner(cs, probe, options=sn.NLPOptions(**mesh)).plan(start, target, rng=0)
    assert np.array_equal(again.path.points, built.path.points)
    assert again.info["objective"] == built.info["objective"]
