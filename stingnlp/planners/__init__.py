"""Planners.  Every one has the call shape

    plan_x(cspace, probe, start, target, *, initial=None, rng=None, ds=0.5, **options) -> PlanResult

and returns a SOLVED result only with a path that passed :func:`stingnlp.validate`.
"""
