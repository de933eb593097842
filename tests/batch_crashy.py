"""Planners that misbehave, for tests/test_batch.py (registered there as methods).

``plan_raises`` raises inside the worker (a planner bug); ``plan_exits`` kills its worker
process with ``os._exit``; ``plan_exits_if_flag`` does so only while the file named by
the environment variable ``STINGNLP_TEST_KILL_FLAG`` exists, and is the RG-RRT otherwise
(an interruption that does not happen again on the resumed run).
"""

from __future__ import annotations

import os

#: Exit status of a killed worker.
KILLED = 13


def plan_raises(cspace, probe, start, target, **kw):
    raise RuntimeError("simulated solver crash")


def plan_exits(cspace, probe, start, target, **kw):
    os._exit(KILLED)


def plan_exits_if_flag(cspace, probe, start, target, **kw):
    flag = os.environ.get("STINGNLP_TEST_KILL_FLAG")
    if flag and os.path.exists(flag):
        os._exit(KILLED)
    from stingnlp.planners.rgrrt import plan_rgrrt

    return plan_rgrrt(cspace, probe, start, target, **kw)
