"""stingnlp — continuous-curvature path planning for a steerable neurosurgical probe.

A sketch of use::

    import stingnlp as sn
    cspace = sn.ConfigurationSpace.from_image("maps/coronal.png", probe_diameter=2.0)
    probe = sn.Probe(rmin=35.0, kappa_rate_max=0.002)
    start, target = sn.Pose(12, 52, 0.412), sn.Target(48, 94)
    guess = sn.plan_rgrrt(cspace, probe, start, target, rng=0)
    result = sn.plan_nlp(cspace, probe, start, target, initial=guess)
    result.status, result.path.costs
    sn.validate(result.path, cspace, probe, start, target).ok
    sn.plot.plan(result, cspace)

Every planner has the call shape ``plan_x(cspace, probe, start, target, *, initial=None,
rng=None, ds=0.5, ...) -> PlanResult`` and returns ``Status.SOLVED`` only with a path
that passed :func:`validate`.  ``plan(..., method=...)`` picks one by name.
"""

from . import plot
from .batch import plan_many
from .cspace import LEVEL_NAMES, LEVEL_VALUES, ConfigurationSpace, quantise
from .entries import search_entries
from .errors import InputError
from .geometry import Pose, Target
from .geometry3d import Pose3D, Target3D
from .path import Path, path_costs
from .path3d import Path3D
from .planners.bezier import plan_globally_smooth
from .planners.gradient import heading_sweep, plan_cubic, plan_quartic
from .planners.locally_smooth import plan_locally_smooth
from .planners.nlp import NLPOptions, NLPPlanner, plan_nlp, planner_for
from .planners.registry import available_methods, plan
from .planners.rgrrt import plan_rgrrt
from .probe import DEFAULT_KAPPA_RATE_MAX, Probe
from .result import PlanResult, Status
from .select import run_many, select_paths
from .validate import ValidationReport, Violation, validate
from .validate3d import validate3d
from .volume import Volume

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
