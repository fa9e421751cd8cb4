"""The configuration planner: the NLP of :mod:`.nlp` solved by Ipopt (or the SQP first), and its checks."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import replace
from functools import cached_property, lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ..certificate import certifier_for
from ..codegen import BufferedLater, compiled_nlpsol
from ..errors import InputError
from ..loading import load_model_for
from ..pipe import Pipe
from ..robot import HRM
from ..robot_file import description_to_dict
from .sqp import DenseSqp, SqpSettings
from .guess import ChainLayer, chain_layer, initial_guess
from .nlp import ConfigurationNLP
from .options import TIP_TOLERANCE_M, TUBE_TOLERANCE_M, PlannerOptions
from .report import SolutionChecker, SolutionReport
from .result import ConfigurationResult

log = logging.getLogger(__name__)

#: Bounds of one solve by block name (see :meth:`ConfigurationPlanner.solve`).
Bounds = dict[str, tuple[Any, Any]]


class ConfigurationPlanner:
    """The collision-free configuration NLP (Eq. 12 / Eq. 13), built once and solved many times.

    Example:
        >>> planner = ConfigurationPlanner(HRM.default(), Pipe.load("pipe1"))
        >>> result = planner.solve({"s": 0.65})
        >>> result.success, result.tip_error_m < 1e-6
        (True, True)
    """

    def __init__(self, robot: HRM, pipe: Pipe, options: PlannerOptions | None = None, **overrides: Any) -> None:
        opts = options if options is not None else PlannerOptions()
        if overrides:
            opts = PlannerOptions(**{**opts.__dict__, **overrides})
        opts.validate(robot, pipe)
        self.robot, self.pipe, self.options = robot, pipe, opts
        self._provenance = {"robot": description_to_dict(robot.description), "pipe_spec": pipe.to_dict()}
        self.certifier = certifier_for(robot, pipe)
        t0 = time.perf_counter()
        self.nlp = nlp = ConfigurationNLP(robot, pipe, opts)
        self._objective = BufferedLater(nlp.f_fn, 5 if opts.sqp_codegen else None)
        point = ca.SX.sym("point", 3)
        self._project = BufferedLater(ca.Function("project", [point], [pipe.casadi_closest(point)[0]]),
                                      5 if opts.sqp_codegen else None)
        self._ipopt_opts = _ipopt_options(opts)
        self._solver = self._make_solver("hrm_configuration", nlp.lean)
        self._solver_full: ca.Function | None = None  # Eq. 13 / camera axis: built on first use
        self.build_time_s = time.perf_counter() - t0
        log.debug("configuration NLP built in %.3f s (%d variables)", self.build_time_s, nlp.layout.size)

    # Built on first use: planners that only lend their NLP (the inspection's) never pay for them.
    @cached_property
    def checker(self) -> SolutionChecker:
        """The checks of a solution (:mod:`.report`)."""
        return SolutionChecker(self.nlp, self.certifier, codegen=self.options.sqp_codegen)

    @cached_property
    def _layer(self) -> ChainLayer:
        return chain_layer(self.robot, self.options.sqp_codegen)

    @cached_property
    def _sqp(self) -> DenseSqp | None:
        """The SQP on the lean NLP (its first 3 rows, the tip, are the equalities); None with ``solver="ipopt"``."""
        if self.options.solver != "sqp":
            return None
        nlp = self.nlp
        return DenseSqp("hrm_configuration", nlp.x, nlp.p, nlp.f, nlp.lean.g, n_eq=3,
                        settings=SqpSettings(max_iter=self.options.sqp_max_iter), codegen=self.options.sqp_codegen)

    def link_rho_m(self) -> float:
        """Admissible distance of interior link points from the centerline [m]."""
        from .nlp import link_rho_m

        return link_rho_m(self.robot, self.pipe, self.options)

    def compile_sqp(self, wait: bool = True) -> bool:
        """Compile the fast path to C now instead of after a few solves.

        The SQP's C driver (:mod:`hrmopt.configuration.sqp_native`) and the small functions
        around it (initial guess, arc lengths, result checks, objective): each is compiled once
        per machine in a detached process and cached on disk. Returns True once all of them are
        in use (False with ``solver="ipopt"`` or ``sqp_codegen=False``, or while compiling when
        ``wait`` is False).
        """
        small = [self.checker.function, self._layer.function, self._project, self._objective,
                 self.nlp.end_arc_lengths]
        started = [fn.compile(wait=False) for fn in small]  # all builds run side by side
        sqp = self._sqp.compile(wait) if self._sqp is not None else False
        done = [fn.compile(wait) for fn in small] if wait else started
        return bool(sqp and all(done))

    def initial_guess(self, target: np.ndarray, helix_phase_rad: float | None = None) -> np.ndarray:
        """The chain laid along the centerline (or a helix) towards ``target`` (:func:`.guess.initial_guess`)."""
        (s_target,) = self._project(np.asarray(target, dtype=float))
        return initial_guess(self.robot, self.pipe, target, self.nlp.lbx0[0], self.options.d_safe, helix_phase_rad,
                             s_target=float(s_target[0]), layer=self._layer)

    def _make_solver(self, name: str, stack: Any) -> ca.Function:
        nlp = {"x": self.nlp.x, "p": self.nlp.p, "f": self.nlp.f, "g": stack.g}
        solver = ca.nlpsol(name, "ipopt", nlp, self._ipopt_opts)
        return compiled_nlpsol(solver, self._ipopt_opts) if self.options.codegen else solver

    def _solver_for(self, lean: bool) -> ca.Function:
        """The plain Eq. 12 solver, or the one with the joint-change and axis rows."""
        if lean:
            return self._solver
        if self._solver_full is None:
            self._solver_full = self._make_solver("hrm_configuration_eq13", self.nlp.full)
        return self._solver_full

    # ------------------------------------------------------------------ solve
    def solve(
        self,
        target: Any,
        q_init: np.ndarray | None = None,
        *,
        q_prev: np.ndarray | None = None,
        change_weight: float = 0.0,
        max_change_rad: float | Sequence[float] | None = None,
        rail_bounds_m: tuple[float, float] | None = None,
        tip_axis: Sequence[float] | None = None,
        max_axis_angle_deg: float = 0.0,
        extra_sweep_margin_m: float = 0.0,
    ) -> ConfigurationResult:
        """Solve for a collision-free configuration whose tip is on ``target``.

        Args:
            target: ``[x, y, z]`` world point [m] or ``{"s": s, "offset": [n, b]}``.
            q_init: Initial guess / warm start (default: :meth:`initial_guess`).
            q_prev: Previous configuration for Eq. 13 (joint-change terms and bounds).
            change_weight: Weight of ``sum |theta - theta_prev|`` (1 in Eq. 13, 0 in Eq. 12).
            max_change_rad: Bound on ``|theta_i - theta_prev_i|`` [rad] (needs ``q_prev``).
            rail_bounds_m: Rail bounds for this solve [m] (default: robot limits, with
                room for the SCA's straight retracted start).
            tip_axis: Desired direction of the tip (camera) axis, world frame.
            max_axis_angle_deg: Allowed angle between the tip axis and ``tip_axis`` [deg].
            extra_sweep_margin_m: Margin added to the crawl-sweep constraints for this
                solve only [m] (see :func:`hrmopt.plan_insertion`).

        Returns a :class:`ConfigurationResult` (``success=False`` with the most violated constraint
        when the target cannot be reached); raises :class:`InputError` on malformed input.
        With ``hardware_margin`` the loaded arm's margins are kept (:meth:`_solve_with_margins`).
        """
        kwargs: dict[str, Any] = dict(q_init=q_init, q_prev=q_prev, change_weight=change_weight, max_change_rad=max_change_rad,
                      rail_bounds_m=rail_bounds_m, tip_axis=tip_axis, max_axis_angle_deg=max_axis_angle_deg,
                      extra_sweep_margin_m=extra_sweep_margin_m)
        if self.options.hardware_margin:
            return self._solve_with_margins(target, kwargs)
        return self._solve(target, None, **kwargs)

    def _solve_with_margins(self, target: Any, kwargs: dict[str, Any]) -> ConfigurationResult:
        """Solve, then again with the margins of the solution until they are covered (3 solves at most).

        The margins depend on the configuration (the residual grows with the gravity torques); a
        solution is accepted when its own margins are within those it was solved with, so its
        certified clearance less its own margins is what the NLP kept.
        """
        load = load_model_for(self.robot)
        margin = np.zeros(self.robot.n_joints)
        result, total_time, total_iter = None, 0.0, 0
        for _ in range(3):
            result = self._solve(target, margin, **kwargs)
            total_time, total_iter = total_time + result.solve_time_s, total_iter + result.iterations
            need = load.link_margins_m(load.residual_bound_rad(result.q, "gravity"))
            if np.all(need <= margin + 1e-12) or not np.isfinite(result.q).all():
                break
            margin = np.maximum(margin, need) * 1.02  # a little more: the next solution moves a little
        assert result is not None
        return replace(result, solve_time_s=total_time, iterations=total_iter)

    def _solve(self, target: Any, link_margin: np.ndarray | None, *, q_init: np.ndarray | None,
               q_prev: np.ndarray | None, change_weight: float, max_change_rad: float | Sequence[float] | None,
               rail_bounds_m: tuple[float, float] | None, tip_axis: Sequence[float] | None,
               max_axis_angle_deg: float, extra_sweep_margin_m: float) -> ConfigurationResult:
        """One solve (restarts from other initial guesses included), the NLP's radii less ``link_margin``."""
        robot = self.robot
        tgt = self.pipe.target(target)
        q_prev_arr = self._q_prev(q_prev, max_change_rad)
        p = self._parameters(tgt, q_prev_arr, tip_axis, change_weight)
        lbx, ubx = self._variable_bounds(rail_bounds_m)
        bounds = self._block_bounds(max_change_rad, tip_axis, max_axis_angle_deg, extra_sweep_margin_m, link_margin)
        guesses: list[Any] = ([robot.check_configuration(q_init, "q_init")] if q_init is not None
                              else [None, 0.0, math.pi / 2, math.pi])  # the centerline first; helices if it fails
        lean = max_change_rad is None and tip_axis is None and change_weight == 0.0
        total_time, total_iter, result = 0.0, 0, None
        for guess in guesses:
            q0 = guess if isinstance(guess, np.ndarray) else self.initial_guess(tgt, guess)
            x0 = self.nlp.x0(np.clip(q0, lbx[:robot.nq], ubx[:robot.nq]), q_prev_arr)
            for name in ("sqp", "ipopt") if lean and self._sqp is not None else ("ipopt",):
                t0 = time.perf_counter()
                x, stats, iters = self._run(name, lean, x0, p, lbx, ubx, bounds)
                total_time, total_iter = total_time + time.perf_counter() - t0, total_iter + iters
                if name == "sqp" and not stats["success"]:
                    log.debug("SQP: %s after %d iterations; Ipopt takes over", stats["return_status"], iters)
                    continue
                result = self._result(x, p, tgt, lbx, ubx, bounds, stats, total_time, total_iter, name,
                                      link_margin)
                if result.success:
                    break
            assert result is not None
            if result.success or result.violated_constraint == "tip_position" and result.violation > 0.01:
                break  # solved, or the target is out of reach whatever the start
        assert result is not None
        return result

    @staticmethod
    def _parameters(tgt: np.ndarray, q_prev: np.ndarray, tip_axis: Sequence[float] | None,
                    change_weight: float) -> np.ndarray:
        """The NLP's parameter vector ``[target, q_prev, axis, w_change]``."""
        if not (math.isfinite(change_weight) and change_weight >= 0.0):
            raise InputError("change_weight", change_weight, "a finite number >= 0")
        axis = np.zeros(3) if tip_axis is None else _unit(tip_axis, "tip_axis")
        return np.concatenate([tgt, q_prev, axis, [change_weight]])

    def _q_prev(self, q_prev: np.ndarray | None, max_change_rad: Any) -> np.ndarray:
        if q_prev is not None:
            return self.robot.check_configuration(q_prev, "q_prev")
        if max_change_rad is not None:
            raise InputError("max_change_rad", max_change_rad, "given together with q_prev")
        return np.zeros(self.robot.nq)

    def _variable_bounds(self, rail_bounds_m: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray]:
        robot = self.robot
        lbx, ubx = self.nlp.lbx0.copy(), self.nlp.ubx0.copy()
        if rail_bounds_m is not None:
            lo, hi = (float(v) for v in rail_bounds_m)
            if not (robot.q_lower[0] - 1e-12 <= lo <= hi <= robot.q_upper[0] + 1e-12):
                raise InputError("rail_bounds_m", rail_bounds_m,
                                 f"lo <= hi within [{robot.q_lower[0]}, {robot.q_upper[0]}] m")
            lbx[0], ubx[0] = lo, hi
        return lbx, ubx

    def _block_bounds(self, max_change: float | Sequence[float] | None, tip_axis: Sequence[float] | None,
                      axis_deg: float, extra_sweep_margin_m: float, link_margin: np.ndarray | None = None) -> Bounds:
        """Per-solve bounds of the blocks that change between solves (the others keep their own)."""
        n = self.robot.n_joints
        if not (math.isfinite(extra_sweep_margin_m) and 0.0 <= extra_sweep_margin_m < 0.03):
            raise InputError("extra_sweep_margin_m", extra_sweep_margin_m, "a distance in [0, 0.03) m")
        radii = self.nlp.radii_m(extra_sweep_margin_m, link_margin)
        bounds: Bounds = {"tube": (-np.inf, radii**2), "joint_change": (-np.inf, np.inf), "tip_axis": (-np.inf, np.inf)}
        if max_change is not None:
            dm = np.broadcast_to(np.asarray(max_change, dtype=float), (n,))
            if not np.all(np.isfinite(dm)) or np.any(dm <= 0):
                raise InputError("max_change_rad", max_change, f"a positive number or {n} positive numbers [rad]")
            bounds["joint_change"] = (-dm, dm)
        if tip_axis is not None:
            if not (math.isfinite(axis_deg) and 0.0 <= axis_deg < 180.0):
                raise InputError("max_axis_angle_deg", axis_deg, "an angle in [0, 180) deg")
            bounds["tip_axis"] = (math.cos(math.radians(axis_deg)) - 1e-9, np.inf)
        return bounds

    def _run(self, name: str, lean: bool, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
             bounds: Bounds) -> tuple[np.ndarray, dict[str, Any], int]:
        """One solver on the lean (Eq. 12) or full (Eq. 13, camera axis) NLP: (x, stats, iterations)."""
        stack = self.nlp.lean if lean else self.nlp.full
        lbg, ubg = stack.bounds(bounds)
        if name == "sqp":
            assert self._sqp is not None
            res = self._sqp.solve(x0, p, lbx, ubx, lbg, ubg)
            return res.x, {"success": res.converged, "return_status": f"SQP: {res.status}"}, res.iterations
        solver = self._solver_for(lean)
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        return np.array(sol["x"]).ravel(), stats, int(stats.get("iter_count", 0))

    # ---------------------------------------------------------------- checks
    def _violations(self, q: np.ndarray, p: np.ndarray, tgt: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
                    bounds: Bounds, report: SolutionReport, clearance_m: float) -> dict[str, float]:
        """How much each constraint is violated at ``q`` (<= 0: met), checked independently of the solver."""
        robot = self.robot
        q_prev, axis = p[3:3 + robot.nq], p[3 + robot.nq:3 + robot.nq + 3]
        dth = q[1:] - q_prev[1:]
        lo, hi = bounds["joint_change"]
        out = {
            "tip_position": float(np.linalg.norm(report.tip_m - tgt)) - TIP_TOLERANCE_M,
            "tube": float(np.max(report.point_distances_m - np.sqrt(bounds["tube"][1]))) - TUBE_TOLERANCE_M,
            "joint_limits": float(np.max(np.maximum(lbx[:robot.nq] - q, q - ubx[:robot.nq]))) - 1e-9,
            "joint_change": float(np.max(np.maximum(lo - dth, dth - hi))) - 1e-9,
        }
        if self.options.constraint == "links":
            out["link_clearance"] = self.options.min_clearance_m - clearance_m - 1e-9
        if np.any(axis):
            out["tip_axis"] = float(bounds["tip_axis"][0] - report.tip_axis @ axis) - 1e-9
        return out

    def _result(self, x: np.ndarray, p: np.ndarray, tgt: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
                bounds: Bounds, stats: dict[str, Any], solve_time: float, iterations: int,
                solver: str, link_margin: np.ndarray | None = None) -> ConfigurationResult:
        robot, nlp = self.robot, self.nlp
        q = x[nlp.layout.q]
        report = self.checker(q)
        plain = float(report.link_clearance_m.min())  # certified: <= Coal, <= true
        margin = None
        if link_margin is not None:  # judged with the margins this q needs (not those it was solved with)
            load = load_model_for(robot)
            margin = load.link_margins_m(load.residual_bound_rad(q, "gravity")) if np.isfinite(q).all() else None
        per_link = report.link_clearance_m if margin is None else report.link_clearance_m - margin
        link = int(np.argmin(per_link))
        violations = self._violations(q, p, tgt, lbx, ubx, bounds, report, float(per_link[link]))
        worst = max(violations, key=lambda k: violations[k])
        ok = bool(stats.get("success", False)) and violations[worst] <= 0.0
        if not ok and violations[worst] <= 0.0:
            worst = "solver"
        tol_add = {"tip_position": TIP_TOLERANCE_M, "tube": TUBE_TOLERANCE_M}
        amount = 0.0 if ok or worst == "solver" else violations[worst] + tol_add.get(worst, 1e-9)
        return ConfigurationResult(
            success=ok, status=str(stats.get("return_status", "unknown")), q=q.copy(), target=tgt,
            solve_time_s=solve_time, iterations=iterations, tip_error_m=float(np.linalg.norm(report.tip_m - tgt)),
            min_clearance_m=float(per_link[link]), min_clearance_link=link + 1,
            max_joint_distance_m=float(np.max(report.point_distances_m[:robot.n_joints])),
            violated_constraint=None if ok else worst, violation=float(amount),
            objective=float(self._objective(x, p)[0][0]), pipe=self.pipe.name, solver=solver, **self._provenance,
            link_margin_m=() if margin is None else tuple(float(v) for v in margin), plain_clearance_m=plain,
            rail_bounds_m=(float(lbx[0]), float(ubx[0])),
            rail_bounds_given=(bool(lbx[0] != nlp.lbx0[0]), bool(ubx[0] != nlp.ubx0[0])),
        )


def _ipopt_options(opts: PlannerOptions) -> dict[str, Any]:
    """Ipopt settings of the configuration NLP."""
    out: dict[str, Any] = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": opts.tol,
        "ipopt.constr_viol_tol": 1e-9,  # the tip lands within ~1e-9 m
        "ipopt.mu_init": 1e-2,
        "ipopt.max_iter": opts.max_iter,
        "ipopt.mu_strategy": "monotone",
        "ipopt.fast_step_computation": "yes",
        "ipopt.bound_relax_factor": 0.0,
        "error_on_fail": False,
    }
    out.update({f"ipopt.{k}": v for k, v in opts.ipopt_options})
    return out


