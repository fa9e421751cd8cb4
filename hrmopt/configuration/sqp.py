"""A small dense SQP for NLPs with a few dozen variables and constraints (QPs by DAQP).

Problem (``x`` decision variables, ``p`` parameters)::

    minimise    f(x, p)
    subject to  g_i(x, p) = lbg_i                    (the first ``n_eq`` rows)
                lbg_i <= g_i(x, p) <= ubg_i          (the other rows; bounds may be infinite)
                lbx <= x <= ubx

Each iteration solves one strictly convex QP in the step ``d`` with DAQP, the
dual active-set solver for small dense QPs that CasADi ships (``ca.conic(...,
"daqp")``, called through a preallocated buffer). On these QPs (17 variables,
48 rows) it is 4-5.5x faster than ProxQP, an augmented-Lagrangian method, warm-started
along the same sequence (``benchmarks/sqp_breakdown.py``)::

    minimise    1/2 d' B d + grad f' d
    subject to  the rows linearised at x, lbx - x <= d <= ubx - x

``B`` is the exact Hessian of the Lagrangian ``f + lambda' g`` (CasADi, at the
current multiplier estimate) made positive definite by eigenvalue
modification, ``B = V max(eig + delta, floor) V'``: ``delta`` is a
Levenberg-Marquardt term that damps the first steps from a poor guess (it
shrinks tenfold after every full step and grows after cut ones), ``floor``
keeps the QP well posed in directions without curvature (arc-length
variables of inactive rows, free slacks). The step is accepted on an Armijo
line search of the l1 merit ``f + sum_i mu_i viol_i`` with ``mu_i >= |lambda_i|``
(an exact penalty: no worse point is accepted). The SQP stops when a full
step (or the QP step at the current point) is below ``step_tol`` and the
constraints hold to ``viol_tol`` there; otherwise (iteration cap, a QP whose
step does not satisfy its own rows -- DAQP's answer to an infeasible linearisation --,
failed line search) it reports non-convergence and the
caller falls back to another solver.

The CasADi functions are evaluated into preallocated buffers. After
``compile_after`` solves the whole iteration is compiled to C with them
(:mod:`.sqp_native`, in a detached process, cached on disk: in a later process the
library is loaded at that solve) and used from the next solve on; until then the
iteration runs in Python, which is slower but takes the same iterates.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..codegen import BufferedLater, cache_dir
from .sqp_native import NativeSqp

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SqpSettings:
    """Settings of :class:`DenseSqp`.

    Attributes:
        max_iter: SQP iteration limit (0: report non-convergence at once).
        step_tol: Largest QP step component at convergence (the variables' units, m or rad).
        viol_tol: Largest constraint violation at convergence (the rows' units).
        delta_init: Levenberg-Marquardt term of the first QP.
        curvature_floor: Smallest eigenvalue of the QP Hessian.
        armijo: Sufficient-decrease fraction of the line search.
        min_step: Smallest line-search step fraction before giving up.
        qp_feas_tol: Largest violation of its own linearised rows and bounds a QP step may show
            (in the rows' units); above it the QP counts as not solved.
        compile_after: Solves after which the functions are compiled to C in the background.
    """

    max_iter: int = 15
    step_tol: float = 1e-5
    viol_tol: float = 1e-9
    delta_init: float = 1.0
    curvature_floor: float = 1e-2
    armijo: float = 1e-4
    min_step: float = 1e-4
    qp_feas_tol: float = 1e-8
    compile_after: int = 5


@dataclass(frozen=True)
class SqpResult:
    """Outcome of one :meth:`DenseSqp.solve`.

    Attributes:
        x: Last accepted iterate.
        converged: Step and violation below their tolerances.
        iterations: QPs solved.
        status: ``"converged"`` or why not.
        lam_g: Constraint multipliers of the last QP.
        solve_time_s: Wall time [s].
    """

    x: np.ndarray
    converged: bool
    iterations: int
    status: str
    lam_g: np.ndarray
    solve_time_s: float


class DenseSqp:
    """SQP for ``min f s.t. lbg <= g <= ubg, lbx <= x <= ubx`` (see the module docstring).

    Args:
        name: Name of the generated functions (and of their cached C libraries).
        x, p: Decision variables and parameters (SX column vectors).
        f: Objective (SX scalar).
        g: Constraint rows (SX column), the ``n_eq`` equality rows first.
        n_eq: Number of leading equality rows.
        settings: :class:`SqpSettings`.
        codegen: Compile the functions to C (in a background thread, see the module docstring).
    """

    def __init__(self, name: str, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, n_eq: int,
                 settings: SqpSettings | None = None, codegen: bool = True) -> None:
        self.settings = st = settings if settings is not None else SqpSettings()
        self.n, self.n_g, self.n_eq = x.shape[0], g.shape[0], n_eq
        lam = ca.SX.sym("lam", self.n_g)
        hess_lag = ca.hessian(f + ca.dot(lam, g), x)[0]
        outs = [f, ca.gradient(f, x), g, ca.jacobian(g, x), hess_lag]
        fns = [ca.Function(f"{name}_sqp", [x, p, lam], [ca.densify(o) for o in outs]),
               ca.Function(f"{name}_sqp_merit", [x, p], [ca.densify(o) for o in (f, g)])]
        self._fns = fns
        self._eval, self._merit = BufferedLater(fns[0], None), BufferedLater(fns[1], None)  # interpreted
        self._codegen, self._solves = codegen, 0
        self._native: NativeSqp | None = None
        qp = ca.conic(f"{name}_qp", "daqp", {"h": ca.Sparsity.dense(self.n, self.n),
                                             "a": ca.Sparsity.dense(self.n_g, self.n)},
                     {"error_on_fail": False, "daqp": {"primal_tol": st.qp_feas_tol / 100}})
        self._qpsol = BufferedLater(qp, None)  # inputs h, g, a, lba, uba, lbx, ubx set per QP; x0, lam_x0, lam_a0 stay 0
        self._lam_g = np.zeros(self.n_g)  # multiplier estimate carried over from the last converged solve

    # ------------------------------------------------------------ compile
    @property
    def compiled(self) -> bool:
        """True once the compiled C driver (:mod:`.sqp_native`) is in use."""
        return self._native is not None and self._native.ready

    def compile(self, wait: bool = True) -> bool:
        """Start building the C driver (if not yet done); with ``wait``, block until it is ready.

        Returns True if the compiled driver is in use (never with ``codegen=False``).
        """
        if self._codegen and self._native is None:
            log.info("SQP %s: compiling its C driver in the background (once; cached in %s)",
                     self._fns[0].name(), cache_dir())
            self._native = NativeSqp(self._fns[0].name(), self._fns[0], self._fns[1], self.n_eq)
        if wait and self._native is not None:
            self._native.wait()
        return self.compiled

    def _settings_vector(self, max_iter: int) -> np.ndarray:
        st = self.settings
        return np.array([max_iter, st.step_tol, st.viol_tol, st.delta_init, st.curvature_floor, st.armijo,
                         st.min_step, st.qp_feas_tol], dtype=float)

    # -------------------------------------------------------------- solve
    def solve(self, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
              ubg: np.ndarray, max_iter: int | None = None) -> SqpResult:
        """Run the SQP from ``x0``; the multipliers start from the last converged solve.

        In C once the driver is compiled (the same iteration, :mod:`.sqp_native`), else in Python.
        """
        t_start = time.perf_counter()
        self._solves += 1
        if self._solves == self.settings.compile_after:
            self.compile(wait=False)
        iters = self.settings.max_iter if max_iter is None else max_iter
        if self.compiled:
            assert self._native is not None
            out = self._native.solve(x0, p, lbx, ubx, lbg, ubg, self._lam_g, self._settings_vector(iters))
            self._lam_g = out.lam_g if out.converged else np.zeros(self.n_g)
            return SqpResult(out.x, out.converged, out.iterations, out.status, out.lam_g,
                             time.perf_counter() - t_start)
        return self._solve_python(x0, p, lbx, ubx, lbg, ubg, iters, t_start)

    def _solve_python(self, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                      ubg: np.ndarray, iters: int, t_start: float) -> SqpResult:
        """The SQP iteration in Python (``sqp_driver.c`` does the same in C)."""
        st = self.settings
        x = np.clip(np.asarray(x0, dtype=float), lbx, ubx)
        lam = self._lam_g.copy()
        mu = np.zeros(self.n_g)
        delta = st.delta_init
        status, it = "iteration limit", 0
        for it in range(1, iters + 1):
            f, grad_f, g = self._eval(x, p, lam)[:3]  # flat; its own buffers: the merit's are separate
            J, hess = self._eval.shaped[3:]
            viol = _violation(g, lbg, ubg)
            ev, V = np.linalg.eigh(0.5 * (hess + hess.T))
            B = (V * np.maximum(ev + delta, st.curvature_floor)) @ V.T  # convexified Lagrangian Hessian
            step_qp = self._qp(B, grad_f, J, g, lbg, ubg, lbx - x, ubx - x)
            if step_qp is None:
                status = "QP not solved"
                break
            d, lam_qp = step_qp
            if float(np.max(np.abs(d))) <= st.step_tol and float(np.max(viol, initial=0.0)) <= st.viol_tol:
                self._lam_g = lam_qp
                return SqpResult(x, True, it, "converged", lam_qp, time.perf_counter() - t_start)
            # l1 merit f + sum mu_i viol_i: an exact penalty once mu_i > |lambda_i|.
            mu = np.maximum(mu, 1.5 * np.abs(lam_qp) + 1e-8)
            phi0 = float(f.item()) + float(mu @ viol)
            slope = float(grad_f @ d) - float(mu @ viol)
            rounding = 1e-14 * (1.0 + abs(phi0))
            alpha, accepted = 1.0, False
            while alpha >= st.min_step:
                xt = np.clip(x + alpha * d, lbx, ubx)
                ft, gt = self._merit(xt, p)  # flat: f (1,), g (m,)
                viol_t = _violation(gt, lbg, ubg)
                phit = float(ft.item()) + float(mu @ viol_t)
                if phit <= phi0 + st.armijo * alpha * min(slope, 0.0) + rounding:
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                status = "line search failed"
                break
            step = float(np.max(np.abs(xt - x)))
            x = xt
            if alpha == 1.0 and step <= st.step_tol and float(np.max(viol_t, initial=0.0)) <= st.viol_tol:
                self._lam_g = lam_qp  # converged on the step just taken: no confirming QP needed
                return SqpResult(x, True, it, "converged", lam_qp, time.perf_counter() - t_start)
            lam = lam + alpha * (lam_qp - lam)
            delta = 0.1 * delta if alpha == 1.0 else min(1e4, max(10.0 * delta, 1e-2))
        self._lam_g = np.zeros(self.n_g)  # the next solve starts without this one's multipliers
        return SqpResult(x, False, it, status, lam, time.perf_counter() - t_start)

    def _qp(self, H: np.ndarray, grad: np.ndarray, J: np.ndarray, g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray,
            l_box: np.ndarray, u_box: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The QP step and its row multipliers, or None if the step does not satisfy the QP's own rows.

        DAQP reports no status through the buffer; an infeasible linearisation shows as a step
        that violates its rows or bounds, so the step is checked instead.
        """
        lba, uba = lbg - g, ubg - g
        d, _, lam_a, _ = self._qpsol(H, grad, J, lba, uba, l_box, u_box)  # flat
        Jd = J @ d
        worst = max(float(np.max(np.maximum(lba - Jd, Jd - uba))), float(np.max(np.maximum(l_box - d, d - u_box))))
        if not (worst <= self.settings.qp_feas_tol and math.isfinite(float(lam_a.sum()))):  # NaN fails too
            return None
        return d.copy(), lam_a.copy()


def _violation(g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> np.ndarray:
    """Per-row constraint violation (0 where the row holds)."""
    return np.maximum(0.0, np.maximum(lbg - g, g - ubg))
