"""The result of one configuration solve (Eq. 12 / Eq. 13)."""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ConfigurationResult:
    """Result of one configuration solve.

    Attributes:
        success: All constraints met (tip within 1e-6 m, tube constraints, limits, Coal clearance).
        status: The solver's return status (or the reason for failure).
        q: Configuration found [rail m, joint angles rad] (best iterate if failed).
        target: Target tip position [m].
        solve_time_s: Wall time of the SQP and Ipopt solve(s) [s], restarts from other initial guesses included.
        iterations: SQP and Ipopt iterations, restarts included.
        tip_error_m: Distance between the tip and the target [m].
        min_clearance_m: Certified clearance between the link capsules and the wall [m]
            (:mod:`hrmopt.certificate`: a lower bound of Coal's, within about 0.1 mm).
        min_clearance_link: 1-based link index of that clearance.
        max_joint_distance_m: Largest distance of a link end from the centerline [m].
        violated_constraint: Name of the most violated constraint (None on success).
        violation: By how much it is violated (m or rad; 0 on success).
        objective: Objective value at ``q``.
        pipe: Pipe name.
        solver: Which solver produced ``q``: ``"sqp"`` or ``"ipopt"`` (the fallback).
        robot: The robot it was solved for, in robot-file form (:func:`hrmopt.robot_file.description_to_dict`).
        pipe_spec: The pipe it was solved in, in pipe-file form (:meth:`hrmopt.pipe.Pipe.to_dict`).
        link_margin_m: Loaded-arm margins per link kept from the wall [m] (``hardware_margin``;
            ``()``: none). With them ``min_clearance_m`` is the certified clearance less the margins.
        plain_clearance_m: Certified clearance without the margins [m] (= ``min_clearance_m`` without).
        rail_bounds_m: The rail's bounds in this solve [m]: (the robot's lower limit + the arm's
            length, so that the crawl's straight start fits behind the entrance, or ``rail_bounds_m``
            as given; the upper limit). ``(nan, nan)`` if unknown.
        rail_bounds_given: Whether each of those bounds was given by the caller (``rail_bounds_m`` of
            the solve, e.g. an inspection's rail travel) rather than the default.
    """

    success: bool
    status: str
    q: np.ndarray
    target: np.ndarray
    solve_time_s: float
    iterations: int
    tip_error_m: float
    min_clearance_m: float
    min_clearance_link: int
    max_joint_distance_m: float
    violated_constraint: str | None
    violation: float
    objective: float
    pipe: str = ""
    solver: str = "ipopt"
    robot: dict[str, Any] = field(default_factory=dict, compare=False)
    pipe_spec: dict[str, Any] = field(default_factory=dict, compare=False)
    link_margin_m: tuple[float, ...] = ()
    plain_clearance_m: float = float("nan")
    rail_bounds_m: tuple[float, float] = (float("nan"), float("nan"))
    rail_bounds_given: tuple[bool, bool] = (False, False)
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

    def failure_reason(self) -> str:
        """Why the solve failed, in words with units (``""`` on success).

        E.g. ``"tip_position violated by 0.0754 m: the rail is at its limit (0 m) and the target is
        beyond the arm's reach"``.
        """
        if self.success:
            return ""
        name = self.violated_constraint or "solver"
        if name == "solver":
            return f"the solver did not converge ({self.status})"
        unit = {"joint_limits": " rad", "joint_change": " rad", "tip_axis": " (cosine)"}.get(name, " m")
        text = f"{name} violated by {self.violation:.3g}{unit}"
        if name not in ("tip_position", "tube") or not np.isfinite(self.q[0]):
            return text
        lower, upper = self.rail_bounds_m  # (nan: no remark)
        given_lower, given_upper = self.rail_bounds_given
        if self.q[0] >= upper - 1e-6:
            if given_upper:
                return text + (f": the rail is at the upper bound given to this solve ({upper:g} m) and the "
                               f"target is beyond the arm's reach from there")
            return text + f": the rail is at its limit ({upper:g} m) and the target is beyond the arm's reach"
        if self.q[0] <= lower + 1e-6:
            if given_lower:
                return text + (f": the rail is at the lower bound given to this solve ({lower:g} m) and the target "
                               f"cannot be reached from there inside the tube")
            return text + (f": the rail is at its lower bound ({lower:g} m, where the straight arm still fits on "
                           f"the rail behind the entrance) and the target is too close to the entrance to be "
                           f"reached from there without touching the wall (ConfigurationPlanner.solve(..., "
                           f"rail_bounds_m=...) allows the rail further back, without the crawl's straight start)")
        return text

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (one object per run, see docs/configuration.md)."""
        d: dict[str, Any] = {
            "pipe": self.pipe,
            "target": [float(x) for x in self.target],
            "status": "solved" if self.success else "failed",
            "solver": self.solver,
            "solver_status": self.status,
            "q": [float(x) for x in self.q],
            "solve_time_s": self.solve_time_s,
            "iterations": self.iterations,
            "tip_error_m": self.tip_error_m,
            "min_clearance_m": self.min_clearance_m,
            "min_clearance_link": self.min_clearance_link,
            "max_joint_distance_m": self.max_joint_distance_m,
            "objective": self.objective,
            "hardware_margin": {"applied": bool(self.link_margin_m), "link_margin_m": list(self.link_margin_m),
                                "max_m": max(self.link_margin_m, default=0.0), "plain_clearance_m": (
                                    self.plain_clearance_m if self.plain_clearance_m == self.plain_clearance_m
                                    else self.min_clearance_m)},
        }
        if not self.success:
            d["violated_constraint"] = self.violated_constraint
            d["violation"] = self.violation
            d["failure_reason"] = self.failure_reason()
        d["robot"] = copy.deepcopy(self.robot)  # shared by every result of a planner: never hand out the original
        d["pipe_spec"] = copy.deepcopy(self.pipe_spec)
        return d

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict())
