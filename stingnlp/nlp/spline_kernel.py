"""The arithmetic of :class:`~stingnlp.fields.SplineTaylor` as one SX function.

An NLP asks for the fields' Taylor data (values, gradients, Hessians at the field
points) at every new iterate, about ten times a 2-D solve.  In numpy that is some 35
array operations on a few dozen points, each paying numpy's overhead: 0.1 ms in a loop,
about 0.2 ms between IPOPT's own steps (its caches cold), some 2 ms of a 12 ms solve.
Here numpy keeps only the lookup (the 4^d coefficients of each point's cell) and the
rest — the cubic bases and their derivatives, CasADi's convention beyond the grid, the
tensor products, the chain rule through the affine map — is an SX function of the node
coordinates u, the coefficients, the grid size and the map, mapped over the points.  It
runs in CasADi's virtual machine, or compiled (:mod:`stingnlp.nlp.codegen`), with the
same results bit for bit either way; it does not depend on the map, so one compiled
function per (d, channels, points) serves every map.
"""

from __future__ import annotations

import functools

import casadi as ca

from ..fields import cubic_bases


def _bases(u, n):
    """The four cubic bases at node coordinate ``u`` of an axis of ``n`` nodes and their
    first and second derivatives, each order zero where CasADi's derivative spline ends."""
    i0 = ca.fmin(ca.fmax(ca.floor(u), 0.0), n - 2.0)
    out = []
    for k, b in enumerate(cubic_bases(u - i0)):
        keep = (u >= -3.0 + k) * (u <= n + 2.0 - k)
        out.append([keep * v for v in b])
    return out


@functools.lru_cache(maxsize=None)
def point_function(d: int, nf: int) -> ca.Function:
    """``(u (d), coefficients (4^d nf, basis-major), n (d), M (d × d)) -> data`` of one
    point: values (nf), the gradient (nf·i + f) and the Hessians (d² f + d i + j) in
    world coordinates, u = M x + b."""
    u, n = ca.SX.sym("u", d), ca.SX.sym("n", d)
    C = ca.SX.sym("C", 4 ** d * nf)
    M = ca.SX.sym("M", d, d)
    B = [_bases(u[a], n[a]) for a in range(d)]
    offsets = [[(k // 4 ** (d - 1 - a)) % 4 for a in range(d)] for k in range(4 ** d)]

    def contract(orders):           # Σ_k Π_a B_a[order_a][k_a] C[k, f] for every channel f
        acc = [ca.SX(0.0)] * nf
        for k, o in enumerate(offsets):
            w = B[0][orders[0]][o[0]]
            for a in range(1, d):
                w = w * B[a][orders[a]][o[a]]
            acc = [acc[f] + w * C[k * nf + f] for f in range(nf)]
        return acc

    def order(*axes):
        return [sum(1 for a in axes if a == b) for b in range(d)]

    val = contract([0] * d)
    grad_u = [contract(order(i)) for i in range(d)]                        # [axis][channel]
    hess_u = {(i, j): contract(order(i, j)) for i in range(d) for j in range(i, d)}
    out = list(val)
    for i in range(d):              # ∂F/∂x_i = Σ_a M[a, i] ∂F/∂u_a
        for f in range(nf):
            out.append(sum((M[a, i] * grad_u[a][f] for a in range(1, d)), M[0, i] * grad_u[0][f]))
    hx = {}
    for f in range(nf):             # ∂²F/∂x_i∂x_j = Σ_ab M[a, i] M[b, j] ∂²F/∂u_a∂u_b
        for i in range(d):
            for j in range(d):
                if j < i:
                    out.append(hx[f, j, i])
                    continue
                terms = [M[a, i] * M[b, j] * hess_u[min(a, b), max(a, b)][f] for a in range(d) for b in range(d)]
                hx[f, i, j] = sum(terms[1:], terms[0])
                out.append(hx[f, i, j])
    return ca.Function("spline_taylor_point", [u, C, n, M], [ca.vertcat(*out)])


@functools.lru_cache(maxsize=None)
def _mapped(d: int, nf: int, m: int) -> ca.Function:
    return point_function(d, nf).map(m, [False, False, True, True], [False])


def kernel(d: int, nf: int, m: int, codegen: str) -> ca.Function:
    """:func:`point_function` mapped over ``m`` points, ``(u (d × m), C (4^d nf × m), n,
    M) -> data (nf (1 + d + d²) × m)`` (a loop over one point's code, so that it compiles
    in a second), compiled where ``codegen`` has it."""
    from .codegen import compiled

    return compiled([_mapped(d, nf, m)], codegen)[0]
