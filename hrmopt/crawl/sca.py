"""Insertion and exit with the snake-inspired crawling algorithm (SCA, paper Sec. 3.1.1 and 3.3).

The HRM starts straight and retracted, joint 1 one arm length behind its final
rail position, so the whole arm lies on the rail axis in front of the pipe.
The rail then advances by the arm length; the head enters first and every
joint follows the *backbone* of the final configuration (the polyline through
its link ends, extended backwards along the rail axis, :class:`Backbone`).

``mode="paper"``: the paper's discrete scheme. After the rail has advanced by
k loop-bodies (S = 2a each), the tip-side 2k joints hold the first 2k joint
angles of the final configuration, shifted from the head towards the base,
and all other joints are 0: ``q_k = [rail_f - (n/2 - k) S, 0, .., 0, theta_1 .. theta_2k]``.
This puts every joint exactly on the backbone at whole steps; in between the
joint angles are interpolated linearly, which leaves the head's path.

``mode="continuous"`` (default): at every rail increment (knot) the chain is
fitted to the backbone by a few Gauss-Newton steps, all knots at once
(:mod:`hrmopt.crawl.chain_fit`), each started from the paper's configuration at the
same rail position: joint j (and the tip) is pulled to the backbone point one
link length behind the next, the tip to the point the rail has advanced it
to. At whole steps this gives the paper's configurations exactly; in between
the joints stay within ``max_path_deviation_m`` of the head's path (reported).

The exit (:func:`crawl_out`) is the insertion towards the current
configuration, played backwards: no re-optimisation.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from .backbone import Backbone
from .chain_fit import fitter_for
from ..clearance import checker_for
from ..errors import InputError
from ..loading import load_model_for
from ..pipe import Pipe
from ..robot import HRM
from ..robot_file import description_to_dict
from ..motion.timing import trapezoid_profile
from ..motion.trajectory import Trajectory
from ..motion.verify import MAX_JOINT_STEP_RAD, MAX_RAIL_STEP_M, TrajectoryReport, verify_trajectory

log = logging.getLogger(__name__)

CrawlMode = Literal["auto", "continuous", "paper"]


@dataclass(frozen=True)
class CrawlOptions:
    """Options of :func:`crawl_in` and :func:`crawl_out`.

    Attributes:
        mode: ``"continuous"`` (follow-the-leader fit), ``"paper"`` (discrete shift) or
            ``"auto"`` (continuous, and the paper's scheme if that does not verify).
        dt_s: Sample period of the trajectory [s].
        rail_speed_m_s: Rail cruise speed [m/s] (None: the robot's limit).
        rail_accel_m_s2: Rail acceleration [m/s^2] (None: the robot's limit).
        joint_speed_rad_s: Joint speed limit [rad/s] (None: the robot's limit).
        start_rail_m: Rail position of the straight retracted start/end [m]
            (None: final rail minus the arm length). Farther back adds a straight approach.
        knot_spacing_m: Rail travel between chain fits in continuous mode [m].
        verify: Verify the trajectory (Coal clearance, limits, deviation) and attach the report.
        hardware_margin: Judge the trajectory with the loaded arm's per-link margins (gravity
            compensation's residual over the whole motion, :mod:`hrmopt.loading`): the report's
            clearance is then what holds on the hardware.
    """

    mode: CrawlMode = "auto"
    dt_s: float = 0.01
    rail_speed_m_s: float | None = None
    rail_accel_m_s2: float | None = None
    joint_speed_rad_s: float | None = None
    start_rail_m: float | None = None
    knot_spacing_m: float = 0.01
    verify: bool = True
    hardware_margin: bool = False

    def validate(self) -> None:
        """Raise :class:`InputError` on out-of-range options."""
        if self.mode not in ("auto", "continuous", "paper"):
            raise InputError("mode", self.mode, "'auto', 'continuous' or 'paper'")
        if not (math.isfinite(self.dt_s) and 1e-4 <= self.dt_s <= 1.0):
            raise InputError("dt_s", self.dt_s, "a sample period in [1e-4, 1] s")
        if not (math.isfinite(self.knot_spacing_m) and 1e-4 <= self.knot_spacing_m <= 0.05):
            raise InputError("knot_spacing_m", self.knot_spacing_m, "a rail step in [1e-4, 0.05] m")
        for name in ("rail_speed_m_s", "rail_accel_m_s2", "joint_speed_rad_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(name, v, "None or a finite number > 0")


@dataclass(frozen=True)
class CrawlResult:
    """An insertion or exit: the trajectory, its verification and timings.

    Attributes:
        trajectory: The time-parameterised motion.
        report: Verification of the trajectory (None if ``verify=False``).
        backbone: The head path followed (the backbone of the inner configuration).
        planning_time_s: Time to build the motion [s].
        verification_time_s: Time spent verifying it [s].
        link_margin_m: The hardware margins the report subtracted, per link [m] (``()``: none).
    """

    trajectory: Trajectory
    report: TrajectoryReport | None
    backbone: Backbone
    planning_time_s: float
    verification_time_s: float
    link_margin_m: tuple[float, ...] = ()

    @property
    def success(self) -> bool:
        """Verified collision-free and within limits."""
        return self.report is not None and self.report.collision_free and self.report.within_limits

    def failure_reason(self) -> str:
        """Why the crawl is not a verified motion, in words with units (``""`` on success)."""
        report = self.report
        if report is None:
            return "not verified (verify=False)"
        reasons = []
        if not report.collision_free:
            reasons.append(f"certified clearance {report.min_clearance_m * 1e3:.2f} mm < 0 at link "
                           f"{report.min_clearance_link}, t = {report.min_clearance_time_s:.2f} s")
        if not report.within_limits:
            reasons.append("a sample leaves the joint or rail limits")
        return "; ".join(reasons)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (:meth:`Trajectory.to_dict` plus the report and timings)."""
        d: dict[str, object] = dict(self.trajectory.to_dict())
        d["report"] = None if self.report is None else self.report.to_dict()
        d["failure_reason"] = self.failure_reason()
        d["planning_time_s"] = self.planning_time_s
        d["verification_time_s"] = self.verification_time_s
        d["hardware_margin"] = {"applied": bool(self.link_margin_m), "link_margin_m": list(self.link_margin_m),
                                "max_m": max(self.link_margin_m, default=0.0)}
        return d

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict())


def _paper_knots(robot: HRM, q_final: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's whole-step configurations q_0 .. q_(n/2) (rail travel, q).

    After k steps the tip-side 2k links are inside (the rail has advanced by their length) and
    hold the first 2k joint angles. With unequal links that is only near the backbone: the
    continuous mode fits the joints onto it.
    """
    n = robot.n_joints
    inside = np.r_[0.0, np.cumsum(robot.link_lengths_m[::-1])]  # length of the last j links
    rails, qs = [], []
    for k in range(n // 2 + 1):
        travel = float(inside[2 * k])
        q = robot.q_straight(q_final[0] - (robot.arm_length_m - travel))
        if k:
            q[1 + n - 2 * k:] = q_final[1:1 + 2 * k]
        rails.append(travel)
        qs.append(q)
    return np.array(rails), np.array(qs)


def _continuous_knots(robot: HRM, q_final: np.ndarray, backbone: Backbone,
                      spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Follow-the-leader fits at rail increments of about ``spacing_m``.

    Each fit starts from the paper's interpolated configuration at the same
    rail position (smooth in the rail travel, exact at whole steps), so the
    fitted motion stays on one branch; the fits are independent of each other
    and run all at once.
    """
    n = robot.n_joints
    arm = robot.arm_length_m
    steps = max(1, math.ceil(arm / spacing_m))
    per_body = max(1, round(steps / (n // 2)))  # every whole loop-body step is a knot (exact there)
    paper_travel, paper_q = _paper_knots(robot, q_final)
    travel = np.r_[0.0, np.concatenate([np.linspace(a, b, per_body + 1)[1:]
                                        for a, b in zip(paper_travel[:-1], paper_travel[1:])])]
    guesses = np.column_stack([np.interp(travel, paper_travel, paper_q[:, j]) for j in range(robot.nq)])
    sigma = backbone.chord_chains(travel, n + 1)[:, 1:]  # link ends P_2..P_(n+1), one link apart
    knots = fitter_for(robot).fit(guesses, backbone.at(sigma), sigma, anchor=guesses[:, 1:])
    knots[-1] = q_final
    return travel, knots


def _sample(robot: HRM, travel: np.ndarray, knots: np.ndarray, opts: CrawlOptions) -> tuple[np.ndarray, np.ndarray]:
    """Time-parameterise the rail-parameterised knots with a trapezoidal rail profile."""
    d = robot.description
    v_rail = opts.rail_speed_m_s or d.rail_velocity_limit_m_s
    a_rail = opts.rail_accel_m_s2 or d.rail_acceleration_limit_m_s2
    w_max = opts.joint_speed_rad_s or d.joint_velocity_limit_rad_s
    dtheta_dr = np.abs(np.diff(knots[:, 1:], axis=0)) / np.maximum(np.diff(travel), 1e-12)[:, None]
    slope = float(dtheta_dr.max()) if dtheta_dr.size else 0.0
    v = min(v_rail, w_max / slope) if slope > 0 else v_rail
    # Sample finely enough that every sample step stays inside the verification bounds.
    dt = opts.dt_s
    if slope > 0:
        dt = min(dt, 0.9 * MAX_JOINT_STEP_RAD / (slope * v))
    dt = min(dt, 0.9 * MAX_RAIL_STEP_M / v)
    t, x = trapezoid_profile(float(travel[-1]), v, a_rail, dt)
    q = np.column_stack([np.interp(x, travel, knots[:, j]) for j in range(knots.shape[1])])
    return t, q


def _insertion(robot: HRM, q_final: np.ndarray, opts: CrawlOptions) -> tuple[np.ndarray, np.ndarray, Backbone]:
    """Rail travel knots and configurations from the straight start to ``q_final``."""
    backbone = Backbone.of(robot, q_final)
    if opts.mode == "paper":
        travel, knots = _paper_knots(robot, q_final)
    else:
        travel, knots = _continuous_knots(robot, q_final, backbone, opts.knot_spacing_m)
    start = q_final[0] - robot.arm_length_m
    rail0 = start if opts.start_rail_m is None else float(opts.start_rail_m)
    if not math.isfinite(rail0) or rail0 > start + 1e-12:
        raise InputError("start_rail_m", opts.start_rail_m,
                         f"<= final rail - arm length = {start:.4f} m (the straight arm must start outside)")
    if rail0 < robot.q_lower[0] - 1e-12:
        raise InputError(
            "q_final[0] (rail)", float(q_final[0]),
            f">= {robot.q_lower[0] + robot.arm_length_m:.4f} m: the straight start at "
            f"{rail0:.4f} m lies beyond the rail limit {robot.q_lower[0]} m",
        )
    if rail0 < start - 1e-12:  # straight approach on the rail first
        travel = np.r_[0.0, travel + (start - rail0)]
        knots = np.vstack([robot.q_straight(rail0), knots])
    return travel, knots, backbone


def _checked_final(robot: HRM, pipe: Pipe, q: np.ndarray, name: str) -> np.ndarray:
    q = robot.check_configuration(q, name)
    if not robot.within_limits(q, tol=1e-9):
        raise InputError(name, q.tolist(), "a configuration within the joint and rail limits")
    return q


def crawl_in(robot: HRM, pipe: Pipe, q_final: np.ndarray, options: CrawlOptions | None = None) -> CrawlResult:
    """Insertion from the straight retracted configuration to ``q_final`` (SCA).

    Args:
        robot: The HRM.
        pipe: The pipe (for verification).
        q_final: Collision-free final configuration, e.g. from :func:`plan_configuration`.
        options: :class:`CrawlOptions` (default: continuous follow-the-leader, 10 ms samples).

    Returns:
        A :class:`CrawlResult` whose trajectory is labelled ``"insert"`` (and
        ``"approach"`` for a straight approach before it).

    Raises:
        InputError: malformed ``q_final`` or options, or a start the rail cannot reach.
    """
    return _crawl(robot, pipe, q_final, options or CrawlOptions(), "insertion")


def crawl_out(robot: HRM, pipe: Pipe, q_current: np.ndarray, options: CrawlOptions | None = None) -> CrawlResult:
    """Exit from ``q_current`` back to the straight retracted configuration (SCA reversed).

    Works from any collision-free configuration (the end of an insertion or of
    an inspection): the insertion towards ``q_current`` is played backwards,
    so every joint retraces the backbone of ``q_current``. The last sample is
    exactly ``[rail - arm length, 0, ..., 0]`` (or ``start_rail_m``).
    """
    return _crawl(robot, pipe, q_current, options or CrawlOptions(), "exit")


def _crawl(robot: HRM, pipe: Pipe, q_inner: np.ndarray, opts: CrawlOptions, kind: str) -> CrawlResult:
    """Insertion towards ``q_inner``, or (``kind="exit"``) the same motion played backwards."""
    opts.validate()
    if opts.mode == "auto":
        return _auto(robot, pipe, q_inner, opts, kind)
    q_inner = _checked_final(robot, pipe, q_inner, "q_final" if kind == "insertion" else "q_current")
    t0 = time.perf_counter()
    travel, knots, backbone = _insertion(robot, q_inner, opts)
    if kind == "exit":
        travel, knots = travel[-1] - travel[::-1], knots[::-1]
    t, q = _sample(robot, travel, knots, opts)
    if kind == "exit":
        phase = ("exit",) * len(t)
    else:
        # The rail only advances, so the straight approach is a prefix of the samples.
        n_approach = int(np.count_nonzero(q[:, 0] < q_inner[0] - robot.arm_length_m - 1e-12))
        phase = ("approach",) * n_approach + ("insert",) * (len(t) - n_approach)
    traj = Trajectory(t, q, phase, {"mode": opts.mode, "kind": kind, "pipe": pipe.to_dict(),
                                    "robot": description_to_dict(robot.description)})
    planning = time.perf_counter() - t0
    target = robot.tip_position(q_inner) if kind == "insertion" else None
    return _finish(robot, pipe, traj, backbone, target, opts, planning)


def _auto(robot: HRM, pipe: Pipe, q: np.ndarray, opts: CrawlOptions, kind: str) -> CrawlResult:
    """Continuous follow-the-leader; the paper's discrete shift if that does not verify."""
    first = _crawl(robot, pipe, q, replace(opts, mode="continuous"), kind)
    if first.success or not opts.verify:
        return first
    second = _crawl(robot, pipe, q, replace(opts, mode="paper"), kind)
    log.info("continuous crawl does not verify (min clearance %.4f m); paper's scheme: %.4f m",
             first.report.min_clearance_m if first.report else float("nan"),
             second.report.min_clearance_m if second.report else float("nan"))
    best = second if second.success or (second.report and first.report and
                                         second.report.min_clearance_m > first.report.min_clearance_m) else first
    return replace(best, planning_time_s=first.planning_time_s + second.planning_time_s,
                   verification_time_s=first.verification_time_s + second.verification_time_s)


def _finish(robot: HRM, pipe: Pipe, traj: Trajectory, backbone: Backbone, target: np.ndarray | None,
            opts: CrawlOptions, planning_s: float) -> CrawlResult:
    report, margins = None, None
    t0 = time.perf_counter()
    if opts.hardware_margin:
        load = load_model_for(robot)
        margins = load.link_margins_m(load.trajectory_residual_rad(traj.q, "gravity"))
    if opts.verify:
        report = verify_trajectory(checker_for(robot, pipe), traj, backbone, target, margins)
        log.info("%s: min clearance %.4f m, max deviation %.2e m, %.2f s", traj.meta.get("kind"),
                 report.min_clearance_m, report.max_path_deviation_m, report.duration_s)
    return CrawlResult(traj, report, backbone, planning_s, time.perf_counter() - t0,
                       () if margins is None else tuple(float(x) for x in margins))
