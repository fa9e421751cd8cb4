"""Verification of sampled trajectories: a clearance certificate, limits, path deviation, speeds.

Every trajectory hrmopt produces is checked here before it is returned. Clearance
comes from the certificate (:mod:`hrmopt.certificate`): every sample is checked
and the motion between consecutive samples is bounded, so the reported minimum
is a lower bound of the clearance of the whole continuous motion (and of Coal's
clearance against the wall mesh).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from ..certificate import Certifier, ClearanceCertificate, certifier_for
from ..clearance import ClearanceChecker
from .trajectory import Trajectory

class HeadPath(Protocol):
    """A path the joints should follow (e.g. :class:`hrmopt.crawl.backbone.Backbone`)."""

    def distances(self, pts: np.ndarray) -> np.ndarray:
        """Distance of points (N, 3) to the path [m]."""
        ...


#: Sampling resolution of generated trajectories: largest rail travel between samples [m].
#: (Not a verification rule: the certificate bounds the motion between samples of any spacing.)
MAX_RAIL_STEP_M = 0.002
#: Sampling resolution of generated trajectories: largest joint motion between samples [rad].
MAX_JOINT_STEP_RAD = 0.01


@dataclass(frozen=True)
class TrajectoryReport:
    """What verification found on a trajectory.

    Attributes:
        collision_free: Certified clearance >= 0 over the whole continuous motion.
        within_limits: Every sample inside the joint and rail limits.
        min_clearance_m: Certified lower bound of the clearance over the whole motion [m].
        min_clearance_time_s: When it occurs [s].
        min_clearance_link: Where it occurs (1-based link index).
        max_path_deviation_m: Largest distance of a joint from the head's path
            (the target backbone) [m]; NaN when no path was given.
        duration_s: Trajectory duration [s].
        max_joint_speed_rad_s: Largest joint speed between samples [rad/s].
        max_rail_speed_m_s: Largest rail speed between samples [m/s].
        rail_monotone: The rail never reverses direction.
        final_tip_error_m: Distance of the final tip from the intended target [m] (NaN if none).
        certificate: The clearance certificate (where the minimum is, evaluations, time taken).
    """

    collision_free: bool
    within_limits: bool
    min_clearance_m: float
    min_clearance_time_s: float
    min_clearance_link: int
    max_path_deviation_m: float
    duration_s: float
    max_joint_speed_rad_s: float
    max_rail_speed_m_s: float
    rail_monotone: bool
    final_tip_error_m: float
    certificate: ClearanceCertificate

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (non-finite numbers as ``None``)."""
        out: dict[str, Any] = {}
        for k, v in asdict(self).items():
            if k == "certificate":
                out[k] = self.certificate.to_dict()
            elif isinstance(v, (np.floating, float)):
                out[k] = float(v) if math.isfinite(v) else None
            else:
                out[k] = v
        return out

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict())


def verify_trajectory(
    checker: Certifier | ClearanceChecker,
    traj: Trajectory,
    path: HeadPath | None = None,
    target: np.ndarray | None = None,
    link_margin_m: np.ndarray | None = None,
) -> TrajectoryReport:
    """Verify ``traj`` for the robot in the pipe of ``checker``.

    Args:
        checker: The :class:`~hrmopt.certificate.Certifier` to use, or a
            :class:`~hrmopt.clearance.ClearanceChecker` (its robot and pipe get the default certifier).
        traj: The trajectory (samples joined by straight lines in configuration space).
        path: Head path the joints should follow (for the path deviation).
        target: Intended final tip position [m] (for the final tip error).
        link_margin_m: Per-link margins [m] the certificate subtracts (the loaded arm's residual,
            :mod:`hrmopt.loading`); ``None``: the plain clearance.
    """
    certifier = checker if isinstance(checker, Certifier) else certifier_for(checker.robot, checker.pipe)
    robot = certifier.robot
    q = traj.q
    ends = robot.link_ends_batch(q)  # once, for the certificate and the path deviation
    cert = certifier.certify(q, traj.t_s, ends=ends, link_margin_m=link_margin_m)
    dq = np.diff(q, axis=0)
    dt = np.diff(traj.t_s)
    speed = np.abs(dq) / dt[:, None] if len(dt) else np.zeros((1, robot.nq))
    rail_steps = np.diff(q[:, 0])
    monotone = bool(np.all(rail_steps >= -1e-12) or np.all(rail_steps <= 1e-12))
    deviation = float("nan")
    if path is not None:
        deviation = float(path.distances(ends.reshape(-1, 3)).max())
    tip_err = float("nan") if target is None else float(np.linalg.norm(robot.tip_position(q[-1]) - target))
    return TrajectoryReport(
        collision_free=cert.collision_free,
        within_limits=bool(robot.rows_within_limits(q).all()),
        min_clearance_m=cert.min_clearance_m,
        min_clearance_time_s=cert.time_s,
        min_clearance_link=cert.link,
        max_path_deviation_m=deviation,
        duration_s=traj.duration_s,
        max_joint_speed_rad_s=float(speed[:, 1:].max()) if speed.size else 0.0,
        max_rail_speed_m_s=float(speed[:, 0].max()) if speed.size else 0.0,
        rail_monotone=monotone,
        final_tip_error_m=tip_err,
        certificate=cert,
    )
