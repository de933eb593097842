"""3D Slicer Markups export, checked field by field against Slicer's markups schema v1.0.3.

The schema (Slicer/Slicer, Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json)
is not ours to copy and CI has no network, so its rules are written out by hand below:
the required fields (top level ``@schema`` and ``markups``; ``type`` in each markup),
and the type (and enum or range) of every property the schema names that we write.
"""

import json
import math

import numpy as np
import pytest

from stingnlp.geometry3d import Pose3D, Target3D
from stingnlp.path3d import Path3D
from stingnlp.slicer import MAX_POINT_SPACING, curve_points_ras, slicer_markups
from stingnlp.volume import Volume

#: Control points back in RAS against the path: they are path samples, so exact up to
#: the sign flip; the brief's bound is 0.01 mm.
MAP_BACK_TOL = 0.01

MARKUP_TYPES = {"Fiducial", "Line", "Angle", "Curve", "ClosedCurve", "Plane", "ROI"}
POSITION_STATUS = {"undefined", "preview", "defined"}


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _numbers(v, n=None, lo=None, hi=None):
    ok = isinstance(v, list) and all(_num(x) for x in v) and (n is None or len(v) == n)
    return ok and all((lo is None or x >= lo) and (hi is None or x <= hi) for x in v)


def check_markups_schema(doc):
    """Hand-written checks of markups-schema-v1.0.3: required fields and their types."""
    assert isinstance(doc, dict)
    assert "@schema" in doc and isinstance(doc["@schema"], str)
    assert "markups-schema-v1.0.3" in doc["@schema"]
    assert "markups" in doc and isinstance(doc["markups"], list)
    for m in doc["markups"]:
        assert isinstance(m, dict) and "type" in m
        assert isinstance(m["type"], str) and m["type"] in MARKUP_TYPES
        str_props = ("name", "labelFormat", "roiType", "planeType", "sizeMode", "description")
        for k in str_props:
            if k in m:
                assert isinstance(m[k], str), k
        if "coordinateSystem" in m:
            assert m["coordinateSystem"] in ("LPS", "RAS")
        if "coordinateUnits" in m:
            u = m["coordinateUnits"]
            assert (isinstance(u, str) and u in ("mm", "um")) or (
                isinstance(u, list) and len(u) == 3 and all(isinstance(x, str) for x in u))
        for k in ("locked", "fixedNumberOfControlPoints"):
            if k in m:
                assert isinstance(m[k], bool), k
        for k, n in (("center", 3), ("normal", 3), ("size", 3), ("planeBounds", 4), ("objectToBase", 16),
                     ("baseToNode", 16), ("orientation", 9)):
            if k in m:
                assert _numbers(m[k], n), k
        assert isinstance(m.get("controlPoints", []), list)
        for cp in m.get("controlPoints", []):
            assert isinstance(cp, dict)
            for k in ("id", "label", "description", "associatedNodeID"):
                if k in cp:
                    assert isinstance(cp[k], str), k
            if "position" in cp:
                assert _numbers(cp["position"], 3)
            if "orientation" in cp:
                assert _numbers(cp["orientation"], 9)
            for k in ("selected", "locked", "visibility"):
                if k in cp:
                    assert isinstance(cp[k], bool), k
            if "positionStatus" in cp:
                assert isinstance(cp["positionStatus"], str) and cp["positionStatus"] in POSITION_STATUS
        disp = m.get("display", {})
        assert isinstance(disp, dict)
        for k in ("visibility", "propertiesLabelVisibility", "pointLabelsVisibility", "useGlyphScale",
                  "sliceProjection", "handlesInteractive"):
            if k in disp:
                assert isinstance(disp[k], bool), k
        for k in ("opacity", "sliceProjectionOpacity"):
            if k in disp:
                assert _num(disp[k]) and 0.0 <= disp[k] <= 1.0, k
        for k in ("color", "selectedColor", "activeColor", "sliceProjectionColor"):
            if k in disp:
                assert _numbers(disp[k], 3, 0.0, 1.0), k
        for k in ("textScale", "glyphScale", "glyphSize", "lineThickness"):
            if k in disp:
                assert _num(disp[k]) and disp[k] >= 0.0, k
        assert isinstance(m.get("measurements", []), list)
        for ms in m.get("measurements", []):
            assert isinstance(ms, dict)
            for k in ("name", "description", "printFormat"):
                if k in ms:
                    assert isinstance(ms[k], str), k
            if "enabled" in ms:
                assert isinstance(ms["enabled"], bool)
            if "value" in ms:
                assert _num(ms["value"])
            if "units" in ms:
                u = ms["units"]
                assert isinstance(u, str) or (isinstance(u, list) and len(u) == 3 and all(isinstance(x, str) for x in u))
            if "controlPointValues" in ms:
                assert _numbers(ms["controlPointValues"])


