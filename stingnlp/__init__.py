"""stingnlp — continuous-curvature path planning for a steerable neurosurgical probe.

A sketch of use::

    import stingnlp as sn
    cspace = sn.ConfigurationSpace.from_image("maps/coronal.png", probe_diameter=2.0)
    probe = sn.Probe(rmin=35.0, kappa_rate_max=0.002)
    result = sn.plan_globally_smooth(cspace, probe, sn.Pose(30, 30, 0.785), sn.Target(65, 80), rng=0)
    result.status, result.path.costs
    sn.validate(result.path, cspace, probe, result.start, result.target).ok
"""

from .cspace import LEVEL_NAMES, LEVEL_VALUES, ConfigurationSpace, quantise
from .errors import InputError
from .geometry import Pose, Target
from .path import Path, path_costs
from .probe import DEFAULT_KAPPA_RATE_MAX, Probe
from .result import PlanResult, Status
from .validate import ValidationReport, Violation, validate

__version__ = "0.1.0"

__all__ = [
    "ConfigurationSpace", "quantise", "LEVEL_NAMES", "LEVEL_VALUES",
    "InputError", "Pose", "Target", "Path", "path_costs", "Probe", "DEFAULT_KAPPA_RATE_MAX",
    "PlanResult", "Status", "ValidationReport", "Violation", "validate",
]
