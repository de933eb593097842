"""stingnlp — continuous-curvature path planning for a steerable neurosurgical probe.

Citations "thesis x.y", "eq. n", "Algorithm n" throughout the package refer to
M. Bano, *Continuous Curvature Path Planning for a Neurosurgical Flexible Probe*, MSc
thesis, 2011.  Units, frames and file formats are fixed in the README's "Conventions in
brief" (mm, rad, 1/mm; x right, y down, θ from +x towards +y).

A sketch of use::

    import stingnlp as sn
    cspace = sn.ConfigurationSpace.from_image("maps/coronal.png", probe_diameter=2.0)
    probe = sn.Probe(rmin=35.0, kappa_rate_max=0.002)
    start, target = sn.Pose(12, 52, 0.412), sn.Target(48, 94)
    guess = sn.plan_rgrrt(cspace, probe, start, target, rng=0)
    result = sn.plan_nlp(cspace, probe, start, target, initial=guess)
    result.status, result.path.costs
    sn.validate(result.path, cspace, probe, start, target).ok
    sn.plot.plot_plan(result, cspace)

Every planner has the call shape ``plan_x(cspace, probe, start, target, *, options=None,
initial=None, rng=None, ds=0.5, **kw) -> PlanResult`` (``options`` its frozen options
dataclass, ``kw`` its fields) and returns ``Status.SOLVED`` only with a path that passed
:func:`validate`.  ``plan(..., method=...)`` picks one by name.  Planner modules (and
CasADi, matplotlib) are imported on first use of a name, not by ``import stingnlp``.
"""

from __future__ import annotations

import importlib
from typing import Any

from .cspace import LEVEL_NAMES, LEVEL_VALUES, ConfigurationSpace, quantise
from .errors import InputError
from .geometry import Pose, Target
from .geometry3d import Pose3D, Target3D
from .path import Path, path_costs
from .probe import DEFAULT_KAPPA_RATE_MAX, Probe
from .result import PlanResult, Status
from .validate import ValidationReport, Violation, validate

#: Names imported from a submodule on first use (``module:attribute``), so that
#: ``import stingnlp`` imports no planner (nor matplotlib) until one is used.
_LAZY = {
    "plan": "planners.registry", "available_methods": "planners.registry",
    "plan_rgrrt": "planners.rgrrt", "plan_globally_smooth": "planners.bezier",
    "plan_locally_smooth": "planners.locally_smooth",
    "plan_cubic": "planners.gradient", "plan_quartic": "planners.gradient", "heading_sweep": "planners.gradient",
    "plan_nlp": "planners.nlp", "planner_for": "planners.nlp", "NLPPlanner": "planners.nlp",
    "NLPOptions": "planners.nlp",
    "select_paths": "select", "run_many": "select",
    "plan_many": "batch", "search_entries": "entries",
    "Volume": "volume", "Path3D": "path3d", "validate3d": "validate3d",
}
_LAZY_MODULES = ("plot",)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    elif name in _LAZY_MODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | set(_LAZY_MODULES))


__version__ = "0.1.0"

__all__ = [
    "ConfigurationSpace", "quantise", "LEVEL_NAMES", "LEVEL_VALUES",
    "InputError", "Pose", "Target", "Path", "path_costs", "Probe", "DEFAULT_KAPPA_RATE_MAX",
    "PlanResult", "Status", "ValidationReport", "Violation", "validate",
    "plan", "available_methods", "plan_rgrrt", "plan_globally_smooth", "plan_locally_smooth",
    "plan_cubic", "plan_quartic", "heading_sweep", "plan_nlp", "planner_for", "NLPPlanner", "NLPOptions",
    "select_paths", "run_many", "plot", "plan_many", "search_entries",
    "Volume", "Pose3D", "Target3D", "Path3D", "validate3d",
]