@pytest.fixture(scope="module")
def case():
    A = np.diag([-1.0, 1.0, 1.0, 1.0])  # an LAS volume: the x flip is the affine's business
    A[:3, 3] = [30.0, -30.0, -30.0]
    data = np.zeros((61, 61, 61), np.uint8)
    data[:, :, :25] = 153
    vol = Volume.from_array(data, A, name="box.nii.gz")
    r = 30.0
    u = np.linspace(0, 1.2, 3000)
    P = np.c_[r * np.sin(u) - 15, 10 * u, r * np.cos(u) - 20]
    p = Path3D.from_positions(P, ds=0.3)
    p = p.with_meta(method="test", start=Pose3D(*p.points[0], *p.tangents[0]), target=Target3D(*p.points[-1]))
    return vol, p


def test_document_meets_the_schema_and_conventions(case, tmp_path):
    vol, p = case
    f = tmp_path / "plan.mrk.json"
    p.save_slicer(f, vol)
    doc = json.loads(f.read_text())
    check_markups_schema(doc)
    types = [m["type"] for m in doc["markups"]]
    assert types == ["Curve", "Fiducial"]
    curve, fid = doc["markups"]
    for m in (curve, fid):
        assert m["coordinateSystem"] == "LPS" and m["coordinateUnits"] == "mm"
        assert all(cp["positionStatus"] == "defined" for cp in m["controlPoints"])
    n = len(curve["controlPoints"])
    names = {ms["name"]: ms for ms in curve["measurements"]}
    assert len(names["curvature"]["controlPointValues"]) == n and len(names["risk"]["controlPointValues"]) == n
    assert np.all(np.array(names["risk"]["controlPointValues"]) >= 0)
    # a helix of radius 30 and pitch 10 per radian: κ = 30 / (30² + 10²)
    assert names["curvature"]["controlPointValues"][n // 2] == pytest.approx(30.0 / 1000.0, rel=1e-3)
    assert [cp["label"] for cp in fid["controlPoints"]] == ["entry", "target"]


def test_curve_points_map_back_to_the_path(case):
    vol, p = case
    doc = slicer_markups(p, vol)
    ras = curve_points_ras(doc)
    # ≤ 1 mm apart, first and last on the path's ends
    gaps = np.linalg.norm(np.diff(ras, axis=0), axis=1)
    assert gaps.max() <= MAX_POINT_SPACING + 1e-9
    assert np.linalg.norm(ras[0] - p.points[0]) < MAP_BACK_TOL and np.linalg.norm(ras[-1] - p.points[-1]) < MAP_BACK_TOL
    # every control point lies on the path: distance to the nearest sample within 0.01 mm
    d = np.min(np.linalg.norm(ras[:, None, :] - p.points[None, :, :], axis=2), axis=1)
    assert d.max() < MAP_BACK_TOL
    # LPS is RAS with x and y negated
    lps0 = doc["markups"][0]["controlPoints"][0]["position"]
    assert lps0 == pytest.approx([-p.points[0, 0], -p.points[0, 1], p.points[0, 2]])
    entry = doc["markups"][1]["controlPoints"][0]["position"]
    assert entry == pytest.approx([-p.start.x, -p.start.y, p.start.z])


def test_coarse_path_is_resampled_to_one_mm(case):
    vol, p = case
    coarse = p.resampled(2.5)
    ras = curve_points_ras(slicer_markups(coarse))
    assert np.linalg.norm(np.diff(ras, axis=0), axis=1).max() <= MAX_POINT_SPACING + 1e-9
    assert np.linalg.norm(ras[-1] - coarse.points[-1]) < MAP_BACK_TOL
    # without a volume there is no risk measurement, but the document still meets the schema
    doc = slicer_markups(coarse)
    check_markups_schema(doc)
    assert "risk" not in {ms["name"] for ms in doc["markups"][0]["measurements"]}


def test_schema_checker_catches_violations():
    """The hand-written checker must reject documents the schema rejects."""
    good = {"@schema": "https://x/markups-schema-v1.0.3.json#", "markups": [{"type": "Curve"}]}
    check_markups_schema(good)
    bad_docs = [
        {"markups": [{"type": "Curve"}]},
        {"@schema": "https://x/markups-schema-v1.0.3.json#"},
        {"@schema": "https://x/markups-schema-v1.0.3.json#", "markups": [{"name": "no type"}]},
        {"@schema": "https://x/markups-schema-v1.0.3.json#", "markups": [{"type": "Spline"}]},
        {"@schema": "https://x/markups-schema-v1.0.3.json#", "markups": [{"type": "Curve", "coordinateSystem": "XYZ"}]},
        {"@schema": "https://x/markups-schema-v1.0.3.json#",
         "markups": [{"type": "Curve", "controlPoints": [{"position": [1, 2]}]}]},
        {"@schema": "https://x/markups-schema-v1.0.3.json#",
         "markups": [{"type": "Curve", "controlPoints": [{"positionStatus": "maybe"}]}]},
        {"@schema": "https://x/markups-schema-v1.0.3.json#",
         "markups": [{"type": "Curve", "measurements": [{"controlPointValues": ["a"]}]}]},
    ]
    for d in bad_docs:
        with pytest.raises(AssertionError):
            check_markups_schema(d)
