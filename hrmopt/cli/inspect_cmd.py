"""``hrmopt inspect``: plan (Eq. 13) and track an inspection path from the insertion configuration."""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from .common import EXIT_FAILED, add_robot_arg, check_output_path, robot


def register(sub: Any) -> None:
    """Add ``inspect`` to the sub-command parsers."""
    p = sub.add_parser("inspect", help="plan (Eq. 13) and track an inspection path from the insertion configuration")
    add_robot_arg(p)
    p.add_argument("--pipe", default="pipe1", help="built-in pipe name or pipe YAML file")
    p.add_argument("--path", choices=["circle", "triangle"], default="circle", help="inspection path")
    p.add_argument("--s", type=float, default=0.65, help="arc length of the inspected cross-section [m]")
    p.add_argument("--size", type=float, metavar="M", help="circle radius or triangle side [m] (default 0.05 / 0.10)")
    p.add_argument("--controller", choices=["qp", "pinv"], default="qp", help="QP tracker or the paper's Eq. 8")
    p.add_argument("--json", help="write the inspection result as JSON to this file")
    p.add_argument("--plot", help="write the tracking figure (PNG) to this file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace, out: Any) -> int:
    """Inspect, print the headline numbers, optionally write the JSON and the figure."""
    from ..inspection import inspect_path
    from ..pipe import Pipe

    check_output_path(args.json, "--json")
    check_output_path(args.plot, "--plot")
    pipe = Pipe.load(args.pipe)
    shape = {} if args.size is None else {"radius_m" if args.path == "circle" else "side_m": args.size}
    result = inspect_path(robot(args), pipe, args.path, args.s, controller=args.controller, **shape)
    print_inspection(result, out)
    if args.json:
        result.to_json(args.json)
        print(f"wrote {args.json}", file=out)
    if args.plot:
        from ..viz.inspection_plot import plot_inspection

        print(f"wrote {plot_inspection(result, args.plot, pipe.radius_m)}", file=out)
    return 0 if result.success else EXIT_FAILED


def print_inspection(r: Any, out: TextIO) -> None:
    """The headline numbers of an :class:`~hrmopt.inspection.InspectionResult`."""
    plan = r.plan
    rows = [
        ("pipe / path", f"{r.pipe} / {r.path.name} at s = {r.path.s_m:.3f} m, {r.path.n_waypoints} waypoints"),
        ("status", "ok" if r.success else f"FAILED: {r.error}"),
        ("plan", f"{plan.scheme} ({plan.objective}), {r.plan_time_s * 1e3:.0f} ms, "
                 f"max joint change {float(plan.joint_change_rad.max(initial=0.0)):.4f} rad"),
        ("controller", f"{r.controller}, median step {r.control_step_median_s * 1e6:.0f} µs, "
                       f"{r.executed.n_samples} samples over {r.executed.duration_s:.2f} s"),
        ("waypoint error", f"max {r.waypoint_error_max_m:.2e} m"),
        ("tracking error", f"max {r.tracking_error_max_m:.2e} m, mean {r.tracking_error_mean_m:.2e} m"),
        ("min clearance", f"{r.min_clearance_m * 1e3:.2f} mm (certified over the whole motion); "
                          f"the tracker's own per-step bound {r.step_clearance_min_m * 1e3:.2f} mm "
                          f"(for information)"),
        ("joint motion", f"{r.joint_motion_rad:.3f} rad"),
    ]
    for name, value in rows:
        print(f"{name:15}: {value}", file=out)