def _unit(v: Sequence[float], name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.linalg.norm(arr) < 1e-12:
        raise InputError(name, v, "a non-zero 3-vector")
    return arr / np.linalg.norm(arr)


def plan_configuration(
    robot: HRM,
    pipe: Pipe,
    target: Any,
    d_safe: float | PlannerOptions = 0.03,
    *,
    q_init: np.ndarray | None = None,
    **options: Any,
) -> ConfigurationResult:
    """Plan one collision-free configuration with the tip on ``target`` (paper Eq. 12).

    A convenience wrapper that builds a :class:`ConfigurationPlanner` (cached per
    robot, pipe and options) and solves once. ``options`` are
    :class:`PlannerOptions` fields (``constraint``, ``objective``, ``min_clearance_m``, ...);
    a whole :class:`PlannerOptions` may be passed instead of ``d_safe`` (``options`` then
    replace its fields).

    Example:
        >>> r = plan_configuration(HRM.default(), Pipe.load("pipe1"), {"s": 0.65})
        >>> r.success
        True
    """
    if isinstance(d_safe, PlannerOptions):
        opts = replace(d_safe, **options)
    else:
        opts = PlannerOptions(d_safe=d_safe, **options)
    return cached_planner(robot, pipe, opts).solve(target, q_init=q_init)


@lru_cache(maxsize=32)
def cached_planner(robot: HRM, pipe: Pipe, options: PlannerOptions) -> ConfigurationPlanner:
    """A :class:`ConfigurationPlanner` for these arguments, built on first use (the 32 most recent are kept)."""
    return ConfigurationPlanner(robot, pipe, options)
