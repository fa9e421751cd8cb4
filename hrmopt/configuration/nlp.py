"""The configuration NLP of Eq. 12 (and Eq. 13): variables, parameters, named constraint blocks, checked points.

Decision variables ``x = [q, t, u, s]`` (:class:`Layout`):

* ``q = [rail, theta_1..theta_n]`` the configuration (the rail is free, so shallow
  targets need fewer inserted loop-bodies);
* ``t_i >= |theta_i|`` and ``u_i >= |theta_i - theta_prev_i|``: slacks that make the
  paper's non-smooth objective ``sum |theta_i| (+ sum |theta_i - theta_prev_i|)``
  smooth -- only with ``objective="paper"``;
* ``s_k``: one centerline arc length per link end, so that the paper's
  ``D_pipe = min_s ||p - c(s)||`` (Eq. 11) becomes the smooth exact constraint
  ``||p_k(q) - c(s_k)||^2 <= rho_k^2``.

Parameters ``p = [target, q_prev, axis, w_change]``. Constraint blocks
(:class:`~hrmopt.configuration.blocks.ConstraintBlock`): ``tip`` (Eq. 12's pose
equality), ``tube`` (Eq. 12's ``D_pipe <= R - D_safe`` and our link points),
``abs_theta`` (slacks), and for Eq. 13 ``joint_change``, ``tip_axis`` and
``abs_change``. The plain Eq. 12 problem (``lean``) has the first three only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..codegen import BufferedLater
from ..errors import InputError
from ..kinematics import CasadiKinematics
from ..pipe import Pipe
from ..robot import HRM
from .blocks import BlockStack, ConstraintBlock
from .options import PlannerOptions

_INF = np.inf


@dataclass(frozen=True)
class Layout:
    """Index ranges of the decision vector ``x = [q, t, u, s]``."""

    nq: int
    n_abs: int
    n_change: int
    n_s: int

    @property
    def q(self) -> slice:
        return slice(0, self.nq)

    @property
    def t(self) -> slice:
        return slice(self.nq, self.nq + self.n_abs)

    @property
    def u(self) -> slice:
        a = self.nq + self.n_abs
        return slice(a, a + self.n_change)

    @property
    def s(self) -> slice:
        a = self.nq + self.n_abs + self.n_change
        return slice(a, a + self.n_s)

    @property
    def size(self) -> int:
        return self.nq + self.n_abs + self.n_change + self.n_s


def point_fractions(options: PlannerOptions) -> list[float]:
    """Fractions along each link of the checked interior points (none in ``"joints"`` mode)."""
    if options.constraint == "joints":
        return []
    k = options.points_per_link
    return [j / (k + 1) for j in range(1, k + 1)]


def link_rho_m(robot: HRM, pipe: Pipe, options: PlannerOptions) -> float:
    """Admissible distance of interior link points from the centerline [m].

    ``R - link_radius - wall_tolerance - min_clearance - sag``: a chord of length ``h``
    between two admissible points across a bend circle of radius ``a = R_bend - rho``
    dips by ``a - sqrt(a^2 - h^2/4)``, so every capsule keeps its clearance.
    """
    rho = pipe.radius_m - robot.link_radius_m - options.min_clearance_m - pipe.wall_tolerance_m
    h = float(np.max(robot.link_lengths_m)) / (options.points_per_link + 1)  # the longest link sags most
    a = pipe.min_bend_radius_m - rho
    if not math.isfinite(a):
        return rho
    if a <= h / 2:
        raise InputError("points_per_link", options.points_per_link, "more points: the bends are too tight")
    return rho - (a - math.sqrt(a * a - h * h / 4))


def sweep_points(n_joints: int, backbone: list[tuple[ca.SX, ca.SX]]) -> list[tuple[ca.SX, ca.SX]]:
    """Points (and arc-length estimates) on the region the crawl sweeps around each corner.

    While the rail advances, a pair of links (one loop-body, length S = 2a)
    slides along the backbone P_1..P_(n+1) (extended along -x behind P_1)
    and cuts the corner at each joint P_k. The chords between backbone points
    S apart envelope the quadratic Bezier curve with control points
    P_(k-2), P_k, P_(k+2); its points at t = 1/4, 1/2, 3/4 are constrained.
    With unequal links the control points stay two links away on each side
    (P_0 and P_(-1) lie one and two links' worth behind P_1 on the rail axis).
    ``backbone[k + 1]`` is ``(P_k, s_k)`` for k = -1 .. n+1.
    """
    pts = []
    for k in range(1, n_joints):
        (p0, s0), (p1, s1), (p2, s2) = backbone[k - 1], backbone[k + 1], backbone[k + 3]
        for t in (0.25, 0.5, 0.75):
            w = ((1 - t) ** 2, 2 * t * (1 - t), t**2)
            pts.append((w[0] * p0 + w[1] * p1 + w[2] * p2, w[0] * s0 + w[1] * s1 + w[2] * s2))
    return pts


class ConfigurationNLP:
    """The NLP of one robot, pipe and options, built once (the target is a parameter).

    Public pieces other planners reuse (the inspection NLP of Eq. 13 constrains the same points):
    :attr:`point_fn` (``q -> (3, m)`` checked points, link ends first), :attr:`point_radii_m`
    (their admissible centerline distances, (m,)), :attr:`is_sweep` (which are crawl-sweep points),
    :attr:`tip_fn` (``q -> (tip, tip x axis)``), and the two block stacks :attr:`lean` / :attr:`full`.
    """

    def __init__(self, robot: HRM, pipe: Pipe, options: PlannerOptions) -> None:
        self.robot, self.pipe, self.options = robot, pipe, options
        n, nq = robot.n_joints, robot.nq
        paper = options.objective == "paper"
        self.layout = lay = Layout(nq, n if paper else 0, n if paper else 0, n)
        self.x = x = ca.SX.sym("x", lay.size)
        q, s = x[lay.q], x[lay.s]
        target, q_prev, axis = ca.SX.sym("target", 3), ca.SX.sym("q_prev", nq), ca.SX.sym("axis", 3)
        w_change = ca.SX.sym("w_change")
        self.p = ca.vertcat(target, q_prev, axis, w_change)

        kin = CasadiKinematics(robot.model)
        R_tip, p_tip = kin.frame_placement(q, robot.tip_frame_id)
        points, rhos, kinds = self._checked_points(kin.joint_placements(q), p_tip, q, s)
        self.point_radii_m = np.array(rhos)
        self.is_sweep = np.array([k == "sweep" for k in kinds])
        n_link = len(point_fractions(options))
        # 0-based link of each checked point: ends (link k's far end), then k's interior points; sweep: -1.
        self.point_link = np.r_[np.arange(n), np.repeat(np.arange(n), n_link), -np.ones(self.is_sweep.sum(), int)]
        assert len(self.point_link) == len(rhos)
        self.point_fn = ca.Function("checked_points", [q], [ca.horzcat(*[pt for pt, _ in points])], ["q"], ["p"])
        self.tip_fn = ca.Function("tip", [q], [p_tip, R_tip[:, 0]], ["q"], ["p", "axis"])
        # x0's arc lengths: the closest centerline arc length of each link end (Pipe.casadi_closest)
        end_s, _ = pipe.casadi_closest(ca.horzcat(*[pt for pt, _ in points[:n]]))
        self.end_arc_lengths = BufferedLater(ca.Function("end_arc_lengths", [q], [end_s.T]),
                                              5 if options.sqp_codegen else None)

        theta, dtheta = q[1:], q[1:] - q_prev[1:]
        tube = ca.vertcat(*[ca.sumsqr(pt - pipe.casadi_point(sk)) for pt, sk in points])
        blocks = [ConstraintBlock("tip", p_tip - target, np.zeros(3), np.zeros(3)),
                  ConstraintBlock("tube", tube, np.full(len(points), -_INF), self.point_radii_m**2)]
        eq13 = [ConstraintBlock("joint_change", dtheta, np.full(n, -_INF), np.full(n, _INF)),
                ConstraintBlock("tip_axis", ca.dot(R_tip[:, 0], axis), np.array([-_INF]), np.array([_INF]))]
        if paper:
            t, u = x[lay.t], x[lay.u]
            blocks.append(ConstraintBlock("abs_theta", ca.vertcat(t - theta, t + theta), np.zeros(2 * n),
                                          np.full(2 * n, _INF)))
            eq13.append(ConstraintBlock("abs_change", ca.vertcat(u - dtheta, u + dtheta), np.zeros(2 * n),
                                        np.full(2 * n, _INF)))
            self.f = ca.sum1(t) + w_change * ca.sum1(u) + options.regularization * ca.sumsqr(theta)
        else:
            self.f = ca.sumsqr(theta) + w_change * ca.sumsqr(dtheta)
        self.lean = BlockStack(blocks)  # Eq. 12: tip first (the SQP's equalities)
        self.full = BlockStack(blocks + eq13)  # Eq. 13 and the camera axis
        self.f_fn = ca.Function("objective", [x, self.p], [self.f])
        self.lbx0, self.ubx0 = self._variable_bounds()

    def _checked_points(self, oMi: list[tuple[ca.SX, ca.SX]], p_tip: ca.SX, q: ca.SX, s: ca.SX
                        ) -> tuple[list[tuple[ca.SX, ca.SX]], list[float], list[str]]:
        """Link ends (Eq. 12, ``R - D_safe``), interior link points and crawl-sweep points, with radii."""
        robot, pipe, opts = self.robot, self.pipe, self.options
        n = robot.n_joints
        # Behind P_1 the backbone mirrors the first loop-body (a_1, a_1 + a_2) along -x.
        back1, back2 = float(robot.link_lengths_m[0]), float(robot.link_lengths_m[0] + robot.link_lengths_m[1])
        ends = [oMi[j][1] for j in robot.joint_ids[1:]] + [p_tip]
        p1 = oMi[robot.joint_ids[0]][1]
        # One arc-length variable per link end; derived points (inside links, on the crawl
        # sweep) use the same blend of their control points' arc lengths:
        # ||p - c(s_blend)|| >= min_s ||p - c(s)||, so their constraints stay safe.
        backbone = [(p1 - ca.DM([back2, 0, 0]), q[0] - back2), (p1 - ca.DM([back1, 0, 0]), q[0] - back1),
                    (p1, q[0])] + [(e, s[k]) for k, e in enumerate(ends)]
        points = [(e, s[k]) for k, e in enumerate(ends)]
        rho_end = pipe.radius_m - opts.d_safe
        rhos, kinds = [rho_end] * n, ["end"] * n
        fractions = point_fractions(opts)
        if fractions:
            rho_link = link_rho_m(robot, pipe, opts)
            rhos = [min(rho_end, rho_link)] * n
            for k in range(n):
                (pa, sa), (pb, sb) = backbone[k + 2], backbone[k + 3]
                for frac in fractions:
                    points.append(((1 - frac) * pa + frac * pb, (1 - frac) * sa + frac * sb))
                    rhos.append(rho_link)
                    kinds.append("link")
            if opts.sweep_clearance:
                for pt in sweep_points(n, backbone):
                    points.append(pt)
                    rhos.append(rho_link - opts.sweep_margin_m)
                    kinds.append("sweep")
        return points, rhos, kinds

    def _variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Constant bounds of ``x``; per-solve rail bounds replace ``x[0]``'s."""
        robot, pipe, lay = self.robot, self.pipe, self.layout
        big = 1e3
        lbx, ubx = np.full(lay.size, -big), np.full(lay.size, big)
        lbx[lay.q], ubx[lay.q] = robot.q_lower, robot.q_upper
        # The SCA's straight start must fit on the rail (rounding: an arm exactly as long as the rail fits).
        lbx[0] = min(robot.q_lower[0] + robot.arm_length_m, robot.q_upper[0])
        lbx[lay.t], ubx[lay.t] = 0.0, math.pi
        lbx[lay.u], ubx[lay.u] = 0.0, 2 * math.pi
        lbx[lay.s] = robot.q_lower[0] - robot.arm_length_m
        ubx[lay.s] = pipe.length_m + robot.arm_length_m
        return lbx, ubx

    def radii_m(self, extra_sweep_margin_m: float = 0.0, link_margin_m: np.ndarray | None = None) -> np.ndarray:
        """Admissible centerline distance of every checked point for one solve [m].

        ``link_margin_m`` (n,): each link's points keep that much more from the wall; sweep points
        (passed by every link during the crawl) the largest margin. Never below 0.
        """
        radii = self.point_radii_m - np.where(self.is_sweep, extra_sweep_margin_m, 0.0)
        if link_margin_m is not None:
            margin = np.asarray(link_margin_m, dtype=float)
            radii = radii - np.where(self.point_link >= 0, margin[self.point_link], margin.max())
        return np.maximum(radii, 0.0)

    def x0(self, q0: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        """Initial ``x`` from a configuration: slacks just above their bounds, ``s`` by projection."""
        lay = self.layout
        x0 = np.zeros(lay.size)
        x0[lay.q] = q0
        x0[lay.t] = np.abs(q0[1:]) + 1e-3 if lay.n_abs else []
        x0[lay.u] = np.abs(q0[1:] - q_prev[1:]) + 1e-3 if lay.n_change else []
        x0[lay.s] = self.end_arc_lengths(q0)[0]
        return x0
