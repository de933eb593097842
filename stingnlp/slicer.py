"""3D Slicer Markups export (markups schema v1.0.3).

One ``Curve`` markup in LPS (x, y negated from RAS), control points ≤ 1 mm apart with
per-point curvature and risk measurements, and one ``Fiducial`` markup with the entry and
the target (CONVENTIONS, 3-D).
"""

from __future__ import annotations

#: Largest spacing (mm) between the curve's control points.
MAX_POINT_SPACING = 1.0


def slicer_markups(path, volume=None) -> dict:
    """The Markups document (a dict) for a :class:`~stingnlp.path3d.Path3D`."""
    raise NotImplementedError("slicer_markups: being written by 3d-core")


def save_slicer(path, file, volume=None) -> None:
    """Write the Markups JSON of ``path`` to ``file`` (``*.mrk.json``)."""
    raise NotImplementedError("save_slicer: being written by 3d-core")
