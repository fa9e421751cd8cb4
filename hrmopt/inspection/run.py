"""The whole inspection run: plan (Eq. 13), track it with the controller, certify what was executed."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import TrackingError
from ..loading import load_model_for
from ..pipe import Pipe
from ..robot import HRM
from ..robot_file import description_to_dict
from ..tracking import Tracker, TrackerOptions, TrackingRun, track
from ..motion.trajectory import Trajectory
from ..motion.verify import TrajectoryReport, verify_trajectory
from .paths import InspectionPath, inspection_path
from .planner import InspectionOptions, InspectionPlan, InspectionPlanner, start_result, unplanned

log = logging.getLogger(__name__)

#: Control steps above which tracking is announced (about 0.2 ms a step: about 2 s).
_TRACKING_STEPS_ANNOUNCED = 10_000


@dataclass(frozen=True)
class InspectionResult:
    """An inspection planned (Eq. 13) and executed by the tracker.

    Attributes:
        success: Plan verified, every waypoint reached within ``waypoint_tolerance_m``,
            certified clearance >= 0 over the whole executed motion, joint changes within bounds.
        pipe: Pipe name.
        path: The inspection path (waypoints, phases, cross-section).
        plan: The per-waypoint configurations and their checks.
        executed: Executed joint trajectory (phases ``approach``, ``inspect``, ``return``).
        planned_tip_path: Tip of each planned configuration [m], (N, 3).
        executed_tip_path: Tip at every control step [m], (M, 3).
        reference_tip_path: Reference tip at every control step [m], (M, 3).
        tracking_error_m: ``|tip - reference|`` at every control step [m], (M,).
        waypoint_error_m: Executed tip error at each waypoint's sample [m], (N,).
        waypoint_samples: Index of the executed sample at which each waypoint is due, (N,).
        waypoint_error_max_m, tracking_error_max_m, tracking_error_mean_m: Their summaries [m].
        min_clearance_m: Certified lower bound of the clearance over the whole executed motion [m]
            (:func:`~hrmopt.motion.verify.verify_trajectory`; every sample and everything between samples).
        step_clearance_min_m: Smallest per-step clearance estimate of the tracker [m] (its own
            conservative linearised bound, for information; success is judged by the certificate).
        joint_motion_rad: Executed joint travel sum |dtheta| [rad].
        plan_time_s: Wall time of the plan [s].
        control_step_median_s: Median wall time of one control step [s].
        control_step_p95_s: Its 95th percentile [s].
        controller: ``"qp"`` or ``"pinv"``.
        error: Why it failed (``""`` on success).
        link_margin_m: Hardware margins per link the executed motion's certificate subtracted [m]
            (``hardware_margin=True``; ``()``: none).
    """

    success: bool
    pipe: str
    path: InspectionPath
    plan: InspectionPlan
    executed: Trajectory
    planned_tip_path: np.ndarray
    executed_tip_path: np.ndarray
    reference_tip_path: np.ndarray
    tracking_error_m: np.ndarray
    waypoint_error_m: np.ndarray
    waypoint_samples: np.ndarray
    waypoint_error_max_m: float
    tracking_error_max_m: float
    tracking_error_mean_m: float
    min_clearance_m: float
    step_clearance_min_m: float
    joint_motion_rad: float
    plan_time_s: float
    control_step_median_s: float
    control_step_p95_s: float
    controller: str
    error: str = ""
    link_margin_m: tuple[float, ...] = ()

    @property
    def waypoints(self) -> np.ndarray:
        """The waypoints [m], (N, 3)."""
        return self.path.points

    @property
    def planned(self) -> np.ndarray:
        """Planned configuration per waypoint, (N, nq)."""
        return self.plan.q

    def summary(self) -> dict[str, Any]:
        """The headline numbers (JSON-ready)."""
        return {
            "pipe": self.pipe, "path": self.path.name, "s_m": self.path.s_m, "controller": self.controller,
            "success": self.success, "error": self.error, "n_waypoints": self.path.n_waypoints,
            "waypoint_error_max_m": self.waypoint_error_max_m, "tracking_error_max_m": self.tracking_error_max_m,
            "tracking_error_mean_m": self.tracking_error_mean_m, "min_clearance_m": self.min_clearance_m,
            "step_clearance_min_m": self.step_clearance_min_m, "joint_motion_rad": self.joint_motion_rad,
            "max_joint_change_rad": float(np.max(self.plan.joint_change_rad, initial=0.0)),
            "plan_time_s": self.plan_time_s, "control_step_median_s": self.control_step_median_s,
            "control_step_p95_s": self.control_step_p95_s,
            "duration_s": self.executed.duration_s, "plan_status": self.plan.status,
            "hardware_margin": {"applied": bool(self.link_margin_m), "link_margin_m": list(self.link_margin_m),
                                "max_m": max(self.link_margin_m, default=0.0)},
        }

    def to_dict(self) -> dict[str, Any]:
        """Summary, waypoints, plan and executed trajectory (JSON objects as in docs/api.md)."""
        return {
            **self.summary(),
            "waypoints": self.path.points.tolist(), "waypoint_phase": list(self.path.phase),
            "waypoint_error_m": self.waypoint_error_m.tolist(),
            "planned": self.plan.to_dict(), "trajectory": self.executed.to_dict(),
        }

    def to_json(self, path: str | Path | None = None) -> str:
        """JSON text of :meth:`to_dict`; also written to ``path`` if given."""
        text = json.dumps(self.to_dict())
        if path is not None:
            Path(path).write_text(text)
        return text


def inspect_path(
    robot: HRM,
    pipe: Pipe,
    path: str | Sequence[Sequence[float]] | InspectionPath = "circle",
    s: float = 0.65,
    *,
    controller: str = "qp",
    q_start: np.ndarray | None = None,
    planning: InspectionOptions | None = None,
    tracking: TrackerOptions | None = None,
    speed_m_s: float = 0.02,
    waypoint_tolerance_m: float = 1e-4,
    hardware_margin: bool = False,
    **path_options: Any,
) -> InspectionResult:
    """Plan (Eq. 13) and execute an inspection path, starting from the insertion configuration.

    Args:
        robot, pipe: The robot and the pipe.
        path: ``"circle"``, ``"triangle"``, a polyline of world points, or an :class:`InspectionPath`.
        s: Arc length of the cross-section of the circle/triangle [m].
        controller: ``"qp"`` (default) or ``"pinv"`` (Eq. 8).
        q_start: Start configuration (default: :func:`~hrmopt.inspection.start_configuration` for the
            path's start; if it has none, the result fails with ``error`` naming the violated constraint).
        planning: :class:`InspectionOptions` (default: sequential Eq. 13).
        tracking: :class:`TrackerOptions` (its ``controller`` is replaced by ``controller``;
            the rail is free iff the plan may move it).
        speed_m_s: Tip speed along the path [m/s].
        waypoint_tolerance_m: Executed tip error allowed at each waypoint [m].
        hardware_margin: Certify the executed motion less the loaded arm's per-link margins (gravity
            compensation's residual over the motion, :mod:`hrmopt.loading`); the plan itself is not
            tightened (its NLP keeps the plain radii).
        path_options: Passed to :func:`inspection_path` (``radius_m``, ``side_m``, ``spacing_m`` ...).

    Returns:
        An :class:`InspectionResult`; ``success=False`` with ``error`` set when the plan or the
        tracker failed (the executed trajectory then ends where execution stopped).
    """
    ipath = path if isinstance(path, InspectionPath) else inspection_path(pipe, path, s, **path_options)
    popts = planning if planning is not None else InspectionOptions()
    topts = tracking if tracking is not None else TrackerOptions()
    q0, start_error = _start(robot, pipe, ipath, q_start)
    planner = InspectionPlanner(robot, pipe, popts)
    topts = TrackerOptions(**{**topts.__dict__, "controller": controller, "rail_free": popts.rail_travel_m > 0,
                              "rail_bounds_m": planner.rail_bounds(q0)})  # the same rail range as the plan
    topts.validate()
    plan = unplanned(planner, ipath.points, q0, start_error) if start_error else planner.plan(ipath, q0)
    tracker = Tracker(robot, pipe, topts)
    _announce(robot, ipath, q0, speed_m_s, topts.dt_s)
    error = start_error or ("" if plan.success else f"plan: {plan.status}")
    n_ok = len(ipath.points) if plan.success else max(plan.failed_index, 0)
    try:
        run = track(tracker, q0, ipath.points[:n_ok], plan.q[:n_ok], speed_m_s)
    except TrackingError as exc:
        error = error or f"tracking: {exc}"
        # What was executed up to the failed step (the result ends where execution stopped).
        run = exc.partial if exc.partial is not None else track(tracker, q0, ipath.points[:0], plan.q[:0], speed_m_s)
    return _assemble(robot, pipe, ipath, plan, run, tracker, error, waypoint_tolerance_m, hardware_margin)


def _start(robot: HRM, pipe: Pipe, ipath: InspectionPath, q_start: np.ndarray | None) -> tuple[np.ndarray, str]:
    """The start configuration, and why there is none ("" if there is): then nothing is planned or executed."""
    if q_start is not None:
        return robot.check_configuration(q_start), ""
    start = start_result(robot, pipe, ipath.start)
    q0 = np.clip(start.q, robot.q_lower, robot.q_upper) if np.all(np.isfinite(start.q)) else robot.q_straight()
    if start.success:
        return q0, ""
    return q0, f"start: no insertion configuration reaches the path's start ({start.failure_reason()})"


def _announce(robot: HRM, ipath: InspectionPath, q0: np.ndarray, speed_m_s: float, dt_s: float) -> None:
    """Log the tracking's size when it is long enough to be noticed."""
    tip_path_m = np.vstack([robot.tip_position(q0), ipath.points])
    n_steps = float(np.linalg.norm(np.diff(tip_path_m, axis=0), axis=1).sum()) / speed_m_s / dt_s
    if n_steps > _TRACKING_STEPS_ANNOUNCED:
        log.info("tracking: %d waypoints, about %d control steps", len(ipath.points), n_steps)


def _assemble(robot: HRM, pipe: Pipe, ipath: InspectionPath, plan: InspectionPlan, run: TrackingRun,
              tracker: Tracker, error: str, tol: float, hardware_margin: bool = False) -> InspectionResult:
    phases = tuple(_segment_phase(ipath.phase, int(k)) for k in run.segment) if ipath.n_waypoints else (
        ("inspect",) * len(run.t_s))
    executed = Trajectory(run.t_s, run.q, phases, {"controller": run.controller, "dt_s": tracker.options.dt_s,
                                                   "kind": "inspection", "pipe": pipe.to_dict(),
                                                   "robot": description_to_dict(robot.description)})
    margins = None
    if hardware_margin:
        load = load_model_for(robot)
        margins = load.link_margins_m(load.trajectory_residual_rad(executed.q, "gravity"))
    report = verify_trajectory(tracker.proximity.checker, executed, link_margin_m=margins)
    wp_err = run.error_m[run.waypoint_samples] if len(run.waypoint_samples) else np.empty(0)
    complete = len(run.waypoint_samples) == ipath.n_waypoints
    ok = (not error and complete and plan.success and bool(np.all(wp_err <= tol))
          and report.collision_free and report.within_limits)
    if not error and not ok:
        error = _execution_failure(report, wp_err, tol, complete, ipath.n_waypoints, len(run.waypoint_samples))
    return InspectionResult(
        success=ok, pipe=pipe.name, path=ipath, plan=plan, executed=executed,
        planned_tip_path=np.array([robot.tip_position(q) for q in plan.q]),
        executed_tip_path=run.tip_m, reference_tip_path=run.reference_m, tracking_error_m=run.error_m,
        waypoint_error_m=wp_err, waypoint_samples=run.waypoint_samples, waypoint_error_max_m=float(np.max(wp_err, initial=0.0)),
        tracking_error_max_m=float(np.max(run.error_m)), tracking_error_mean_m=float(np.mean(run.error_m)),
        min_clearance_m=float(report.min_clearance_m),
        step_clearance_min_m=float(np.min(run.clearance_m)),
        joint_motion_rad=float(np.abs(np.diff(run.q[:, 1:], axis=0)).sum()),
        plan_time_s=plan.plan_time_s,
        control_step_median_s=float(np.median(run.step_time_s)) if len(run.step_time_s) else 0.0,
        control_step_p95_s=float(np.percentile(run.step_time_s, 95)) if len(run.step_time_s) else 0.0,
        controller=run.controller, error=error,
        link_margin_m=() if margins is None else tuple(float(x) for x in margins),
    )


def _execution_failure(report: TrajectoryReport, wp_err: np.ndarray, tol: float, complete: bool,
                       n_waypoints: int, n_reached: int) -> str:
    """The first failed execution check, with its value."""
    if not complete:
        return f"execution stopped after {n_reached} of {n_waypoints} waypoints"
    if not report.collision_free:
        return (f"certified clearance {report.min_clearance_m * 1e3:.3f} mm < 0 (link {report.min_clearance_link} "
                f"at t = {report.min_clearance_time_s:.3f} s)")
    if not report.within_limits:
        return "executed configuration outside the joint or rail limits"
    k = int(np.argmax(wp_err))
    return f"waypoint {k} error {wp_err[k] * 1e3:.4f} mm > tolerance {tol * 1e3:.4f} mm"


def _segment_phase(phase: tuple[str, ...], k: int) -> str:
    """Phase of the samples moving towards waypoint ``k``: "inspect" only between two path waypoints."""
    if k == 0 or phase[k - 1] == phase[k]:
        return phase[k]
    return phase[k - 1] if phase[k] == "inspect" else phase[k]
