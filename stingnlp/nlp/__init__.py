"""The NLP as a problem description, a kinematic model and a transcription.

* :mod:`~stingnlp.nlp.problem` — variables, parameters, constraints and named cost terms,
  declared as data (:func:`standard_problem` is the planner's problem);
* :mod:`~stingnlp.nlp.models` — the kinematic models (:class:`PlanarModel`) and the dense
  evaluator of a solved curve (:class:`PlanarCurve`);
* :mod:`~stingnlp.nlp.layout` — the layout table of a flat vector;
* :mod:`~stingnlp.nlp.transcription` — the mesh, the layouts, one ``nlpsol`` per mesh
  size, and :class:`Attempt`, the record of one solve;
* :mod:`~stingnlp.nlp.extras` — ready-made extra terms for ``NLPOptions(extra_costs=…,
  extra_constraints=…)``.

The planner built on them is :mod:`stingnlp.planners.nlp`.
"""

from .extras import keep_away, near_point_cost
from .layout import Block, Layout
from .models import PlanarCurve, PlanarModel
from .problem import Constraint, CostTerm, PathConstraint, Points, Problem, integral, standard_problem
from .transcription import Attempt, Stage, Transcription

__all__ = ["Attempt", "Block", "Constraint", "CostTerm", "Layout", "PathConstraint", "PlanarCurve", "PlanarModel",
           "Points", "Problem", "Stage", "Transcription", "integral", "keep_away", "near_point_cost",
           "standard_problem"]
