"""Planning an inspection (Eq. 13): options, the per-waypoint plan and its checks, the planner."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..configuration import ConfigurationResult, PlannerOptions, cached_planner
from ..errors import InfeasibleError, InputError, check_positive
from ..pipe import Pipe
from ..robot import HRM
from .nlp import HorizonNLP
from .paths import InspectionPath
from .sqp import WaypointSqp

log = logging.getLogger(__name__)

Scheme = Literal["sequential", "receding"]
Objective = Literal["paper", "smooth"]

#: Tip error [m] below which a planned waypoint counts as reached.
WAYPOINT_TOLERANCE_M = 1e-6

#: A step slower than this reports progress through the log [s].
PROGRESS_PERIOD_S = 2.0


class WaypointProgress:
    """Logs ``planning: waypoint i/N`` every :data:`PROGRESS_PERIOD_S` (a fast plan logs nothing)."""

    def __init__(self, n_waypoints: int) -> None:
        self.n, self.t0_s = n_waypoints, time.perf_counter()
        self.next_s = self.t0_s + PROGRESS_PERIOD_S

    def __call__(self, i: int) -> None:
        now = time.perf_counter()
        if now >= self.next_s:
            log.info("planning: waypoint %d/%d, %.1f s", i + 1, self.n, now - self.t0_s)
            self.next_s = now + PROGRESS_PERIOD_S


@dataclass(frozen=True)
class InspectionOptions:
    """Options of :class:`InspectionPlanner` (fixed when the NLPs are built).

    Attributes:
        scheme: ``"sequential"`` (one waypoint per NLP) or ``"receding"`` (H jointly).
        horizon: Waypoints optimised jointly by the receding-horizon scheme.
        objective: ``"smooth"`` (sum theta^2 + w sum dtheta^2: about half the solve time,
            see docs/inspection.md) or ``"paper"`` (Eq. 13 as written: sum |theta| + w sum
            |dtheta| in slack form; less joint motion, slower and occasionally many iterations).
        change_weight: Weight w of the joint-change term (1 in Eq. 13).
        max_change_rad: Bound on every joint's change between waypoints [rad].
        rail_travel_m: The rail may move this far from the start rail position [m]
            (0 fixes it).
        solver: ``"sqp"``: an SQP in q on ProxQP (sequential scheme, smooth objective),
            falling back to Ipopt on a waypoint where it does not converge; ``"ipopt"``
            solves the horizon NLP with Ipopt warm-started from the previous waypoint
            (primal and dual, shifted for the receding horizon); ``"planner"`` calls
            the core :meth:`ConfigurationPlanner.solve` per waypoint (sequential only;
            the reference, slower); ``"auto"``: ``"sqp"`` where it applies, else ``"ipopt"``.
        compile: Compile the SQP's CasADi function to C, in the background (about 15 s
            once per robot and pipe, cached on disk; see :class:`~hrmopt.codegen.CompiledLater`):
            plans use the interpreted function until the library is ready and the compiled
            one from the next plan on (the same configurations within the SQP's 1e-7 rad
            step tolerance, tested; on the same input both functions give the same numbers).
        planner: Options of the core planner whose checked points and radii are used.
    """

    scheme: Scheme = "sequential"
    horizon: int = 5
    objective: Objective = "smooth"
    change_weight: float = 1.0
    max_change_rad: float = 0.1
    rail_travel_m: float = 0.05
    solver: Literal["auto", "sqp", "ipopt", "planner"] = "auto"
    compile: bool = True
    planner: PlannerOptions = field(default_factory=PlannerOptions)

    def validate(self) -> None:
        """Raise :class:`InputError` for an option out of range."""
        if self.scheme not in ("sequential", "receding"):
            raise InputError("scheme", self.scheme, "'sequential' or 'receding'")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or not 1 <= self.horizon <= 20:
            raise InputError("horizon", self.horizon, "an integer in [1, 20]")
        if self.objective not in ("paper", "smooth"):
            raise InputError("objective", self.objective, "'paper' or 'smooth'")
        if self.solver not in ("auto", "sqp", "ipopt", "planner"):
            raise InputError("solver", self.solver, "'auto', 'sqp', 'ipopt' or 'planner'")
        if self.solver in ("planner", "sqp") and self.scheme != "sequential":
            raise InputError("solver", self.solver, "'auto' or 'ipopt' for the receding-horizon scheme")
        if self.solver == "sqp" and self.objective != "smooth":
            raise InputError("solver", self.solver, "'auto', 'ipopt' or 'planner' for the paper objective")
        check_positive("max_change_rad", self.max_change_rad, math.pi)
        for name in ("change_weight", "rail_travel_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InputError(name, v, "a finite number >= 0")

    @property
    def resolved_solver(self) -> str:
        """The solver ``"auto"`` stands for: the SQP where it applies, else Ipopt."""
        if self.solver != "auto":
            return self.solver
        return "sqp" if self.scheme == "sequential" and self.objective == "smooth" else "ipopt"

    @property
    def stages(self) -> int:
        """Configurations per NLP (1 for the sequential scheme)."""
        return self.horizon if self.scheme == "receding" else 1


@dataclass(frozen=True)
class InspectionPlan:
    """Configurations for every waypoint of an inspection path.

    Attributes:
        success: Every waypoint solved and verified (tip, limits, joint change, certified clearance).
        q: Planned configuration per waypoint, shape (N, nq) (rows after a failure repeat the last).
        q_start: Configuration before the first waypoint.
        waypoints: Target of each row [m], (N, 3).
        tip_error_m: Distance between each planned tip and its waypoint [m], (N,).
        min_clearance_m: Certified clearance of each planned configuration [m], (N,).
        joint_change_rad: Largest joint change from the previous configuration [rad], (N,).
        solve_time_s: Wall time of each NLP solve [s], (N,).
        iterations: Solver iterations per waypoint, (N,).
        plan_time_s: Wall time of the whole plan, verification excluded [s].
        verify_time_s: Wall time of the clearance / limit verification [s].
        scheme, objective, solver, horizon: What produced it.
        failed_index: First waypoint that could not be solved (-1 if none).
        status: ``"solved"`` or the reason for failure.
        fallbacks: Waypoints where the SQP did not converge and Ipopt solved instead.
        compiled: The SQP evaluated its compiled C function (False: interpreted, or no SQP).
    """

    success: bool
    q: np.ndarray
    q_start: np.ndarray
    waypoints: np.ndarray
    tip_error_m: np.ndarray
    min_clearance_m: np.ndarray
    joint_change_rad: np.ndarray
    solve_time_s: np.ndarray
    iterations: np.ndarray
    plan_time_s: float
    verify_time_s: float
    scheme: str
    objective: str
    solver: str
    horizon: int
    failed_index: int = -1
    status: str = "solved"
    fallbacks: int = 0
    compiled: bool = False

    @property
    def joint_motion_rad(self) -> float:
        """Total joint travel sum_i sum_j |theta_ij - theta_(i-1)j| over the plan [rad]."""
        q = np.vstack([self.q_start, self.q])
        return float(np.abs(np.diff(q[:, 1:], axis=0)).sum())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (configurations included)."""
        return {
            "success": self.success, "status": self.status, "scheme": self.scheme,
            "objective": self.objective, "solver": self.solver, "horizon": self.horizon,
            "n_waypoints": int(len(self.q)), "failed_index": self.failed_index, "fallbacks": self.fallbacks,
            "compiled": self.compiled,
            "plan_time_s": self.plan_time_s, "verify_time_s": self.verify_time_s,
            "solve_time_median_s": float(np.median(self.solve_time_s)) if len(self.q) else 0.0,
            "tip_error_max_m": float(np.max(self.tip_error_m, initial=0.0)),
            "min_clearance_m": float(np.min(self.min_clearance_m, initial=np.inf)),
            "max_joint_change_rad": float(np.max(self.joint_change_rad, initial=0.0)),
            "joint_motion_rad": self.joint_motion_rad,
            "q": self.q.tolist(),
        }


