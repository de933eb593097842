"""The quick warm start of the 3-D NLP: the single planar arc through the target.

Before any tree is grown, :class:`~stingnlp.planners.nlp3d.NLP3DPlanner` tries the one
arc from the start pose through the target point (in the plane of T and q − p,
:func:`~stingnlp.planners.arcs3d.arc_to`) when it turns by less than π, keeps
|κ| ≤ κmax, fits in ``probe.max_length`` and is clear under the tree planners' own edge
check (:class:`~stingnlp.planners.rrt3d.EdgeChecker3D`: clearance ≥ ``CHECK_MARGIN``
every ``CHECK_STEP`` mm, the entry rule in the first probe diameter).  It is what the
RG-RRT shoots from its root, and on the bundled-volume cases where it is clear the
smoothed tree (:func:`~.smooth3d.plan_smooth3d`) returns that same single arc after
20–40 ms of tree growth, fitting and validation; here it costs a clearance check.

It is only a warm start (κ jumps from 0 to the arc's at the start, so the κ' bound is
waived on it, as on RG-RRT's arcs, and it is never a fallback answer: its status is
NO_PATH): the NLP makes κ continuous, imposes the target's direction, and its solution
is validated.  When the NLP finds no valid path from it, the planner grows the trees as
before.  No randomness: the same query gives the same arc.

Tried and left out: the shortest clear chain of two arcs (8 turning directions × κ of
0, ½, 1 κmax × first lengths 5–45 mm) when the single arc is blocked.  With the edge
check's margin it halved the summed time of 18 blocked queries (6 cases × 3 seeds; the
trees' 1–2.4 s outliers gone) at the same J, but from a chain hugging the ventricle of
``test_nlp3d``'s ball the NLP ended infeasible or in a worse local optimum (its cone
arrival no longer active); with a 2 mm margin no chain was clear on those cases.
"""

from __future__ import annotations

import math

from ..result import PlanResult, Status
from .arcs3d import arc_to
from .rrt3d import EdgeChecker3D, chain_frames, make_path

METHOD = "arc3d"


def quick_arc(volume, probe, start, target, ds: float) -> PlanResult | None:
    """The single clear arc from ``start`` (Pose3D) through ``target`` (Target3D) as a
    warm start, or None when there is none.

    Parameters
    ----------
    volume : Volume
    probe : Probe
    start : Pose3D
    target : Target3D
        Checked by the caller.
    ds : float
        Sample spacing (mm) of the returned path.

    Returns
    -------
    PlanResult or None
        Status NO_PATH (it is no validated answer: its report is None, its path —
        ``kappa_rate`` waived — passed the tree planners' edge check only) with the arc
        as ``path``, so the NLP's ``info["initial"]`` carries its costs; ``info``:
        ``arcs`` (one (κ, length) pair).
    """
    arc = arc_to(start.position, start.direction, target.position)
    if arc is None or arc.kappa > probe.kappa_max or not math.isfinite(arc.length):
        return None
    # the arc to a point turns by 2·atan2(b, a) < π only when the point is ahead
    if float((target.position - start.position) @ start.direction) <= 0.0:
        return None
    if not EdgeChecker3D(volume, probe)(arc, 0.0):
        return None
    path = make_path(*chain_frames([arc], ds), METHOD, start, target, probe, ("kappa_rate",), volume)
    return PlanResult(Status.NO_PATH, path, None, METHOD, start, target, {}, {"arcs": [(arc.kappa, arc.length)]},
                      "a warm start only (κ jumps at the start)", False)
