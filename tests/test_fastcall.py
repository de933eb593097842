"""NumpyCall: a CasADi function called through its buffers gives what a plain call gives."""

import casadi as ca
import numpy as np
import pytest

from stingnlp.nlp.fastcall import NumpyCall


def test_dense_and_sparse_arguments_and_results_match_a_plain_call():
    x = ca.SX.sym("x", 3)
    M = ca.SX.sym("M", 2, 3)
    d = ca.SX.sym("d", ca.Sparsity.diag(3))
    y = ca.mtimes(M, x) + 1.0
    f = ca.Function("f", [x, M, d], [y, ca.jacobian(ca.sin(x) * ca.diag(d), x), ca.dot(x, x)],
                    ["x", "M", "d"], ["y", "J", "n"])
    rng = np.random.default_rng(0)
    xv, Mv, dv = rng.normal(size=3), rng.normal(size=(2, 3)), np.diag(rng.normal(size=3))
    plain = f(x=xv, M=Mv, d=dv)
    fast = NumpyCall(f)(xv, Mv, d=dv)
    assert fast["y"].shape == (2,) and fast["J"].shape == (3, 3) and fast["n"].shape == (1,)
    assert np.array_equal(fast["y"], np.asarray(plain["y"]).ravel())
    assert np.array_equal(fast["J"], np.asarray(ca.densify(plain["J"])))       # a sparse result, densified
    assert float(fast["n"][0]) == float(plain["n"])
    # results are copies: the next call does not overwrite them
    again = NumpyCall(f)
    first = again(xv, Mv, dv)["y"]
    again(2 * xv, Mv, dv)
    assert np.array_equal(first, fast["y"])


def test_arguments_not_given_take_the_functions_defaults():
    x = ca.SX.sym("x")
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": (x - 3.0) ** 2, "g": x},
                       {"print_time": False, "ipopt": {"print_level": 0}})
    call = NumpyCall(solver)
    free = call(x0=0.0)                     # lbx = -inf, ubx = inf, lbg = -inf, ubg = inf
    assert free["x"][0] == pytest.approx(3.0, abs=1e-6)
    capped = call(x0=0.0, ubg=1.0)
    assert capped["x"][0] == pytest.approx(1.0, abs=1e-6)
    assert call.stats()["success"]
    again = call(x0=0.0)                    # the bound given before is not kept
    assert again["x"][0] == pytest.approx(3.0, abs=1e-6)


def test_a_matrix_of_another_shape_is_refused():
    M = ca.SX.sym("M", 2, 3)
    f = ca.Function("f", [M], [ca.sum1(M)], ["M"], ["s"])
    with pytest.raises(ValueError, match="expected shape"):
        NumpyCall(f)(np.ones((3, 2)))
    assert np.array_equal(NumpyCall(f)(np.arange(6.0))["s"], np.array([[1.0, 5.0, 9.0]]))
