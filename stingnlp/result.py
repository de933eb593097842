"""Planning outcomes."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from .geometry import Pose, Target
from .path import Path
from .validate import ValidationReport


class Status(str, enum.Enum):
    """How a planning query ended."""

    SOLVED = "solved"                  #: a path that passed the validator
    NO_PATH = "no_path"                #: none found within the budget (or none exists)
    BAD_INPUT = "bad_input"            #: the query was malformed (``sn.plan`` only; plan_* raise)
    SOLVER_FAILURE = "solver_failure"  #: the optimiser failed; ``path`` is a valid fallback if any


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns.

    Attributes
    ----------
    status : Status
    path : Path or None
        Set when ``status`` is SOLVED, and for SOLVER_FAILURE when a valid fallback
        path exists (``fallback`` is then true).  Always validated.
    report : ValidationReport or None
        The validator's report on ``path`` (or on the rejected candidate when no path).
    method : str
    start, target : Pose, Target
    timings : dict
        Seconds per stage (e.g. ``tree``, ``smooth``, ``build``, ``solve``, ``validate``).
    info : dict
        Planner specifics: iterations, IPOPT status, the tree, control points, ...
    message : str
        A one-line human explanation.
    fallback : bool
        ``path`` is not the planner's answer but the best valid path it had (e.g. the
        warm start after IPOPT failed).
    """

    status: Status
    path: Path | None
    report: ValidationReport | None
    method: str
    start: Pose | None = None
    target: Target | None = None
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    message: str = ""
    fallback: bool = False

    @property
    def ok(self) -> bool:
        """A valid path was found."""
        return self.status is Status.SOLVED

    @property
    def costs(self) -> dict:
        return self.path.costs if self.path is not None else {}

    @property
    def time(self) -> float:
        return float(sum(self.timings.values()))

    def __repr__(self) -> str:
        c = self.costs
        costs = f", length={c['length']:.1f} mm, risk={c['risk']:.2f}" if c else ""
        return f"PlanResult({self.method}: {self.status.value}{costs}, {self.time:.3f} s)"
