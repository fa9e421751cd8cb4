"""The dense SQP (hrmopt.configuration.sqp), in Python and as its compiled C driver, on small problems with known solutions."""

from __future__ import annotations

import casadi as ca
import numpy as np

import pytest

from hrmopt.configuration.sqp import DenseSqp, SqpSettings


def test_nonconvex_problem_with_active_inequality() -> None:
    """min (x - 2)^2 + (y - 1)^2  s.t.  x^2 + y^2 = 1 (equality),  y >= 0.8: optimum (0.6, 0.8)."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    f = (x[0] - 2) ** 2 + (x[1] - p[0]) ** 2
    g = ca.vertcat(ca.sumsqr(x), x[1])
    sqp = DenseSqp("test_circle", x, p, f, g, n_eq=1, codegen=False)
    res = sqp.solve(np.array([1.0, 1.0]), np.array([1.0]), np.full(2, -10.0), np.full(2, 10.0),
                    np.array([1.0, 0.8]), np.array([1.0, np.inf]))
    assert res.converged and res.status == "converged"
    np.testing.assert_allclose(res.x, [0.6, 0.8], atol=1e-6)
    assert res.lam_g[1] < 0  # lower bound active: negative multiplier (CasADi's sign convention)


def test_iteration_cap_reports_non_convergence() -> None:
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 0)
    sqp = DenseSqp("test_cap", x, p, ca.sumsqr(x - 3), ca.vertcat(x[0] * x[1]), n_eq=1,
                   settings=SqpSettings(max_iter=1), codegen=False)
    res = sqp.solve(np.array([1.0, 1.5]), np.zeros(0), np.full(2, -10.0), np.full(2, 10.0), np.ones(1), np.ones(1))
    assert not res.converged and res.iterations == 1
    res0 = sqp.solve(np.array([1.0, 1.5]), np.zeros(0), np.full(2, -10.0), np.full(2, 10.0), np.ones(1), np.ones(1),
                     max_iter=0)
    assert not res0.converged and res0.iterations == 0


def _circle(name: str, codegen: bool) -> DenseSqp:
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    f = (x[0] - 2) ** 2 + (x[1] - p[0]) ** 2
    return DenseSqp(name, x, p, f, ca.vertcat(ca.sumsqr(x), x[1], x[0] + x[1]), n_eq=1, codegen=codegen)


@pytest.mark.parametrize("p, lower_y, upper_sum, expected", [
    (1.0, 0.8, np.inf, [0.6, 0.8]),      # y >= 0.8 active
    (0.0, -np.inf, 0.9, None),           # x + y <= 0.9 active: on the circle and the line
    (-1.0, -np.inf, np.inf, None),       # only the circle
])
def test_compiled_driver_takes_the_python_iterates(p: float, lower_y: float, upper_sum: float, expected) -> None:  # type: ignore[no-untyped-def]
    """The C driver (Jacobi eigenvalues, Goldfarb-Idnani QPs) and the Python loop (numpy, DAQP) agree."""
    python, native = _circle("test_circle_py", codegen=False), _circle("test_circle_c", codegen=True)
    assert native.compile(wait=True), "the C driver did not compile"
    args = (np.array([0.9, 0.2]), np.array([p]), np.full(2, -10.0), np.full(2, 10.0),
            np.array([1.0, lower_y, -np.inf]), np.array([1.0, np.inf, upper_sum]))
    a, b = python.solve(*args), native.solve(*args)
    assert a.converged and b.converged and a.iterations == b.iterations
    np.testing.assert_allclose(b.x, a.x, atol=1e-10)
    np.testing.assert_allclose(b.lam_g, a.lam_g, atol=1e-8)
    assert abs(np.sum(b.x**2) - 1.0) <= 1e-9
    if expected is not None:
        np.testing.assert_allclose(b.x, expected, atol=1e-8)
    if np.isfinite(upper_sum):
        assert abs(b.x.sum() - upper_sum) <= 1e-9 and b.lam_g[2] > 0  # upper bound active: positive multiplier


def test_compiled_driver_reports_an_infeasible_qp() -> None:
    """x^2 + y^2 = 1 with x + y >= 3: the linearised rows are inconsistent at the start, the driver says so."""
    native = _circle("test_circle_c", codegen=True)
    assert native.compile(wait=True)
    res = native.solve(np.array([1.0, 1.0]), np.array([1.0]), np.full(2, -10.0), np.full(2, 10.0),
                       np.array([1.0, -np.inf, 3.0]), np.array([1.0, np.inf, np.inf]))
    assert not res.converged and res.status in ("QP not solved", "line search failed", "iteration limit")
    cap = native.solve(np.array([1.0, 1.0]), np.array([1.0]), np.full(2, -10.0), np.full(2, 10.0),
                       np.array([1.0, 0.8, -np.inf]), np.array([1.0, np.inf, np.inf]), max_iter=1)
    assert not cap.converged and cap.iterations == 1 and cap.status == "iteration limit"
