"""Real-time tip tracking with clearance: the paper's Eq. 8 law and a ProxSuite null-space QP.

Both laws map the tip task and a secondary task to a joint velocity every
control period ``dt_s`` and integrate it (Eq. 9, ``q <- q + q_dot dt``):

* tip task (primary): ``J_tip q_dot = v``, ``v = x_dot_ref + k_tip (x_ref - x)``,
  with ``J_tip`` the 3 x nq position rows of the LOCAL_WORLD_ALIGNED tip Jacobian;
* secondary task: ``q_dot_N = q_dot_post + k_post (q_post - q) + k_clear grad H``,
  the gradient of ``H(q) = -1/2 sum_i max(0, d_H - d_i(q))^2`` (pushes links that
  come within ``d_H`` of the wall away from it), plus attraction to the planned
  configuration ``q_post(t)`` of :mod:`hrmopt.inspection`.

``controller="pinv"`` is Eq. 8: ``q_dot = J^+ v + (I - J^+ J) q_dot_N``, scaled
down uniformly to the velocity limits. ``controller="qp"`` (default) solves

    min 1/2 ||q_dot - q_dot_N||^2
    s.t. J_tip q_dot = v
         max(-v_max, (q_lo - q)/dt) <= q_dot <= min(v_max, (q_hi - q)/dt)   (box)
         n_i^T J_i q_dot >= -xi (d_i - d_s) / (d_in - d_s)   for each link with d_i < d_in

which equals Eq. 8 whenever no inequality is active (the minimum-norm
deviation from ``q_dot_N`` on the task manifold). The last rows are the
velocity damper: ``d_i`` is the Coal clearance of link ``i``, ``n_i`` the unit
normal from its closest wall point to its closest capsule point ``p_i`` and
``J_i`` the Jacobian of ``p_i`` attached to link i (``d_dot = n_i^T J_i q_dot``).
With ``xi dt < d_in - d_s`` the discrete clearance cannot drop below ``d_s``.
The QP is allocated once (ProxQP dense, box constraints), updated and
warm-started every tick; if it is not solved :class:`~hrmopt.errors.TrackingError`
is raised (a stale command is never returned).

Coal is called only for links that can be near the wall: each link keeps its
last exact clearance ``d_ref`` at ``q_ref``; every point of link ``i`` moves at
most ``sum_j lever_ij |q_j - q_ref_j|`` (``lever_ij``: the chain length from
joint j to the end of link i plus the capsule radius), so
``d_ref - lever_i . |q - q_ref|`` is a rigorous lower bound and Coal is
queried only when that bound falls below the influence distance. A link that
stays near is measured again once it may have moved ``coal_refresh_m`` (1 mm);
in between its clearance is the Coal-anchored linearisation
``d_ref + grad_ref . (q - q_ref)`` (error ~ refresh^2 / (2 R), micrometres).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
import proxsuite

from .clearance import ClearanceChecker
from .errors import InputError, TrackingError
from .pipe import Pipe
from .robot import HRM

log = logging.getLogger(__name__)

ControllerName = Literal["qp", "pinv"]
_QP_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass(frozen=True)
class TrackerOptions:
    """Options of :class:`Tracker`.

    Attributes:
        controller: ``"qp"`` (ProxSuite QP, default) or ``"pinv"`` (Eq. 8).
        dt_s: Control period [s].
        tip_gain_1_s: Feedback gain k_tip on the tip error [1/s] (k_tip dt < 1).
        posture_gain_1_s: Gain k_post towards the planned configuration [1/s].
        clearance_gain: Gain k_clear of the clearance gradient [rad/s per m].
        clearance_influence_m: d_H: links closer to the wall are pushed away [m].
        damper_influence_m: d_in: the velocity damper acts below this clearance [m].
        damper_safety_m: d_s: clearance the damper keeps [m].
        damper_speed_m_s: xi: approach speed allowed at d_in [m/s].
        coal_refresh_m: A near link is measured again by Coal once it may have moved
            this far [m] (<= d_s, so the per-step lower bound stays >= 0 while the
            damper holds d_s).
        rail_free: Let the tracker move the rail (else its velocity is 0).
        rail_bounds_m: Rail range the tracker keeps to [m] (default: the robot's rail limits).
    """

    controller: ControllerName = "qp"
    dt_s: float = 0.005
    tip_gain_1_s: float = 100.0
    posture_gain_1_s: float = 5.0
    clearance_gain: float = 20.0
    clearance_influence_m: float = 0.008
    damper_influence_m: float = 0.006
    damper_safety_m: float = 0.001
    damper_speed_m_s: float = 0.02
    coal_refresh_m: float = 0.001
    rail_free: bool = False
    rail_bounds_m: tuple[float, float] | None = None

    def validate(self) -> None:
        """Raise :class:`InputError` for an option out of range."""
        if self.rail_bounds_m is not None:
            lo, hi = self.rail_bounds_m
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InputError("rail_bounds_m", self.rail_bounds_m, "(lower, upper) finite with lower <= upper [m]")
        if self.controller not in ("qp", "pinv"):
            raise InputError("controller", self.controller, "'qp' or 'pinv'")
        for name in ("dt_s", "tip_gain_1_s", "damper_influence_m", "damper_speed_m_s", "clearance_influence_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InputError(name, v, "a finite number > 0")
        for name in ("posture_gain_1_s", "clearance_gain", "damper_safety_m", "coal_refresh_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InputError(name, v, "a finite number >= 0")
        if self.dt_s > 0.1:
            raise InputError("dt_s", self.dt_s, "a control period in (0, 0.1] s")
        if self.tip_gain_1_s * self.dt_s >= 1.0:
            raise InputError("tip_gain_1_s", self.tip_gain_1_s, f"< 1 / dt_s = {1 / self.dt_s:.4g} 1/s")
        if not self.damper_safety_m < self.damper_influence_m:
            raise InputError("damper_safety_m", self.damper_safety_m, f"< damper_influence_m = {self.damper_influence_m}")
        if self.coal_refresh_m > self.damper_safety_m:
            raise InputError("coal_refresh_m", self.coal_refresh_m, f"<= damper_safety_m = {self.damper_safety_m}")
        if self.damper_speed_m_s * self.dt_s >= self.damper_influence_m - self.damper_safety_m:
            raise InputError("damper_speed_m_s", self.damper_speed_m_s, "xi dt < d_in - d_s (discrete damper)")


@dataclass(frozen=True)
class TaskJacobians:
    """The tracker's task quantities at one configuration.

    Attributes:
        tip_m: Tip position [m].
        tip_jacobian: d tip / d q, 3 x nq (LOCAL_WORLD_ALIGNED linear rows).
        links: 1-based indices of the links whose clearance was measured.
        clearance_m: Their Coal clearance [m].
        clearance_jacobian: d clearance / d q, one row per link (len(links) x nq).
        lower_bound_m: Rigorous lower bound of every link's clearance [m] (exact where measured).
    """

    tip_m: np.ndarray
    tip_jacobian: np.ndarray
    links: np.ndarray
    clearance_m: np.ndarray
    clearance_jacobian: np.ndarray
    lower_bound_m: np.ndarray


class LinkProximity:
    """Coal clearance of the links that can be near the wall, with their Jacobians.

    Each link keeps its last Coal measurement ``(q_c, d_c, grad_c)``. A link whose
    rigorous lower bound ``d_c - lever . |q - q_c|`` is at least ``influence_m`` is
    not near. A near link is measured again by Coal once it may have moved more
    than ``refresh_m`` since its last measurement; in between, its clearance is the
    Coal-anchored linearisation ``d_c + grad_c . (q - q_c)`` (second-order error
    about ``refresh^2 / (2 R)``, micrometres) and its gradient ``grad_c``.

    Args:
        robot, pipe: The robot and the pipe.
        influence_m: Links whose clearance may be below this are near [m].
        refresh_m: Largest displacement bound between two Coal measurements of a near link [m].
    """

    def __init__(self, robot: HRM, pipe: Pipe, influence_m: float, refresh_m: float = 0.0) -> None:
        self.robot, self.influence_m, self.refresh_m = robot, influence_m, refresh_m
        self.checker = ClearanceChecker(robot, pipe)
        n, r = robot.n_joints, robot.link_radius_m
        reach = np.r_[0.0, np.cumsum(robot.link_lengths_m)]  # chain length from joint 1 to each link end
        lever = np.zeros((n, robot.nq))
        lever[:, 0] = 1.0  # the rail translates every point by its own travel
        for i in range(n):
            for j in range(i + 1):  # joint j+1 (0-based j) moves link i+1: lever up to its far end
                lever[i, j + 1] = reach[i + 1] - reach[j] + r
        self.lever = lever
        self._q_ref = np.zeros((n, robot.nq))
        self._d_ref = np.full(n, -np.inf)
        self._grad = np.zeros((n, robot.nq))
        self._has_grad = np.zeros(n, dtype=bool)
        self.coal_queries = 0

    def reset(self, q: np.ndarray) -> None:
        """Measure every link at ``q`` (the start of a run)."""
        c = self.checker(q)
        self._q_ref[:] = q
        self._d_ref[:] = c.per_link_m
        self._has_grad[:] = False

    def _displacement(self, q: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->i", self.lever, np.abs(q - self._q_ref))

    def lower_bounds(self, q: np.ndarray) -> np.ndarray:
        """Lower bound of each link's clearance at ``q`` [m]."""
        return self._d_ref - self._displacement(q)

    def measure(self, model: pin.Model, data: pin.Data, q: np.ndarray) -> TaskJacobians:
        """Task quantities at ``q``; ``data`` must hold ``computeJointJacobians(q)`` and frame placements."""
        robot = self.robot
        tip = data.oMf[robot.tip_frame_id].translation.copy()
        J_tip = pin.getFrameJacobian(model, data, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        disp = self._displacement(q)
        lb = self._d_ref - disp
        near = np.flatnonzero(lb < self.influence_m)
        d = np.empty(len(near))
        first = True
        for k, i in enumerate(near):
            if self._has_grad[i] and disp[i] <= self.refresh_m:
                d[k] = self._d_ref[i] + self._grad[i] @ (q - self._q_ref[i])
                continue
            d[k], self._grad[i] = self._link_row(model, data, q, int(i), update=first)
            first = False
            self.coal_queries += 1
            self._q_ref[i], self._d_ref[i], self._has_grad[i] = q, d[k], True
            lb[i] = d[k]
        return TaskJacobians(tip, J_tip, near + 1, d, self._grad[near].copy(), lb)

    def _link_row(self, model: pin.Model, data: pin.Data, q: np.ndarray, i: int, update: bool) -> tuple[float, np.ndarray]:
        """Coal clearance of link ``i + 1`` and its gradient ``n^T J_p`` (1 x nq)."""
        dist, p_robot, p_wall = self.checker.link_clearance(q, i + 1, update=update)
        gap = p_robot - p_wall
        norm = float(np.linalg.norm(gap))
        if dist <= 0.0 or norm < 1e-12:
            raise TrackingError(f"link {i + 1} touches the wall (clearance {dist:.3g} m): no clearance direction")
        nrm = gap / norm
        jid = self.robot.joint_ids[i]
        J = pin.getJointJacobian(model, data, jid, pin.LOCAL_WORLD_ALIGNED)
        lever = p_robot - data.oMi[jid].translation
        return float(dist), nrm @ J[:3] + np.cross(lever, nrm) @ J[3:]


def task_jacobians(robot: HRM, proximity: LinkProximity, q: np.ndarray) -> TaskJacobians:
    """Tip and clearance quantities at ``q`` (all links measured), for tests and inspection."""
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    proximity._d_ref[:] = -np.inf  # noqa: SLF001  (force a Coal measurement of every link)
    proximity._has_grad[:] = False  # noqa: SLF001
    return proximity.measure(robot.model, data, q)


@dataclass(frozen=True)
class Reference:
    """Reference of one control tick.

    Attributes:
        tip_m: Tip position to reach at the end of the tick [m].
        tip_velocity_m_s: Feed-forward tip velocity over the tick [m/s].
        q_post: Planned configuration at the end of the tick.
        q_post_velocity: Its rate over the tick.
    """

    tip_m: np.ndarray
    tip_velocity_m_s: np.ndarray
    q_post: np.ndarray
    q_post_velocity: np.ndarray


class Tracker:
    """Executes tip references at ``dt_s`` with the QP or the Eq. 8 law (one interface).

    Example:
        >>> tracker = Tracker(HRM.default(), Pipe.load("pipe1"))
        >>> tracker.reset(q_start)                                      # doctest: +SKIP
        >>> q_dot = tracker.command(q, reference)                       # doctest: +SKIP
    """

    def __init__(self, robot: HRM, pipe: Pipe, options: TrackerOptions | None = None, **overrides: object) -> None:
        opts = options if options is not None else TrackerOptions()
        if overrides:
            opts = TrackerOptions(**{**opts.__dict__, **overrides})  # type: ignore[arg-type]
        opts.validate()
        self.robot, self.pipe, self.options = robot, pipe, opts
        self.data = robot.model.createData()
        influence = max(opts.clearance_influence_m, opts.damper_influence_m)
        self.proximity = LinkProximity(robot, pipe, influence, opts.coal_refresh_m)
        self.cols = np.arange(robot.nq) if opts.rail_free else np.arange(1, robot.nq)
        nv, n = len(self.cols), robot.n_joints
        self.v_max = robot.velocity_limit[self.cols]
        self.q_lower, self.q_upper = robot.q_lower.copy(), robot.q_upper.copy()
        if opts.rail_bounds_m is not None:
            self.q_lower[0] = max(self.q_lower[0], opts.rail_bounds_m[0])
            self.q_upper[0] = min(self.q_upper[0], opts.rail_bounds_m[1])
        self._qp = proxsuite.proxqp.dense.QP(nv, 3, n, True)
        self._qp.settings.eps_abs = 1e-9
        self._qp.settings.eps_rel = 0.0
        self._qp.settings.verbose = False
        self._qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._qp_ready = False
        self._H = np.eye(nv)
        self._C = np.zeros((n, nv))
        self._l = np.full(n, -np.inf)
        self._u = np.full(n, np.inf)
        self.last: TaskJacobians | None = None

    def reset(self, q: np.ndarray) -> None:
        """Start a run at ``q`` (measures every link's clearance)."""
        self.proximity.reset(self.robot.check_configuration(q))

    def command(self, q: np.ndarray, ref: Reference) -> np.ndarray:
        """Joint velocity for this tick (full nq vector); raises :class:`TrackingError` if none is safe."""
        o, model, data = self.options, self.robot.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        tasks = self.proximity.measure(model, data, q)
        self.last = tasks
        v = ref.tip_velocity_m_s + o.tip_gain_1_s * (ref.tip_m - ref.tip_velocity_m_s * o.dt_s - tasks.tip_m)
        push = np.maximum(o.clearance_influence_m - tasks.clearance_m, 0.0)
        grad_h = push @ tasks.clearance_jacobian
        q_dot_n = ref.q_post_velocity + o.posture_gain_1_s * (ref.q_post - q) + o.clearance_gain * grad_h
        if o.controller == "qp":
            sol = self._solve_qp(q, tasks, v, q_dot_n[self.cols])
        else:
            sol = self._pinv(q, tasks, v, q_dot_n[self.cols])
        q_dot = np.zeros(self.robot.nq)
        q_dot[self.cols] = sol
        return q_dot

    # ----------------------------------------------------------------- laws
    def _pinv(self, q: np.ndarray, tasks: TaskJacobians, v: np.ndarray, q_dot_n: np.ndarray) -> np.ndarray:
        J = tasks.tip_jacobian[:, self.cols]
        J_pinv = J.T @ np.linalg.inv(J @ J.T)
        q_dot = J_pinv @ v + q_dot_n - J_pinv @ (J @ q_dot_n)
        scale = float(np.max(np.abs(q_dot) / self.v_max))
        if scale > 1.0:
            q_dot = q_dot / scale
        q_next = q[self.cols] + q_dot * self.options.dt_s
        if np.any(q_next < self.q_lower[self.cols]) or np.any(q_next > self.q_upper[self.cols]):
            raise TrackingError("pseudo-inverse command leaves the joint limits")
        return q_dot

    def _solve_qp(self, q: np.ndarray, tasks: TaskJacobians, v: np.ndarray, q_dot_n: np.ndarray) -> np.ndarray:
        o, cols = self.options, self.cols
        self._C[:] = 0.0
        self._l[:] = -np.inf
        active = tasks.clearance_m < o.damper_influence_m
        idx = tasks.links[active] - 1
        self._C[idx] = tasks.clearance_jacobian[active][:, cols]
        self._l[idx] = -o.damper_speed_m_s * (tasks.clearance_m[active] - o.damper_safety_m) / (
            o.damper_influence_m - o.damper_safety_m)
        lo = np.maximum(-self.v_max, (self.q_lower[cols] - q[cols]) / o.dt_s)
        hi = np.minimum(self.v_max, (self.q_upper[cols] - q[cols]) / o.dt_s)
        data = dict(H=self._H, g=-q_dot_n, A=tasks.tip_jacobian[:, cols], b=v, C=self._C, l=self._l, u=self._u,
                    l_box=lo, u_box=hi)
        if self._qp_ready:
            self._qp.update(**data)
        else:
            self._qp.init(**data)
            self._qp_ready = True
        self._qp.solve()
        info = self._qp.results.info
        if info.status != _QP_SOLVED:
            raise TrackingError(f"tracking QP not solved ({info.status.name}): no safe command")
        return np.clip(np.array(self._qp.results.x), lo, hi)  # ProxQP meets the box to its tolerance only


@dataclass(frozen=True)
class TrackingRun:
    """What :func:`track` executed.

    Attributes:
        t_s: Sample times [s], (M,).
        q: Configuration per sample, (M, nq).
        tip_m: Executed tip per sample [m], (M, 3).
        reference_m: Reference tip per sample [m], (M, 3).
        error_m: ``|tip - reference|`` per sample [m], (M,).
        clearance_m: Lower bound of the smallest link clearance per sample [m]
            (exact Coal value whenever a link is within the influence distance), (M,).
        segment: Index of the waypoint each sample moves towards, (M,).
        waypoint_samples: Sample at which each waypoint is due, (N,).
        step_time_s: Wall time of each control step [s], (M - 1,).
        controller: ``"qp"`` or ``"pinv"``.
    """

    t_s: np.ndarray
    q: np.ndarray
    tip_m: np.ndarray
    reference_m: np.ndarray
    error_m: np.ndarray
    clearance_m: np.ndarray
    segment: np.ndarray
    waypoint_samples: np.ndarray
    step_time_s: np.ndarray
    controller: str


def track(tracker: Tracker, q_start: np.ndarray, waypoints: np.ndarray, q_plan: np.ndarray,
          speed_m_s: float = 0.02) -> TrackingRun:
    """Move the tip through ``waypoints`` at ``speed_m_s``, the posture along ``q_plan``.

    Between waypoints the reference moves in a straight line at constant speed;
    each segment takes a whole number of control periods, so every waypoint is
    due exactly at a sample. Raises :class:`TrackingError` if a command cannot be found.
    """
    robot, dt = tracker.robot, tracker.options.dt_s
    if not (isinstance(speed_m_s, (int, float)) and math.isfinite(speed_m_s) and speed_m_s > 0):
        raise InputError("speed_m_s", speed_m_s, "a finite tip speed > 0 [m/s]")
    q = robot.check_configuration(q_start, "q_start").copy()
    tracker.reset(q)
    p_prev, q_prev = robot.tip_position(q), q.copy()
    qs, tips, refs, seg = [q.copy()], [p_prev.copy()], [p_prev.copy()], [0]
    clear: list[float] = []
    due: list[int] = []
    times: list[float] = []
    for k, (p_next, q_next) in enumerate(zip(waypoints, q_plan)):
        n_steps = max(1, math.ceil(np.linalg.norm(p_next - p_prev) / (speed_m_s * dt) - 1e-9))
        v_tip, v_post = (p_next - p_prev) / (n_steps * dt), (q_next - q_prev) / (n_steps * dt)
        for j in range(1, n_steps + 1):
            u = j / n_steps
            ref = Reference(p_prev + u * (p_next - p_prev), v_tip, q_prev + u * (q_next - q_prev), v_post)
            t0 = time.perf_counter()
            try:
                q_dot = tracker.command(q, ref)
            except TrackingError as exc:
                partial = _run(tracker, q, qs, tips, refs, clear, seg, due, times)
                raise TrackingError(str(exc), step=len(qs) - 1, partial=partial) from exc
            q = np.clip(q + q_dot * dt, tracker.q_lower, tracker.q_upper)  # never past a limit, not even by rounding
            times.append(time.perf_counter() - t0)
            tasks = tracker.last
            assert tasks is not None
            tips[-1] = tasks.tip_m
            clear.append(float(np.min(tasks.lower_bound_m)))
            qs.append(q.copy())
            tips.append(np.zeros(3))
            refs.append(ref.tip_m)
            seg.append(k)
        due.append(len(qs) - 1)
        p_prev, q_prev = p_next, q_next
    return _run(tracker, q, qs, tips, refs, clear, seg, due, times)


def _run(tracker: Tracker, q: np.ndarray, qs: list[np.ndarray], tips: list[np.ndarray], refs: list[np.ndarray],
         clear: list[float], seg: list[int], due: list[int], times: list[float]) -> TrackingRun:
    """The :class:`TrackingRun` of the samples so far, ending at ``q`` (its tip and clearance measured)."""
    tips[-1] = tracker.robot.tip_position(q)
    clear.append(float(np.min(tracker.proximity.lower_bounds(q))))
    if clear[-1] < tracker.options.damper_influence_m:
        clear[-1] = tracker.proximity.checker.min_m(q)
    tip_arr, ref_arr = np.array(tips), np.array(refs)
    return TrackingRun(
        t_s=tracker.options.dt_s * np.arange(len(qs)), q=np.array(qs), tip_m=tip_arr, reference_m=ref_arr,
        error_m=np.linalg.norm(tip_arr - ref_arr, axis=1), clearance_m=np.array(clear),
        segment=np.array(seg), waypoint_samples=np.array(due, dtype=int), step_time_s=np.array(times),
        controller=tracker.options.controller,
    )
