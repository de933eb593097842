"""CasADi functions called on numpy arrays through their buffers.

``f(x=numpy_array, ...)`` converts every numpy argument to a ``DM`` and every result
back.  In CasADi 3.8 with numpy 2 each conversion of an argument costs 60-130 µs
(58 µs for 19 numbers, 0.7 ms for 5000), against 16 µs for DAQP to solve the 19-unknown
QP of a 3-D replan's projection step: seven arguments made that call 0.40 ms, and
through the buffers it is 0.018 ms (``Function.buffer``, the arguments copied into
arrays the function reads in place).

A :class:`NumpyCall` holds one buffer: it is not re-entrant (one call at a time, as the
planners' IPOPT solvers).
"""

from __future__ import annotations

import numpy as np


class NumpyCall:
    """``f`` called on numpy arrays: ``call(*args, name=array, ...)`` (arguments in
    ``f``'s order, or by name) returns name → dense numpy array of every result (a copy,
    shaped as the result; column vectors flattened).  Arguments are dense arrays of the
    argument's shape (a matrix of another shape is refused: it would be read column-major
    as another matrix), flat arrays of as many entries (read column-major) or scalars
    (every entry); ones not given take the function's defaults."""

    def __init__(self, f):
        self.f = f
        self._buf, self._eval = f.buffer()
        self._names_in = list(f.name_in())
        self._in, self._in_idx, self._defaults, self._in_shape = [], [], [], []
        for j in range(f.n_in()):
            sp = f.sparsity_in(j)
            self._in_shape.append((sp.size1(), sp.size2()))
            a = np.zeros(sp.nnz())
            self._in.append(a)
            self._in_idx.append(None if sp.is_dense() else np.asarray(sp.find(), dtype=np.intp))
            self._defaults.append(float(f.default_in(j)))
            self._buf.set_arg(j, memoryview(a))
        self._out, self._out_shape, self._out_idx = [], [], []
        for j in range(f.n_out()):
            sp = f.sparsity_out(j)
            a = np.zeros(sp.nnz())
            self._out.append(a)
            self._out_shape.append((sp.size1(),) if sp.size2() == 1 else (sp.size1(), sp.size2()))
            self._out_idx.append(None if sp.is_dense() else np.asarray(sp.find(), dtype=np.intp))
            self._buf.set_res(j, memoryview(a))
        self._names_out = list(f.name_out())

    def __call__(self, *positional, **args) -> dict:
        args.update(zip(self._names_in, positional))
        for j, name in enumerate(self._names_in):
            a = args.get(name)
            if a is None:
                self._in[j][:] = self._defaults[j]
                continue
            a = np.asarray(a, dtype=float)
            if a.ndim == 2 and a.shape != self._in_shape[j]:
                raise ValueError(f"{self.f.name()}: argument {name} expected shape {self._in_shape[j]}, got {a.shape}")
            v = np.ravel(a, order="F")
            idx = self._in_idx[j]
            self._in[j][:] = v if idx is None else v[idx]
        self._eval()
        out = {}
        for j, name in enumerate(self._names_out):
            idx, shape = self._out_idx[j], self._out_shape[j]
            if idx is None:
                out[name] = self._out[j].reshape(shape, order="F").copy()
            else:
                full = np.zeros(int(np.prod(shape)))
                full[idx] = self._out[j]
                out[name] = full.reshape(shape, order="F")
        return out

    def stats(self) -> dict:
        """The statistics of the last call (as ``f.stats()`` after ``f(...)``)."""
        return self._buf.stats()
