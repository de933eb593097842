"""The independent path validator in 3-D (imports no planner).

Same rules as :mod:`stingnlp.validate` (2-D); see :func:`validate3d`.
"""

from __future__ import annotations

from .validate import ValidationReport, Violation  # noqa: F401  (re-exported: one report type)


def validate3d(path, volume, probe, start, target, *, waive=(), ds=None) -> ValidationReport:
    """Check a :class:`~stingnlp.path3d.Path3D` against the volume, the probe and the query.

    Parameters
    ----------
    path : Path3D
    volume : Volume
    probe : Probe
    start : Pose3D or (x, y, z, dx, dy, dz)
    target : Target3D or (x, y, z)
    waive : iterable of str
        Checks to turn off (only ``"kappa_rate"``, for arc planners whose κ jumps);
        listed in the report's ``waived``.
    ds : float, optional
        The requested spacing; samples must be no further apart than it.

    Returns
    -------
    ValidationReport
        ``measured`` holds ``max_kappa``, ``max_kappa_rate``, ``min_clearance``,
        ``target_error`` and ``arrival_angle``.
    """
    raise NotImplementedError("validate3d: being written by 3d-core")
