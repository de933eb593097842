"""One planner interface: every registered planner takes the same call shape, refuses
malformed calls with InputError, and ``registry.plan`` turns each into BAD_INPUT."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import stingnlp as sn
from stingnlp.planners import registry
from stingnlp.planners.options import PlannerOptions

ROOT = Path(__file__).resolve().parents[1]
#: the registered planners of 2-D maps (a method may declare ``dims``)
def _planar(method):
    d = getattr(registry.spec(method), "dims", 2)
    return 2 in (tuple(d) if isinstance(d, (tuple, list, set, frozenset)) else (d,))


PLANAR = [m for m in registry.methods() if _planar(m)]
#: those with a stingnlp.planners.options.PlannerOptions (the NLP keeps its NLPOptions)
NON_NLP = [m for m in PLANAR if m != "nlp"]


@pytest.fixture(scope="module")
def case():
    cs = sn.ConfigurationSpace.from_image(ROOT / "maps" / "coronal.png", probe_diameter=2.0)
    c = cs.meta["default_case"]
    probe = sn.Probe(rmin=c["rmin"], diameter=2.0, kappa_rate_max=c["kappa_rate_max"])
    return cs, probe, sn.Pose(*c["start"]), sn.Target(*c["target"])


def options_class(method):
    """The options dataclass of a planner, from its ``options`` annotation's default."""
    fn = registry.get(method)
    mod = sys.modules[fn.__module__]
    classes = [v for v in vars(mod).values()
               if isinstance(v, type) and issubclass(v, PlannerOptions) and v is not PlannerOptions
               and v.__module__ == mod.__name__]
    ann = str(fn.__annotations__.get("options", ""))
    named = [c for c in classes if c.__name__ in ann]
    assert len(named) == 1, f"{method}: expected one options class in its signature, got {ann!r}"
    return named[0]


@pytest.mark.parametrize("method", NON_NLP)
def test_options_are_frozen_and_every_field_is_checked(method):
    cls = options_class(method)
    o = cls()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(o, cls.names()[0], None)
    for f in dataclasses.fields(cls):
        assert "check" in f.metadata, f"{cls.__name__}.{f.name} has no checker"
        with pytest.raises(sn.InputError, match=f.name):
            cls(**{f.name: "garbage"})


@pytest.mark.parametrize("method", NON_NLP)
def test_unknown_keyword_is_input_error_naming_the_allowed_ones(case, method):
    cs, probe, start, target = case
    fn = registry.get(method)
    with pytest.raises(sn.InputError, match="no_such_option") as exc:
        fn(cs, probe, start, target, no_such_option=1)
    for name in options_class(method).names():
        assert name in str(exc.value)


@pytest.mark.parametrize("method", PLANAR)
@pytest.mark.parametrize("bad", [{"initial": "garbage"}, {"rng": "garbage"}, {"ds": float("nan")},
                                 {"no_such_option": 1}, {"options": "garbage"}])
def test_registry_plan_turns_every_malformed_call_into_bad_input(case, method, bad):
    cs, probe, start, target = case
    res = registry.plan(cs, probe, start, target, method=method, waive=("kappa_rate",), **bad)
    assert res.status is sn.Status.BAD_INPUT, (method, bad, res.status, res.message)
    assert next(iter(bad)) in res.message


WRONG = [("max_tries", 0), ("tries", 0), ("time_limit", math.inf), ("time_limit", float("nan")),
         ("goal_bias", 1.5), ("max_iter", 2.5), ("max_iter", True), ("prune", "yes"), ("kappa_start", math.nan),
         ("max_expansions", 0)]


@pytest.mark.parametrize("method", NON_NLP)
def test_wrong_option_values_are_refused_not_changed(case, method):
    cs, probe, start, target = case
    fn = registry.get(method)
    names = options_class(method).names()
    tried = 0
    for name, value in WRONG:
        if name in names:
            tried += 1
            with pytest.raises(sn.InputError, match=name):
                fn(cs, probe, start, target, **{name: value})
    assert tried or method in ("cubic", "quartic")


@pytest.mark.parametrize("method", ["rgrrt", "globally-smooth"])
def test_options_object_and_keywords_give_the_same_path(case, method):
    cs, probe, start, target = case
    fn = registry.get(method)
    cls = options_class(method)
    a = fn(cs, probe, start, target, rng=3, max_tries=2)
    b = fn(cs, probe, start, target, rng=3, options=cls(max_tries=2))
    assert a.status is b.status is sn.Status.SOLVED
    np.testing.assert_array_equal(a.path.points, b.path.points)


def test_keywords_override_the_options_object(case):
    from stingnlp.planners.gradient import CubicOptions

    cs, probe, start, target = case
    res = sn.plan_cubic(cs, probe, start, target, options=CubicOptions(kappa_target=0.004), kappa_target=0.0)
    assert res.info["kappa_target"] == 0.0


def test_planners_fit_the_protocol_signature():
    import inspect

    for method in registry.methods():
        fn = registry.get(method)
        params = inspect.signature(fn).parameters
        names = list(params)
        assert names[:4] == ["cspace", "probe", "start", "target"], method
        for kw in ("options", "initial", "rng", "ds"):
            assert kw in params and params[kw].kind is inspect.Parameter.KEYWORD_ONLY, (method, kw)


def test_import_stingnlp_imports_no_planner():
    code = ("import sys, stingnlp; mods = sorted(m for m in sys.modules if m.startswith('stingnlp.planners') "
            "or m in ('matplotlib', 'casadi')); print(mods); stingnlp.plan_rgrrt; "
            "print('stingnlp.planners.rgrrt' in sys.modules, 'stingnlp.planners.nlp' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}, check=True).stdout.split("\n")
    assert out[0] == "[]", out
    assert out[1] == "True False", out
