"""Options of the configuration NLP (fixed when it is built) and the tolerances its results are checked with."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from ..errors import InputError
from ..pipe import Pipe
from ..robot import HRM

Objective = Literal["paper", "smooth"]
ConstraintMode = Literal["joints", "links"]
SolverName = Literal["sqp", "ipopt"]

#: Tip error [m] below which the tip constraint counts as met.
TIP_TOLERANCE_M = 1e-6
#: Tube-constraint violation [m] tolerated on the solution.
TUBE_TOLERANCE_M = 1e-7


@dataclass(frozen=True)
class PlannerOptions:
    """Options of :class:`ConfigurationPlanner` (fixed when the NLP is built).

    Attributes:
        d_safe: Safe distance D_safe between joint centres and the wall [m] (Eq. 12).
        constraint: ``"joints"`` (the paper) or ``"links"`` (also every capsule clear).
        objective: ``"paper"`` (sum |theta|) or ``"smooth"`` (sum theta^2).
        min_clearance_m: Coal clearance every capsule must keep in ``"links"`` mode [m].
        points_per_link: Interior points checked per link in ``"links"`` mode.
        sweep_clearance: In ``"links"`` mode, also keep clear the region that the
            follow-the-leader crawl (:func:`hrmopt.crawl_in`) sweeps around each
            corner of the backbone (see :func:`hrmopt.configuration.nlp.sweep_points`),
            so the insertion and exit towards the solution are collision-free.
        sweep_margin_m: Extra margin on those sweep points [m] (absorbs the
            sampling of the envelope and the crawl's deviation from the model).
        regularization: Weight of a small sum theta^2 term that makes the
            ``"paper"`` optimum unique (0 disables it).
        max_iter: Ipopt iteration limit.
        tol: Ipopt convergence tolerance.
        ipopt_options: Extra Ipopt options as ``(("name", value), ...)`` pairs
            (without the ``ipopt.`` prefix).
        codegen: Compile the NLP's functions to C with gcc (about 10 s once per
            robot, pipe and options; cached on disk, see :mod:`hrmopt.codegen`):
            about 2x faster solves.
        solver: ``"sqp"`` (default): plain Eq. 12 solves run the dense SQP first and fall back to
            Ipopt where it does not converge (the result's ``solver`` says which answered);
            ``"ipopt"``: Ipopt only. Solves with joint-change terms or a camera axis (Eq. 13) use Ipopt.
        sqp_max_iter: SQP iteration limit (0 always falls back to Ipopt).
        sqp_codegen: Compile the SQP to C (its iteration and functions, :mod:`hrmopt.configuration.sqp_native`)
            in a detached process after a few solves (15-30 s once per robot, pipe and options,
            cached on disk); it runs in Python (4-6x slower, the same iterates) until then.
            Also compiles the small functions of the initial guess and of the result checks.
        hardware_margin: Keep each link's clearance from the wall larger by its loaded-arm margin
            (gravity compensation's residual at the solution, :mod:`hrmopt.loading`): the points of
            link i get their own margin, the crawl-sweep points the largest; solved again with the
            margins of the solution until they cover it (at most 3 solves).
    """

    d_safe: float = 0.03
    constraint: ConstraintMode = "links"
    objective: Objective = "smooth"
    min_clearance_m: float = 0.0
    points_per_link: int = 2
    sweep_clearance: bool = True
    sweep_margin_m: float = 0.003
    regularization: float = 1e-3
    max_iter: int = 300
    tol: float = 1e-6
    ipopt_options: tuple[tuple[str, Any], ...] = ()
    codegen: bool = False
    solver: SolverName = "sqp"
    sqp_max_iter: int = 15
    sqp_codegen: bool = True
    hardware_margin: bool = False

    def validate(self, robot: HRM, pipe: Pipe) -> None:
        """Raise :class:`InputError` if an option is out of range for this robot and pipe."""
        if pipe.radius_m - robot.link_radius_m <= pipe.wall_tolerance_m:
            raise InputError("pipe radius", pipe.radius_m, f"> {robot.link_radius_m + pipe.wall_tolerance_m:.4g} m: "
                             f"the pipe is too narrow for the robot's link capsules (radius {robot.link_radius_m} m)")
        if not (_finite(self.d_safe) and 0.0 <= self.d_safe < pipe.radius_m):
            raise InputError("d_safe", self.d_safe, f"a distance in [0, {pipe.radius_m}) m (pipe radius)")
        if self.constraint not in ("joints", "links"):
            raise InputError("constraint", self.constraint, "'joints' or 'links'")
        if self.objective not in ("paper", "smooth"):
            raise InputError("objective", self.objective, "'paper' or 'smooth'")
        free = pipe.radius_m - robot.link_radius_m
        if not (_finite(self.min_clearance_m) and 0.0 <= self.min_clearance_m < free):
            raise InputError("min_clearance_m", self.min_clearance_m, f"a distance in [0, {free:.4g}) m")
        if not (isinstance(self.points_per_link, int) and 1 <= self.points_per_link <= 20):
            raise InputError("points_per_link", self.points_per_link, "an integer in [1, 20]")
        if not (_finite(self.sweep_margin_m) and 0.0 <= self.sweep_margin_m < 0.02):
            raise InputError("sweep_margin_m", self.sweep_margin_m, "a distance in [0, 0.02) m")
        if not (_finite(self.regularization) and self.regularization >= 0.0):
            raise InputError("regularization", self.regularization, "a finite number >= 0")
        if self.solver not in ("sqp", "ipopt"):
            raise InputError("solver", self.solver, "'sqp' or 'ipopt'")
        if not (isinstance(self.sqp_max_iter, int) and 0 <= self.sqp_max_iter <= 1000):
            raise InputError("sqp_max_iter", self.sqp_max_iter, "an integer in [0, 1000]")


def _finite(value: Any) -> bool:
    """True for a finite real number (not a bool, a string or None)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
