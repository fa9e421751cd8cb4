"""What the planner checks about one solution, from a single CasADi function of ``q``.

A :class:`~hrmopt.configuration.result.ConfigurationResult` is judged independently of the
solver that produced it: the tip and its axis, the exact centerline distance of every checked
point of the NLP (Eq. 12's tube rows, without the solver's arc-length variables) and each link's
certified clearance. All of them come from one function of ``q`` built from the same pieces as
the fast validity checker (:class:`hrmopt.fastclearance.LinkBounds`): each link split into its
fine parts, whose curvature sag is within the certifier's tolerance. Where a link's bound had to
use the loose Lipschitz sag (a link poking through the wall) the certifier computes the
configuration instead, so the reported clearance is always the certifier's kind of lower bound.

The function runs interpreted at first and is compiled to C in the background after
:data:`COMPILE_AFTER` checks (:class:`hrmopt.codegen.BufferedLater`, cached on disk).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..certificate import Certifier
from ..codegen import BufferedLater
from ..fastclearance import LinkBounds, centerline_squared_distances_sx, larger
from .nlp import ConfigurationNLP

#: Checks after which the function is compiled to C in the background.
COMPILE_AFTER = 5


@dataclass(frozen=True)
class SolutionReport:
    """The checked quantities of one configuration.

    Attributes:
        tip_m: Tip position (3,) [m].
        tip_axis: Unit x axis of the tip frame (3,).
        point_distances_m: Centerline distance of every checked point of the NLP, link ends first (m,) [m].
        link_clearance_m: Certified lower bound of each link capsule's clearance (n,) [m].
    """

    tip_m: np.ndarray
    tip_axis: np.ndarray
    point_distances_m: np.ndarray
    link_clearance_m: np.ndarray


class SolutionChecker:
    """Builds the report function of one configuration NLP and evaluates it (see the module docstring)."""

    def __init__(self, nlp: ConfigurationNLP, certifier: Certifier, codegen: bool = True) -> None:
        robot = nlp.robot
        self.certifier, self.n = certifier, robot.n_joints
        q = ca.SX.sym("q", robot.nq)
        tip, axis = nlp.tip_fn(q)
        d2 = centerline_squared_distances_sx(nlp.pipe, nlp.point_fn(q))
        links = LinkBounds(certifier)
        _, lower, lipschitz, _ = links.symbolic(q, list(range(self.n)), links.fine_parts)
        self.n_points = int(d2.numel())
        out = ca.vertcat(tip, axis, ca.sqrt(larger(d2, 0.0)).T, lower, lipschitz)
        name = f"report_{nlp.pipe.name}_{robot.n_joints}".replace("-", "_")
        self.interpreted = ca.Function(name if name.isidentifier() else "report", [q], [out], {"cse": True})
        self.function = BufferedLater(self.interpreted, COMPILE_AFTER if codegen else None)

    def __call__(self, q: np.ndarray) -> SolutionReport:
        """The report of the configuration ``q``."""
        (out,) = self.function(q)
        n, m = self.n, self.n_points
        lower, lipschitz = out[6 + m:6 + m + n].copy(), out[6 + m + n:]
        if np.any(lipschitz > 0.5):  # a loose bound: the certifier bisects instead
            lower = self.certifier.configuration_bounds(q[None, :])[0]
        return SolutionReport(out[:3].copy(), out[3:6].copy(), out[6:6 + m].copy(), lower)
