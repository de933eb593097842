"""The refinement loop (:func:`stingnlp.nlp.refine.solve_refined`) on a stub problem: which
meshes and margins it tries, and that a collision that was the mesh's gets 2N at the
first margin when growing the margin leads nowhere."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from stingnlp.nlp import refine

#: The stub's narrow passage: below this N the solution collides between field points;
#: a margin above FITS does not fit (IPOPT "infeasible").
COLLIDES_BELOW_N = 112
FITS = 0.6


class _Report:
    def __init__(self, collides):
        self.ok = not collides

    def kinds(self):
        return set() if self.ok else {"collision"}


def _stub(tried):
    def transcription(n):
        def solve(x, p, bounds, st, lam):
            tried.append((n, round(st["margin"], 6)))
            ok = st["margin"] <= FITS + 1e-12
            return SimpleNamespace(success=ok, status="Solve_Succeeded" if ok else "Infeasible_Problem_Detected",
                                   values={"n": n}, duals=None, n=n, margin=st["margin"])
        return SimpleNamespace(params=lambda q: None, bounds=lambda st, pins: None, pack=lambda g: g, solve=solve)

    planner = SimpleNamespace(options=SimpleNamespace(refinements=2, margin=0.3, n_max=192),
                              model=SimpleNamespace(resize=lambda values, n: {"n": n}))

    def check(att, tr, q):
        return "path", _Report(att.n < COLLIDES_BELOW_N), {}

    return planner, transcription, check


def _solve(tried):
    planner, transcription, check = _stub(tried)
    return refine.solve_refined(planner, {"n": 56}, 56, lambda g: None, lambda m, b: {"margin": m},
                                lambda g: {}, check, lambda stage: _Null(), margin_step=0.3,
                                transcription=transcription, retry_finer=True)


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_a_collision_of_the_mesh_gets_2n_at_the_first_margin():
    tried = []
    path, report, att, broken = _solve(tried)
    assert path == "path" and report.ok and att.n == 112 and att.margin == pytest.approx(0.3)
    # the loop first: the margin grown at N = 56, then 2N with the margin grown again
    # (does not fit); then the first collided solution on 2N at the first margin
    assert tried == [(56, 0.3), (56, 0.6), (112, 1.2), (112, 0.3)]


def test_without_the_retry_the_loop_gives_no_path(monkeypatch):
    monkeypatch.setattr(refine, "RETRY_FIRST_COLLISION", False)
    tried = []
    path, report, att, _ = _solve(tried)
    assert path is None and report is None and not att.success
    assert tried == [(56, 0.3), (56, 0.6), (112, 1.2)]
