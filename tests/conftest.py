"""Shared fixtures: the bundled coronal map with its default case, and synthetic maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import stingnlp as sn

MAPS = Path(__file__).resolve().parents[1] / "maps"


@pytest.fixture(autouse=True, scope="session")
def _own_compile_cache(tmp_path_factory):
    """The suite's compiled NLP functions (stingnlp.nlp.codegen) live in a folder of its
    own, never in the user's cache: the tests run as a process that has compiled
    nothing, whatever the machine's cache holds (subprocesses inherit it)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("STINGNLP_CACHE_DIR", str(tmp_path_factory.mktemp("stingnlp-cache")))
    yield
    mp.undo()


def skull_map(size: int = 150, *, skull: float = 70.0, blob=None, wall=None) -> np.ndarray:
    """A synthetic gray-value risk map (size × size, 1 mm/px).

    ``avoid`` (255) outside a disc of radius ``skull`` around the centre; ``blob`` =
    ``(x, y, radius)`` adds a disc of ``avoid`` (a ventricle); ``wall`` = ``(x0, x1)``
    adds a band of ``avoid`` across the whole map for x0 ≤ x ≤ x1 (no way through).
    A ``common`` (51) ring just inside the skull gives the risk field some texture.
    """
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    c = (size - 1) / 2.0
    r = np.hypot(xx - c, yy - c)
    img = np.zeros((size, size), np.uint8)
    img[r > skull - 6] = 51
    img[r > skull] = 255
    if blob is not None:
        bx, by, br = blob
        img[np.hypot(xx - bx, yy - by) <= br] = 255
    if wall is not None:
        x0, x1 = wall
        img[:, int(x0): int(x1) + 1] = 255
    return img


@pytest.fixture
def make_skull_map():
    """Factory: ``make_skull_map(**kw) -> ConfigurationSpace`` (see :func:`skull_map`)."""

    def make(size=150, probe_diameter=2.0, **kw):
        return sn.ConfigurationSpace.from_array(skull_map(size, **kw), 1.0, probe_diameter)

    return make


@pytest.fixture(scope="session")
def coronal():
    """``(cspace, probe, start, target)`` of ``maps/coronal.png``'s ``default_case``."""
    png = MAPS / "coronal.png"
    case = sn.ConfigurationSpace.from_image(png).meta["default_case"]
    dia = float(case.get("probe_diameter", 2.0))
    cspace = sn.ConfigurationSpace.from_image(png, probe_diameter=dia)
    probe = sn.Probe(rmin=float(case["rmin"]), diameter=dia,
                     kappa_rate_max=float(case.get("kappa_rate_max", sn.DEFAULT_KAPPA_RATE_MAX)))
    return cspace, probe, sn.Pose(*case["start"]), sn.Target(*case["target"])
