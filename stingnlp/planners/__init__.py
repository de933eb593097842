"""Planners.  Every one has the call shape (:class:`.options.Planner`)

    plan_x(cspace, probe, start, target, *, options=None, initial=None, rng=None, ds=0.5, **kw) -> PlanResult

where ``options`` is the planner's frozen options dataclass (keyword arguments of its
field names replace fields; any other keyword is an InputError), and returns a SOLVED
result only with a path that passed :func:`stingnlp.validate`.
"""
