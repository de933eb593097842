"""The NLP's SX functions as compiled C, built once per installation and cached on disk.

CasADi evaluates an SX function in its virtual machine, one instruction at a time.  The
same function generated as C (``CodeGenerator``) and compiled gives the same numbers bit
for bit and runs 4-10x faster: on a 2-D straight case (N = 16) the kinematics, f and g,
∇f, the constraint Jacobian and the Hessian of the Lagrangian take 7, 11, 13, 27 and
57 µs in the machine and 2.0, 2.6, 2.2, 3.8 and 4.9 µs compiled (``gcc -O1``), about
2.6 ms of a solve's 12 ms; the fields' Taylor data (:mod:`stingnlp.nlp.spline_kernel`)
compiled take 25 µs at 33 points against numpy's 0.1 ms.  Compiling them takes seconds
(5 s for a 16-interval mesh, 28 s for 96), so it is paid once per installation, not per
process: the shared objects live in :func:`cache_dir`, named by a hash of the functions,
and a later process that builds the same transcription loads them (``casadi.external``)
instead of compiling.  The solvers build no derivative through them (nothing asks for
the parameters' multipliers), so loading costs no more than building uncompiled.

Modes (:data:`MODES`, ``NLPOptions.codegen``):

* ``"cached"`` (the default): use the compiled functions the cache holds, compile none.
  With no cache directory nothing is hashed, so a process that never compiled pays
  nothing.
* ``"compile"``: compile what the cache lacks first (once; the C compiler :data:`CC` or
  ``$CC``), then as ``"cached"``.  Without a compiler it warns and goes on uncompiled.
* ``"off"``: CasADi's virtual machine always.

The key of a function is a SHA-256 of the CasADi version, the compiler flags and the
function's serialisation, so a change of the problem, the mesh, the model or CasADi
compiles anew; its file name starts with the function's name and sizes, so that a
function the cache cannot hold is not hashed.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

#: Values of ``NLPOptions.codegen``.
MODES = ("off", "cached", "compile")
#: The C compiler (``$CC`` first) and its flags.
CC = ("gcc", "cc", "clang")
CFLAGS = ("-O1", "-shared", "-fPIC")
#: Seconds a compilation may take before it is given up (uncompiled then).
COMPILE_TIMEOUT = 600.0


def cache_dir() -> Path:
    """Where the compiled functions live: ``$STINGNLP_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/stingnlp`` (``~/.cache/stingnlp``), in a folder per CasADi version
    and machine architecture (a home folder shared by two kinds of machine)."""
    root = os.environ.get("STINGNLP_CACHE_DIR")
    if not root:
        root = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "stingnlp")
    return Path(root) / f"casadi-{ca.__version__}-{platform.machine() or 'unknown'}"


def compiler() -> str | None:
    """The C compiler's path, or None."""
    for name in ([os.environ["CC"]] if os.environ.get("CC") else []) + list(CC):
        path = shutil.which(name)
        if path:
            return path
    return None


def key(f: ca.Function) -> str:
    """The cache key of ``f`` (module doc)."""
    h = hashlib.sha256()
    for part in (ca.__version__, " ".join(CFLAGS), f.name(), f.serialize()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def _stem(f: ca.Function) -> str:
    """The start of ``f``'s file name: its name and sizes, cheap to tell (a function with
    none of its stem in the cache is not hashed at all)."""
    return f"{f.name()}-{f.n_instructions()}x{f.nnz_in()}x{f.nnz_out()}"


def _path(f: ca.Function, where: Path) -> Path:
    return where / f"{_stem(f)}-{key(f)}.so"


def _compile(functions: list[ca.Function], paths: list[Path], cc: str) -> None:
    """Generate and compile ``functions`` into ``paths`` (in parallel; each written to a
    temporary name and moved into place, so that a reader never sees half a file)."""
    paths[0].parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="stingnlp-cg-") as tmp:
        jobs = []
        for f, path in zip(functions, paths):
            name = f"cg_{f.name()}"
            gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            gen.add(f)
            gen.generate(tmp + os.sep)
            out = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            jobs.append((subprocess.Popen([cc, *CFLAGS, os.path.join(tmp, f"{name}.c"), "-o", str(out)],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE), out, path))
        failed = []
        for proc, out, path in jobs:
            try:
                _, err = proc.communicate(timeout=COMPILE_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                err = b"timed out"
            if proc.returncode == 0:
                os.replace(out, path)
            else:
                failed.append(f"{path.name}: {err.decode(errors='replace').strip()[:200]}")
                out.unlink(missing_ok=True)
        if failed:
            warnings.warn("stingnlp: compiling the NLP's functions failed, they run uncompiled: "
                          + "; ".join(failed), RuntimeWarning, stacklevel=3)


def compiled(functions: list[ca.Function], mode: str = "cached") -> list[ca.Function]:
    """``functions`` (SX), each replaced by its compiled twin where the cache has one
    (``mode="compile"``: compiled first where it has not); the same results bit for bit."""
    if mode not in MODES:
        raise ValueError(f"codegen: expected one of {MODES}, got {mode!r}")
    where = cache_dir()
    if mode == "off" or (mode == "cached" and not where.is_dir()):
        return list(functions)
    paths: list[Path | None]
    if mode == "cached":            # hash only what may be there (3-D: 0.5 s a mesh)
        stems = {p.name.rsplit("-", 1)[0] for p in where.glob("*.so")}
        paths = [_path(f, where) if _stem(f) in stems else None for f in functions]
    else:
        full = [_path(f, where) for f in functions]
        paths = list(full)
        missing = [k for k, p in enumerate(full) if not p.exists()]
        if missing:
            cc = compiler()
            if cc is None:
                warnings.warn("stingnlp: codegen='compile' found no C compiler (gcc, cc, clang or $CC): "
                              "the NLP's functions run uncompiled", RuntimeWarning, stacklevel=2)
            else:
                try:
                    _compile([functions[k] for k in missing], [full[k] for k in missing], cc)
                except OSError as e:        # e.g. a cache folder that cannot be written
                    warnings.warn(f"stingnlp: could not compile the NLP's functions into {where} ({e}): "
                                  "they run uncompiled", RuntimeWarning, stacklevel=2)
    out = []
    for f, p in zip(functions, paths):
        g = f
        if p is not None and p.exists():
            try:
                g = ca.external(f.name(), str(p))
            except RuntimeError as e:       # a damaged file: uncompiled, and say so
                warnings.warn(f"stingnlp: could not load {p} ({e}); running uncompiled", RuntimeWarning,
                              stacklevel=2)
        out.append(g)
    return out
