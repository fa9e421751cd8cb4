"""``plan_insertion``: the configuration (Eq. 12) and the verified SCA insertion towards it, re-planned if needed."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass


from ..configuration import ConfigurationPlanner, ConfigurationResult, PlannerOptions, cached_planner
from ..pipe import Pipe
from ..robot import HRM

from .sca import CrawlOptions, CrawlResult, crawl_in

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class InsertionPlan:
    """A planned insertion: the final configuration and the verified crawl towards it.

    Attributes:
        configuration: The configuration result (Eq. 12) the crawl ends in.
        insertion: The crawl (None if the configuration could not be planned).
        attempts: Configuration solves made (re-plans with a larger sweep margin
            when verification found the crawl too close to the wall).
        sweep_margin_m: Extra sweep margin of the accepted plan [m].
        solve_time_s: Ipopt time of all configuration solves [s].
    """

    configuration: ConfigurationResult
    insertion: CrawlResult | None
    attempts: int
    sweep_margin_m: float
    solve_time_s: float

    @property
    def success(self) -> bool:
        """Configuration solved and its crawl verified collision-free."""
        return self.configuration.success and self.insertion is not None and self.insertion.success

    @property
    def planning_time_s(self) -> float:
        """Configuration solves plus crawl planning and verification [s]."""
        crawl = 0.0 if self.insertion is None else self.insertion.planning_time_s + self.insertion.verification_time_s
        return self.solve_time_s + crawl

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {
            "configuration": self.configuration.to_dict(),
            "insertion": None if self.insertion is None else self.insertion.to_dict(),
            "attempts": self.attempts,
            "sweep_margin_m": self.sweep_margin_m,
            "solve_time_s": self.solve_time_s,
            "success": self.success,
            "failure_reason": self.failure_reason(),
        }

    def failure_reason(self) -> str:
        """Why the insertion failed, in words with units (``""`` on success)."""
        if not self.configuration.success:
            return f"configuration: {self.configuration.failure_reason()}"
        if self.insertion is None or self.insertion.success:
            return ""
        return f"crawl: {self.insertion.failure_reason()}"

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict())


def plan_insertion(
    robot: HRM,
    pipe: Pipe,
    target: object,
    *,
    planner: ConfigurationPlanner | None = None,
    options: CrawlOptions | None = None,
    max_attempts: int = 3,
    safety_m: float = 0.002,
) -> InsertionPlan:
    """Plan a configuration for ``target`` and the verified SCA insertion towards it.

    If verification finds a link closer to the wall than allowed during the
    crawl, the configuration is solved again with the crawl-sweep constraints
    tightened by the shortfall plus ``safety_m`` (up to ``max_attempts`` solves).
    With ``options.hardware_margin`` the default planner keeps the loaded arm's margins too.

    Example:
        >>> plan = plan_insertion(HRM.default(), Pipe.load("pipe1"), {"s": 0.65})
        >>> plan.success
        True
    """
    planner = planner or cached_planner(robot, pipe, PlannerOptions(
        hardware_margin=options is not None and options.hardware_margin))
    margin, total = 0.0, 0.0
    config = planner.solve(target)
    total += config.solve_time_s
    crawl: CrawlResult | None = None
    attempts = 1
    while True:
        if not config.success:
            crawl = None
            break
        crawl = crawl_in(robot, pipe, config.q, options)
        if crawl.success or attempts >= max_attempts or crawl.report is None:
            break
        margin += max(0.0, -crawl.report.min_clearance_m) + safety_m
        if margin >= 0.03:
            break
        log.info("crawl min clearance %.4f m: re-planning with sweep margin +%.4f m",
                 crawl.report.min_clearance_m, margin)
        config = planner.solve(target, extra_sweep_margin_m=margin)
        total += config.solve_time_s
        attempts += 1
    return InsertionPlan(config, crawl, attempts, margin, total)