class InspectionPlanner:
    """Eq. 13 along an inspection path, sequential or receding-horizon; built once, reused.

    Example:
        >>> robot, pipe = HRM.default(), Pipe.load("pipe1")
        >>> planner = InspectionPlanner(robot, pipe)
        >>> path = inspection_path(pipe, "circle")
        >>> plan = planner.plan(path, start_configuration(robot, pipe, path.start))
        >>> plan.success
        True
    """

    def __init__(self, robot: HRM, pipe: Pipe, options: InspectionOptions | None = None, **overrides: Any) -> None:
        opts = options if options is not None else InspectionOptions()
        if overrides:
            opts = InspectionOptions(**{**opts.__dict__, **overrides})
        opts.validate()
        self.robot, self.pipe, self.options = robot, pipe, opts
        core_opts = PlannerOptions(**{**opts.planner.__dict__, "objective": opts.objective})
        self.core = cached_planner(robot, pipe, core_opts)
        t0 = time.perf_counter()
        self.nlp = HorizonNLP(self.core, opts.stages, opts.objective, core_opts.regularization)
        self._solver = self.nlp.ipopt()
        self._sqp = WaypointSqp(self.nlp, compiled=opts.compile) if opts.resolved_solver == "sqp" else None
        self.build_time_s = time.perf_counter() - t0
        log.debug("inspection NLP built in %.3f s", self.build_time_s)

    def wait_compiled(self, timeout_s: float | None = None) -> bool:
        """Wait for the SQP's compiled function (see ``compile``); True if the next plan uses it."""
        return self._sqp is not None and self._sqp.wait_compiled(timeout_s)

    def rail_bounds(self, q_start: np.ndarray) -> tuple[float, float]:
        """Rail bounds of the inspection [m]: ``rail_travel_m`` around the start, within the limits.

        The rail never goes below where the exit can still start (the SCA's straight start, a
        whole arm length behind, must fit on the rail; 1 um is left for the tracker), unless
        the inspection starts there already.
        """
        robot = self.robot
        exit_floor = min(robot.q_lower[0] + robot.arm_length_m + 1e-6, q_start[0])
        lo = max(robot.q_lower[0], exit_floor, q_start[0] - self.options.rail_travel_m)
        hi = min(self.robot.q_upper[0], q_start[0] + self.options.rail_travel_m)
        return lo, hi

    def plan(self, path: InspectionPath | np.ndarray, q_start: np.ndarray) -> InspectionPlan:
        """Configurations for every waypoint of ``path`` starting from ``q_start``."""
        q_start = self.robot.check_configuration(q_start, "q_start")
        waypoints = path.points if isinstance(path, InspectionPath) else np.asarray(path, dtype=float)
        if waypoints.ndim != 2 or waypoints.shape[1] != 3 or not np.all(np.isfinite(waypoints)):
            raise InputError("path", np.shape(waypoints), "waypoints (N, 3) [m], finite")
        t0 = time.perf_counter()
        fallbacks = 0  # waypoints the SQP left to Ipopt
        if self.options.resolved_solver == "planner":
            q, times, iters, failed, status = self._plan_with_core(waypoints, q_start)
        elif self._sqp is not None:
            q, times, iters, failed, status, fallbacks = self._plan_sqp(waypoints, q_start)
        else:
            q, times, iters, failed, status = self._plan_horizon(waypoints, q_start)
        plan_time = time.perf_counter() - t0
        return self._verified(q, q_start, waypoints, times, iters, plan_time, failed, status, fallbacks)

    # ------------------------------------------------------------- schemes
    def _plan_horizon(self, waypoints: np.ndarray, q_start: np.ndarray) -> tuple[Any, ...]:
        nlp, opts, H = self.nlp, self.options, self.options.stages
        L, G = nlp.layout.size, nlp.layout.n_g
        lbx, ubx, lbg, ubg = nlp.bounds(self.rail_bounds(q_start), opts.max_change_rad)
        x = np.tile(nlp.stage_guess(q_start, q_start), H)
        lam_g, lam_x = np.zeros(nlp.n_g), np.zeros(nlp.n_x)
        q_prev = q_start
        rows: list[np.ndarray] = []
        times: list[float] = []
        iters: list[int] = []
        progress = WaypointProgress(len(waypoints))
        for i in range(len(waypoints)):
            progress(i)
            targets = waypoints[np.minimum(np.arange(i, i + H), len(waypoints) - 1)]
            p = nlp.parameters(targets, q_prev, opts.change_weight)
            t = time.perf_counter()
            sol = self._solver(x0=x, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=lam_g, lam_x0=lam_x)
            times.append(time.perf_counter() - t)
            stats = self._solver.stats()
            iters.append(int(stats.get("iter_count", -1)))
            xs = np.array(sol["x"]).ravel()
            if not stats.get("success", False):
                return rows, times, iters, i, f"waypoint {i}: {stats.get('return_status', 'failed')}"
            q_prev = xs[:self.robot.nq].copy()
            rows.append(q_prev)
            # Shift the window: stage k+1 becomes stage k, the last stage is repeated.
            x = np.r_[xs[L:], xs[-L:]]
            lg, lx = np.array(sol["lam_g"]).ravel(), np.array(sol["lam_x"]).ravel()
            lam_g, lam_x = np.r_[lg[G:], lg[-G:]], np.r_[lx[L:], lx[-L:]]
        return rows, times, iters, -1, "solved"

    def _plan_sqp(self, waypoints: np.ndarray, q_start: np.ndarray) -> tuple[Any, ...]:
        sqp, robot, opts = self._sqp, self.robot, self.options
        assert sqp is not None
        rail_lo, rail_hi = self.rail_bounds(q_start)
        rho2, dm, w = self.nlp.rhos**2, opts.max_change_rad, opts.change_weight
        sqp.use_ready_function()  # a plan runs on one function: compiled or interpreted, never both
        sqp.reset(q_start)
        q_prev = q_start
        rows: list[np.ndarray] = []
        times: list[float] = []
        iters: list[int] = []
        fallbacks = 0
        progress = WaypointProgress(len(waypoints))
        for i, wp in enumerate(waypoints):
            progress(i)
            lo = np.r_[rail_lo, np.maximum(robot.q_lower[1:], q_prev[1:] - dm)]
            hi = np.r_[rail_hi, np.minimum(robot.q_upper[1:], q_prev[1:] + dm)]
            t = time.perf_counter()
            q, it = sqp.solve(wp, q_prev, q_prev, w, (lo, hi), rho2)
            if q is None:  # not converged: Ipopt on the same NLP, then carry on with the SQP
                q, it = self._ipopt_one(wp, q_prev, (rail_lo, rail_hi))
                fallbacks += 1
                if q is not None:
                    sqp.reset(q)
            times.append(time.perf_counter() - t)
            iters.append(it)
            if q is None:
                return rows, times, iters, i, self._diagnosis(i, wp, q_prev, (rail_lo, rail_hi)), fallbacks
            q_prev = q
            rows.append(q)
        return rows, times, iters, -1, "solved", fallbacks

    def _diagnosis(self, i: int, target: np.ndarray, q_prev: np.ndarray, rail: tuple[float, float]) -> str:
        """Why waypoint ``i`` has no solution: the core planner's verdict on the same constraints."""
        opts = self.options
        res = self.core.solve(target, q_init=q_prev, q_prev=q_prev, change_weight=opts.change_weight,
                              max_change_rad=opts.max_change_rad, rail_bounds_m=rail)
        reason = res.failure_reason() if not res.success else "the SQP and Ipopt did not converge"
        return f"waypoint {i} {np.round(target, 4).tolist()}: {reason}"

    def _ipopt_one(self, target: np.ndarray, q_prev: np.ndarray,
                   rail_bounds_m: tuple[float, float]) -> tuple[np.ndarray | None, int]:
        nlp = self.nlp
        lbx, ubx, lbg, ubg = nlp.bounds(rail_bounds_m, self.options.max_change_rad)
        p = nlp.parameters(target[None, :], q_prev, self.options.change_weight)
        sol = self._solver(x0=nlp.stage_guess(q_prev, q_prev), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        ok = bool(stats.get("success", False))
        return (np.array(sol["x"]).ravel()[:self.robot.nq] if ok else None), int(stats.get("iter_count", -1))

    def _plan_with_core(self, waypoints: np.ndarray, q_start: np.ndarray) -> tuple[Any, ...]:
        opts = self.options
        rail = self.rail_bounds(q_start)
        q_prev = q_start
        rows: list[np.ndarray] = []
        times: list[float] = []
        iters: list[int] = []
        progress = WaypointProgress(len(waypoints))
        for i, wp in enumerate(waypoints):
            progress(i)
            res = self.core.solve(wp, q_init=q_prev, q_prev=q_prev, change_weight=opts.change_weight,
                                  max_change_rad=opts.max_change_rad, rail_bounds_m=rail)
            times.append(res.solve_time_s)
            iters.append(res.iterations)
            if not res.success:
                return rows, times, iters, i, f"waypoint {i} {np.round(wp, 4).tolist()}: {res.failure_reason()}"
            q_prev = res.q
            rows.append(q_prev)
        return rows, times, iters, -1, "solved"

    # -------------------------------------------------------------- checks
    def _verified(self, rows: list[np.ndarray], q_start: np.ndarray, waypoints: np.ndarray, times: list[float],
                  iters: list[int], plan_time: float, failed: int, status: str, fallbacks: int) -> InspectionPlan:
        t0 = time.perf_counter()
        robot, n = self.robot, len(waypoints)
        q = np.array(rows) if rows else np.empty((0, robot.nq))
        if len(q) < n:  # after a failure, the remaining rows hold the last good configuration
            q = np.vstack([q, np.repeat((q[-1] if len(q) else q_start)[None], n - len(q), axis=0)])
        tip = np.array([robot.tip_position(x) for x in q])
        tip_err = np.linalg.norm(tip - waypoints, axis=1)
        change = np.abs(np.diff(np.vstack([q_start, q])[:, 1:], axis=0)).max(axis=1)
        clear = self.core.certifier.configuration_bounds(q).min(axis=1) if len(q) else np.empty(0)
        ok = failed < 0 and bool(
            np.all(tip_err <= WAYPOINT_TOLERANCE_M) and np.all(clear >= 0.0)
            and np.all(change <= self.options.max_change_rad + 1e-9)
            and all(robot.within_limits(x) for x in q)
        )
        if failed < 0 and not ok:
            status = "verification failed (tip, clearance, joint change or limits)"
        o = self.options
        return InspectionPlan(
            success=ok, q=q, q_start=q_start, waypoints=np.array(waypoints), tip_error_m=tip_err,
            min_clearance_m=clear, joint_change_rad=change, solve_time_s=np.array(times),
            iterations=np.array(iters), plan_time_s=plan_time, verify_time_s=time.perf_counter() - t0,
            scheme=o.scheme, objective=o.objective, solver=o.resolved_solver, horizon=o.stages,
            failed_index=failed, status=status, fallbacks=fallbacks,
            compiled=self._sqp is not None and self._sqp.compiled,
        )


def start_configuration(robot: HRM, pipe: Pipe, target: np.ndarray | dict[str, Any]) -> np.ndarray:
    """The configuration insertion ends in for ``target`` (the core planner, default options).

    Raises :class:`~hrmopt.errors.InfeasibleError` (naming the violated constraint and by how much)
    if there is none; :func:`start_result` returns the failed result instead.
    """
    res = start_result(robot, pipe, target)
    if not res.success:
        raise InfeasibleError(f"insertion configuration for the start {np.round(res.target, 4).tolist()}: "
                              f"{res.violated_constraint}", res.violation, f"<= 0 ({res.failure_reason()})")
    return res.q


def start_result(robot: HRM, pipe: Pipe, target: np.ndarray | dict[str, Any]) -> ConfigurationResult:
    """:func:`start_configuration`'s solve, success or not."""
    return cached_planner(robot, pipe, PlannerOptions()).solve(target)


def unplanned(planner: InspectionPlanner, waypoints: np.ndarray, q_start: np.ndarray, status: str) -> InspectionPlan:
    """The failed plan of a path that could not start (no waypoint solved): every row is ``q_start``."""
    robot, points = planner.robot, np.asarray(waypoints, dtype=float).reshape(-1, 3)
    n = len(points)
    clear = planner.core.certifier.configuration_bounds(q_start[None]).min(axis=1)
    o = planner.options
    return InspectionPlan(
        success=False, q=np.tile(q_start, (n, 1)), q_start=q_start, waypoints=points,
        tip_error_m=np.linalg.norm(points - robot.tip_position(q_start), axis=1),
        min_clearance_m=np.repeat(clear, n), joint_change_rad=np.zeros(n), solve_time_s=np.zeros(n),
        iterations=np.zeros(n, dtype=int), plan_time_s=0.0, verify_time_s=0.0, scheme=o.scheme, objective=o.objective,
        solver=o.resolved_solver, horizon=o.stages, failed_index=0, status=status)
