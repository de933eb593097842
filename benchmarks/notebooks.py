"""How long each notebook in ``notebooks/`` takes to run headless.

Each notebook is executed with nbclient in this interpreter's environment, kernel start
included, and its wall time is printed beside a baseline measured in the same run: a
notebook whose only cell is ``import stingnlp`` (kernel start and imports).  The ratio
is what a reader of the notebook waits for beyond starting a kernel.

Run::

    python benchmarks/notebooks.py [NAME.ipynb ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
#: Seconds any one cell may take before the run is abandoned.
CELL_TIMEOUT = 600


def run(nb, path: Path) -> float:
    """Execute ``nb`` with its working directory at ``path``; the wall time in s."""
    from nbclient import NotebookClient

    client = NotebookClient(nb, kernel_name="python3", timeout=CELL_TIMEOUT,
                            resources={"metadata": {"path": str(path)}})
    t0 = time.perf_counter()
    client.execute()
    return time.perf_counter() - t0


def main(argv=None) -> int:
    import nbformat

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebook file names (default: all)")
    args = ap.parse_args(argv)
    os.environ.setdefault("JUPYTER_PATH", os.path.join(sys.prefix, "share", "jupyter"))
    os.environ["MPLBACKEND"] = "Agg"
    paths = [NOTEBOOKS / n for n in args.names] if args.names else sorted(NOTEBOOKS.glob("*.ipynb"))
    base_nb = nbformat.v4.new_notebook()
    base_nb.cells.append(nbformat.v4.new_code_cell("import stingnlp"))
    base = run(base_nb, NOTEBOOKS)
    print(f"{'notebook':28s} {'time s':>8s} {'÷ kernel+import':>16s}")
    print(f"{'(kernel start + import)':28s} {base:8.1f} {1.0:16.2f}")
    for p in paths:
        t = run(nbformat.read(p, as_version=4), p.parent)
        print(f"{p.name:28s} {t:8.1f} {t / base:16.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
