"""Every notebook in notebooks/ runs headless, in this interpreter's environment.

A notebook with a ``# %%`` source next to it (``quickstart.ipynb`` ← ``quickstart.py``)
must also match that source, so the two cannot drift apart.  How long each notebook takes is
measured by ``python benchmarks/notebooks.py``, not asserted here.  Rewrite the notebooks from
their sources (outputs stripped) with::

    python tests/test_notebooks.py
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
#: Seconds any one cell may take (planning on the bundled map takes a few seconds).
CELL_TIMEOUT = 600


def cells_from_source(text: str) -> list[tuple[str, str]]:
    """``[(cell_type, source), ...]`` from a ``# %%`` script (``# %% [markdown]`` cells
    are comment lines with the leading ``# `` removed)."""
    cells: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        if line.startswith("# %%"):
            cells.append(("markdown" if "[markdown]" in line else "code", []))
        elif cells:
            cells[-1][1].append(line)
    out = []
    for kind, lines in cells:
        if kind == "markdown":
            lines = [ln[2:] if ln.startswith("# ") else ln.lstrip("#") for ln in lines]
        src = "\n".join(lines).strip("\n")
        if src:
            out.append((kind, src))
    return out


def notebook_from_source(py: Path):
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    for kind, src in cells_from_source(py.read_text()):
        make = nbformat.v4.new_markdown_cell if kind == "markdown" else nbformat.v4.new_code_cell
        nb.cells.append(make(src))
    for i, c in enumerate(nb.cells):
        c["id"] = f"cell-{i}"                 # stable ids: regenerating gives no diff
    return nb


def notebooks() -> list[Path]:
    return sorted(NOTEBOOKS.glob("*.ipynb"))


def test_there_is_a_notebook():
    assert notebooks(), "expected at least notebooks/quickstart.ipynb"


@pytest.mark.parametrize("ipynb", notebooks(), ids=lambda p: p.name)
def test_notebook_is_stripped_and_matches_its_source(ipynb):
    import nbformat

    nb = nbformat.read(ipynb, as_version=4)
    for c in nb.cells:
        if c.cell_type == "code":
            assert not c.outputs and c.execution_count is None, f"{ipynb.name}: commit notebooks with outputs stripped"
    py = ipynb.with_suffix(".py")
    if py.exists():
        want = [(c.cell_type, c.source) for c in notebook_from_source(py).cells]
        got = [(c.cell_type, c.source) for c in nb.cells]
        assert got == want, f"{ipynb.name} differs from {py.name}: run python tests/test_notebooks.py"


@pytest.mark.parametrize("ipynb", notebooks(), ids=lambda p: p.name)
def test_notebook_runs(ipynb, monkeypatch):
    import nbformat
    from nbclient import NotebookClient
    # Look for kernelspecs in this environment first, so "python3" is the ipykernel of
    # the venv running the tests (its spec says "python", which jupyter_client replaces
    # by sys.executable), not some user-wide kernel.
    monkeypatch.setenv("JUPYTER_PATH", os.path.join(sys.prefix, "share", "jupyter"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(ipynb, as_version=4)
    probe = nbformat.v4.new_code_cell("import sys; print(sys.prefix)")
    nb.cells.append(probe)
    client = NotebookClient(nb, kernel_name="python3", timeout=CELL_TIMEOUT,
                            resources={"metadata": {"path": str(ipynb.parent)}})
    client.execute()
    printed = "".join(o.get("text", "") for o in nb.cells[-1].outputs).strip()
    assert os.path.realpath(printed) == os.path.realpath(sys.prefix), \
        f"the notebook ran in {printed}, not in this environment {sys.prefix}"


if __name__ == "__main__":
    import nbformat

    for py in sorted(NOTEBOOKS.glob("*.py")):
        nbformat.write(notebook_from_source(py), py.with_suffix(".ipynb"))
        print("wrote", py.with_suffix(".ipynb"))
