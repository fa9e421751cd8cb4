"""Initial guesses of the configuration NLP: the chain laid along the centerline (or a helix around it).

A good initial guess cuts Ipopt's iterations more than any solver option. The
chain is placed joint by joint with Pinocchio's forward kinematics (the single
model source): each revolute joint turns its next link towards a point of the
guide curve one link length further on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache

import casadi as ca
import numpy as np

from ..codegen import BufferedLater
from ..kinematics import CasadiKinematics

from ..pipe import Pipe
from ..robot import HRM

#: Damped least-squares steps pulling the tip onto the target.
PULL_STEPS = 6
#: Tip error below which no further step is taken [m].
PULL_TOLERANCE_M = 1e-4

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def guide_curve(pipe: Pipe, s_target: float, rail_m: float, arm_m: float, link_m: float, helix_radius_m: float,
                helix_phase_rad: float | None) -> Callable[[float], np.ndarray]:
    """The curve the chain is laid along: the centerline up to the target's arc length, or a helix around it.

    When the arm is longer than the centerline it must cover (shallow targets), or
    when ``helix_phase_rad`` is given, a helix of radius ``helix_radius_m`` absorbs the
    excess length. Returns ``sigma -> point`` with ``sigma`` the chain length from joint 1 [m].
    """
    axial = min(1.0, max(s_target - rail_m, 1e-3) / arm_m)  # centerline advance per unit chain length
    wind = 0.0
    if axial < 0.999 or helix_phase_rad is not None:
        axial = min(axial, 0.95)
        wind = math.sqrt(1.0 - axial**2) / helix_radius_m
    phase = helix_phase_rad or 0.0

    def guide(sigma: float) -> np.ndarray:
        s = rail_m + axial * sigma
        if wind == 0.0:
            return pipe.point(min(s, s_target))
        f = pipe.frame(s)
        ang = phase + wind * sigma
        return pipe.point(s) + min(1.0, sigma / link_m) * helix_radius_m * (math.cos(ang) * f[:, 1] + math.sin(ang) * f[:, 2])

    return guide


class ChainLayer:
    """The chain laid towards its aim points and pulled onto the target, as one CasADi function.

    ``(rail, aims (3 x n), target) -> q``: joint ``i`` rotates its child link's vector ``d`` (the
    next joint's placement) about its axis ``a``; the angle that turns ``d`` towards the aim ``v``
    (in the joint's frame) is ``atan2((a x d) . v, (d - (d . a) a) . v)``, clamped to the joint's
    limits; joints are placed base to tip with the forward kinematics of the Pinocchio model.
    Then :data:`PULL_STEPS` damped least-squares steps move the tip onto the target (joints only;
    a step is skipped once the tip is within :data:`PULL_TOLERANCE_M`). Called through a buffer
    (:class:`hrmopt.codegen.BufferedLater`), compiled in the background after a few calls.
    """

    def __init__(self, robot: HRM, codegen: bool = True) -> None:
        model, n, nq = robot.model, robot.n_joints, robot.nq
        kin = CasadiKinematics(model)
        rail, aims, target = ca.SX.sym("rail"), ca.SX.sym("aims", 3, n), ca.SX.sym("target", 3)
        lower, upper = robot.q_lower, robot.q_upper
        q: list[ca.SX] = [rail] + [ca.SX(0.0)] * n
        children = robot.joint_ids[1:] + [None]
        for i, (jid, child) in enumerate(zip(robot.joint_ids, children)):
            R, t = kin.joint_placements(ca.vertcat(*q))[jid]
            axis = _AXES[model.joints[jid].shortname()[-1]]
            d = (model.jointPlacements[child].translation if child is not None
                 else model.frames[robot.tip_frame_id].placement.translation)
            v = ca.mtimes(R.T, aims[:, i] - t)
            th = ca.atan2(ca.dot(ca.DM(np.cross(axis, d)), v), ca.dot(ca.DM(d - (d @ axis) * axis), v))
            q[i + 1] = ca.fmin(ca.fmax(th, lower[i + 1]), upper[i + 1])
        qs = ca.SX.sym("q", nq)
        tip = kin.frame_placement(qs, robot.tip_frame_id)[1]
        tip_and_jacobian = ca.Function("tip_and_jacobian", [qs], [tip, ca.jacobian(tip, qs)[:, 1:]])
        qv = ca.vertcat(*q)
        for _ in range(PULL_STEPS):
            p_tip, J = tip_and_jacobian(qv)
            err = target - p_tip
            dq = ca.mtimes(J.T, ca.solve(ca.mtimes(J, J.T) + 1e-4 * ca.SX.eye(3), err))
            dq = ca.if_else(ca.norm_2(err) < PULL_TOLERANCE_M, ca.SX.zeros(n), dq)
            qv = ca.vertcat(qv[0], ca.fmin(ca.fmax(qv[1:] + dq, lower[1:]), upper[1:]))
        self.function = BufferedLater(ca.Function(f"lay_chain_{n}", [rail, aims, target], [qv], {"cse": True}),
                                      5 if codegen else None)

    def __call__(self, rail_m: float, aims: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The configuration for the rail position, aim points (n, 3) [m] and target (3,) [m]."""
        (q,) = self.function(np.array([rail_m]), np.asarray(aims, dtype=float).ravel(), target)  # (n, 3) row-major = 3 x n column-major
        return q.copy()


@lru_cache(maxsize=32)
def chain_layer(robot: HRM, codegen: bool) -> ChainLayer:
    """The :class:`ChainLayer` of ``robot``, built once (shared by its planners)."""
    return ChainLayer(robot, codegen)


def initial_guess(robot: HRM, pipe: Pipe, target: np.ndarray, rail_lower_m: float, d_safe: float,
                  helix_phase_rad: float | None = None, *, s_target: float | None = None,
                  layer: ChainLayer | None = None) -> np.ndarray:
    """Chain laid along the guide curve up to the target's arc length, then pulled onto the target.

    The rail is placed so that the straight arm would end at the target's arc length
    (clamped to ``[rail_lower_m, rail upper limit]``); the last two links blend their
    aims into the target; a few damped least-squares steps then move the tip onto it
    (:class:`ChainLayer`, by default the robot's cached one; pass ``s_target`` if the target's
    arc length is known).
    """
    if s_target is None:
        s_target, _ = pipe.project(target)
    n, arm = robot.n_joints, robot.arm_length_m
    rail = float(np.clip(s_target - arm, rail_lower_m, robot.q_upper[0]))
    guide = guide_curve(pipe, s_target, rail, arm, float(robot.link_lengths_m[0]), 0.5 * (pipe.radius_m - d_safe),
                        helix_phase_rad)
    aims = np.empty((n, 3))
    for i, sigma in enumerate(np.cumsum(robot.link_lengths_m)):  # chain length to the end of link i+1
        aim = guide(float(sigma))
        if i >= n - 2:
            w = (i - (n - 3)) / 2.0
            aim = (1 - w) * aim + w * target
        aims[i] = aim
    return (layer if layer is not None else chain_layer(robot, codegen=True))(rail, aims, target)
