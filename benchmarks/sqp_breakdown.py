"""Where the time of the configuration SQP goes: C driver against Python loop, DAQP against ProxQP, checks.

For pipe1 and pipe2 at s = 0.65 (the planner's own initial guess, multipliers reset
before each solve), median over ``--repeats``:

* the SQP solve with the compiled C driver and with the Python loop (the same
  iterates), per solve and per iteration;
* the QPs of one Python-loop solve, each solved again by DAQP (the loop's solver,
  through its buffer) and by ProxQP dense, set up as the SQP used it until
  2026-12-20 (rows scaled to a unit largest entry, ``eps_abs`` 1e-9, ``eps_rel`` 0,
  box constraints, warm-started from the previous QP): the peer's median per QP;
* the checks of one result: the compiled report (:mod:`hrmopt.configuration.report`)
  against the certifier's numpy bisection (``Certifier.configuration_bounds``).

    python benchmarks/sqp_breakdown.py [--repeats 51]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import proxsuite

from certificate import median_s  # benchmarks/ is on sys.path when run as a script
from hrmopt import HRM, Pipe
from hrmopt.configuration import ConfigurationPlanner

TARGET = {"s": 0.65}


def median_us(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` after one warm-up [us] (``certificate.median_s``)."""
    return median_s(fn, repeats) * 1e6


def sqp_problem(planner: ConfigurationPlanner) -> tuple:
    """The arguments of one SQP solve of ``TARGET``, as ``ConfigurationPlanner.solve`` builds them."""
    robot, nlp = planner.robot, planner.nlp
    tgt = planner.pipe.target(TARGET)
    p = planner._parameters(tgt, np.zeros(robot.nq), None, 0.0)  # the planner's own steps (private)
    lbx, ubx = planner._variable_bounds(None)
    lbg, ubg = nlp.lean.bounds(planner._block_bounds(None, None, 0.0, 0.0, None))
    x0 = nlp.x0(np.clip(planner.initial_guess(tgt), lbx[:robot.nq], ubx[:robot.nq]), np.zeros(robot.nq))
    return x0, p, lbx, ubx, lbg, ubg


def solve_us(planner: ConfigurationPlanner, args: tuple, repeats: int) -> tuple[float, int]:
    sqp = planner._sqp
    assert sqp is not None

    def run() -> int:
        sqp._lam_g[:] = 0.0  # every solve from the same start
        return sqp.solve(*args).iterations

    return median_us(run, repeats), run()


def captured_qps(planner: ConfigurationPlanner, args: tuple) -> list[tuple]:
    """The QPs (H, grad, J, g, lbg, ubg, l_box, u_box) of one Python-loop solve."""
    sqp = planner._sqp
    assert sqp is not None
    qps, solve_qp = [], sqp._qp

    def capture(*qp: np.ndarray) -> object:
        qps.append(tuple(np.ascontiguousarray(a, dtype=float) for a in qp))  # C order for ProxQP
        return solve_qp(*qp)

    sqp._qp = capture  # type: ignore[method-assign]
    sqp._lam_g[:] = 0.0
    sqp.solve(*args)
    sqp._qp = solve_qp  # type: ignore[method-assign]
    return qps


def proxqp_us(qps: list[tuple], n_eq: int, repeats: int) -> float:
    """Median time per QP of ProxQP dense, warm-started along the sequence."""
    n, m = qps[0][0].shape[0], qps[0][2].shape[0]

    def data(H, grad, J, g, lbg, ubg, lb, ub):  # type: ignore[no-untyped-def]
        scale = 1.0 / np.maximum(np.max(np.abs(J), axis=1), 1e-12)
        Js = J * scale[:, None]
        return dict(H=H, g=grad, A=Js[:n_eq], b=(lbg[:n_eq] - g[:n_eq]) * scale[:n_eq], C=Js[n_eq:],
                    l=(lbg[n_eq:] - g[n_eq:]) * scale[n_eq:], u=(ubg[n_eq:] - g[n_eq:]) * scale[n_eq:], l_box=lb, u_box=ub)

    per_qp = []
    for _ in range(repeats):
        qp = proxsuite.proxqp.dense.QP(n, n_eq, m - n_eq, True)
        qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = 1e-9, 0.0, False
        t0 = time.perf_counter()
        for k, qp_args in enumerate(qps):
            if k == 0:
                qp.init(**data(*qp_args))
            else:
                qp.update(**data(*qp_args))
            qp.solve()
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        per_qp.append((time.perf_counter() - t0) / len(qps))
    return float(np.median(per_qp)) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=51)
    args = ap.parse_args()
    robot = HRM.default()
    for name in ("pipe1", "pipe2"):
        pipe = Pipe.load(name)
        native = ConfigurationPlanner(robot, pipe)
        assert native.compile_sqp(wait=True), "the SQP's C driver did not compile"
        python = ConfigurationPlanner(robot, pipe, sqp_codegen=False)
        problem = sqp_problem(native)
        t_c, it_c = solve_us(native, problem, args.repeats)
        t_py, it_py = solve_us(python, problem, args.repeats)
        print(f"{name} s=0.65: SQP in C {t_c:7.0f} us ({it_c} it, {t_c / it_c:4.0f} us/it)   "
              f"Python loop {t_py:7.0f} us ({it_py} it, {t_py / it_py:4.0f} us/it)   ratio {t_py / t_c:4.1f}x")
        qps = captured_qps(python, problem)
        sqp = python._sqp
        assert sqp is not None
        t_daqp = float(np.median([median_us(lambda a=a: sqp._qp(*a), args.repeats) for a in qps]))  # type: ignore[misc]
        t_prox = proxqp_us(qps, sqp.n_eq, max(5, args.repeats // 5))
        print(f"{name} s=0.65: {len(qps)} QPs of the Python loop, median per QP: DAQP (with the step check) {t_daqp:5.0f} us, "
              f"ProxQP (warm-started) {t_prox:5.0f} us, ratio {t_prox / t_daqp:4.1f}x")
        q = native.solve(TARGET).q
        t_report = median_us(lambda: native.checker(q), args.repeats)
        t_cert = median_us(lambda: native.certifier.configuration_bounds(q[None, :]), args.repeats)
        print(f"{name} s=0.65: checks of a result: compiled report {t_report:5.0f} us, "
              f"certifier bisection {t_cert:5.0f} us (once per check; the planner called it twice)")


if __name__ == "__main__":
    main()
