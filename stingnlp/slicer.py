"""3D Slicer Markups export (Slicer's markups schema v1.0.3).

CONVENTIONS (3-D): one ``Curve`` markup in LPS (x and y negated from our RAS world),
``coordinateUnits`` mm, control points ≤ :data:`MAX_POINT_SPACING` apart along the path
(Slicer draws a spline through them), each with ``positionStatus`` "defined", and
per-point measurements (``controlPointValues``) of curvature and risk; and one
``Fiducial`` markup with the entry and the target.  Slicer reads the file with
*File → Add Data* (``*.mrk.json``).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

#: The schema URL Slicer writes into ``@schema``.
SCHEMA_URL = ("https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/"
              "Resources/Schema/markups-schema-v1.0.3.json#")
#: Largest spacing (mm) between the curve's control points.
MAX_POINT_SPACING = 1.0
#: RAS → LPS (and back): negate x and y.
RAS_TO_LPS = np.array([-1.0, -1.0, 1.0])


def _point(i: int, label: str, xyz_ras, description: str = "") -> dict:
    return {
        "id": str(i + 1),
        "label": label,
        "description": description,
        "associatedNodeID": "",
        "position": [float(v) for v in np.asarray(xyz_ras, float) * RAS_TO_LPS],
        "orientation": [-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0],
        "selected": True,
        "locked": True,
        "visibility": True,
        "positionStatus": "defined",
    }


def _measurement(name: str, units: str, description: str, values=None, value=None) -> dict:
    m = {"name": name, "enabled": False, "units": units, "description": description, "printFormat": "%-#4.4g %s"}
    if value is not None:
        m["value"] = float(value)
    if values is not None:
        m["controlPointValues"] = [float(v) for v in values]
    return m


def control_point_indices(path, max_spacing: float = MAX_POINT_SPACING) -> np.ndarray:
    """Indices of the path samples used as control points: every ``stride``-th sample
    (``stride·ds ≤ max_spacing``) and the last one."""
    stride = max(1, int(math.floor(max_spacing / path.ds + 1e-9)))
    idx = np.arange(0, len(path.s), stride)
    if idx[-1] != len(path.s) - 1:
        idx = np.append(idx, len(path.s) - 1)
    return idx


def slicer_markups(path, volume: Any = None, *, name: str = "stingnlp path") -> dict:
    """The Markups document (a dict) for a :class:`~stingnlp.path3d.Path3D`.

    Parameters
    ----------
    path : Path3D
        If its spacing exceeds :data:`MAX_POINT_SPACING`, it is resampled at that spacing.
    volume : Volume, optional
        Gives the per-point ``risk`` measurement (raw risk 0..1) and the volume's name.
    name : str
        The curve's name in Slicer.
    """
    if path.ds > MAX_POINT_SPACING * (1 + 1e-9):
        path = path.resampled(MAX_POINT_SPACING)
    idx = control_point_indices(path)
    pts = path.points[idx]
    curve_pts = [_point(n, f"P-{n + 1}", p) for n, p in enumerate(pts)]
    meas = [
        _measurement("length", "mm", "Arc length of the planned path.", value=path.length),
        _measurement("curvature", "1/mm", "Curvature |dT/ds| of the planned path at each control point.",
                     values=path.kappa[idx]),
    ]
    if volume is not None:
        meas.append(_measurement("risk", "", "Risk 0..1 (level/5) of the volume at each control point.",
                                 values=volume.risk(pts)))
    desc = f"method {path.method}" if path.method else ""
    curve = {
        "type": "Curve",
        "name": name,
        "description": desc,
        "coordinateSystem": "LPS",
        "coordinateUnits": "mm",
        "locked": True,
        "fixedNumberOfControlPoints": True,
        "labelFormat": "%N-%d",
        "controlPoints": curve_pts,
        "measurements": meas,
        "display": {"visibility": True, "opacity": 1.0, "color": [0.4, 1.0, 1.0], "lineThickness": 0.2,
                    "pointLabelsVisibility": False, "glyphScale": 1.0},
    }
    entry = path.start.position if path.start is not None else path.points[0]
    target = path.target.position if path.target is not None else path.points[-1]
    fid = {
        "type": "Fiducial",
        "name": f"{name} entry and target",
        "coordinateSystem": "LPS",
        "coordinateUnits": "mm",
        "locked": True,
        "labelFormat": "%N-%d",
        "controlPoints": [_point(0, "entry", entry, "entry point (burr hole)"),
                          _point(1, "target", target, "target")],
        "measurements": [],
        "display": {"visibility": True, "opacity": 1.0, "color": [1.0, 0.5, 0.5], "glyphScale": 2.0},
    }
    doc: dict[str, Any] = {"@schema": SCHEMA_URL, "markups": [curve, fid]}
    vname = str(getattr(volume, "name", None) or "")
    if vname:
        doc["stingnlp"] = {"volume": vname, "frame_of_path": "RAS"}
    return doc


def save_slicer(path, file, volume=None, **kw) -> None:
    """Write the Markups JSON of ``path`` to ``file`` (``*.mrk.json``), full precision."""
    with open(file, "w") as fh:
        json.dump(slicer_markups(path, volume, **kw), fh, indent=1)
        fh.write("\n")


def curve_points_ras(doc: dict) -> np.ndarray:
    """The ``Curve`` markup's control points of a Markups document, back in RAS (N, 3)."""
    curve = next(m for m in doc["markups"] if m.get("type") == "Curve")
    flip = RAS_TO_LPS if curve.get("coordinateSystem", "LPS") == "LPS" else np.ones(3)
    return np.array([cp["position"] for cp in curve["controlPoints"]], float) * flip
