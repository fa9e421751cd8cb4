"""What several commands share: the one-line-error parser, target options, planners and result printing."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import HardwareError, InfeasibleError, InputError, LimitError, TrackingError

#: Exit code of a plan or check that failed (an unreachable target, a collision found by the certificate).
EXIT_FAILED = 3


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default unless its help already says it (or there is none to show)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no usage dump), and whose help shows defaults."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"hrmopt: error: {message} (see '{self.prog} --help')\n")


def fmt_q(q: Sequence[float] | np.ndarray) -> str:
    """Rail in m, joints in degrees."""
    return f"rail {q[0]:+.4f} m | joints [deg] " + " ".join(f"{math.degrees(x):+7.2f}" for x in q[1:])


def target_spec(args: argparse.Namespace) -> Any:
    """The target of ``--s [--offset]`` or ``--target``, which exclude each other."""
    if args.target is not None:
        if args.s is not None or args.offset is not None:
            raise InputError("--target", [float(v) for v in args.target], "alone (not with --s or --offset)")
        return [float(v) for v in args.target]
    spec: dict[str, Any] = {"s": float(args.s if args.s is not None else DEFAULT_S_M)}
    if args.offset is not None:
        spec["offset"] = [float(v) for v in args.offset]
    return spec


#: Arc length used when neither --s nor --target is given [m].
DEFAULT_S_M = 0.65


def add_robot_arg(p: argparse.ArgumentParser, recorded: bool = False) -> None:
    """``--robot FILE`` (default: the paper's robot, or with ``recorded`` the one a file records) and ``--link-radius``."""
    if recorded:
        p.add_argument("--robot", default=None, metavar="FILE",
                       help="robot YAML or URDF file (default: the robot the trajectory records, else the paper's robot)")
    else:
        p.add_argument("--robot", default="default", metavar="FILE",
                       help="robot YAML file (one D-H row per joint) or URDF (a rail, then revolute joints), see "
                            "docs/robot.md; 'default': the paper's robot")
    p.add_argument("--link-radius", type=float, default=None, metavar="M",
                   help="capsule radius of the links [m] (needed by a URDF without cylinder/capsule/sphere collisions)")


def recorded_robot_and_pipe(traj: Any, robot_arg: str | None, pipe_arg: str | None,
                            link_radius_m: float | None = None) -> tuple[Any, Any]:
    """The robot and the pipe a trajectory was made for (its ``meta``), or those of the command line.

    Given both, they must agree: a trajectory is never replayed with another robot or in another pipe.
    """
    from ..pipe import Pipe
    from ..robot import HRM
    from ..robot_file import description_from_dict, description_to_dict

    meta_pipe, meta_robot = traj.meta.get("pipe"), traj.meta.get("robot")
    pipe = Pipe.load(pipe_arg) if pipe_arg else None
    if isinstance(meta_pipe, (dict, str)):
        made_in = Pipe.from_dict(meta_pipe) if isinstance(meta_pipe, dict) else Pipe.load(meta_pipe)
        if pipe is not None and pipe.to_dict() != made_in.to_dict():
            raise InputError("--pipe", pipe_arg, f"the pipe the trajectory was made for ({made_in.name}); omit --pipe")
        pipe = made_in
    robot = HRM.load(robot_arg, link_radius_m) if robot_arg else None
    if isinstance(meta_robot, dict):
        made_by = HRM(description_from_dict(meta_robot))
        # Compared in the robot-file form: limits stored in degrees round-trip to within an ulp only.
        if robot is not None and description_to_dict(robot.description) != description_to_dict(made_by.description):
            diff = first_difference(description_to_dict(robot.description), description_to_dict(made_by.description))
            if robot.n_joints != made_by.n_joints:
                diff = f"its joint count ({robot.n_joints}), and first in {diff}"
            raise InputError("--robot", robot_arg, f"the robot the trajectory was made for ({made_by.description.name}, "
                             f"{made_by.n_joints} joints; yours differs in {diff}); omit --robot")
        if robot is None and link_radius_m is not None and link_radius_m != made_by.link_radius_m:
            raise InputError("--link-radius", link_radius_m, f"{made_by.link_radius_m} m, the link radius of the robot "
                             "the trajectory was made for; omit --link-radius")
        robot = made_by
    return robot if robot is not None else HRM.default(), pipe if pipe is not None else Pipe.load("pipe1")


def first_difference(given: Any, recorded: Any, path: str = "") -> str:
    """Where two robot-file (or pipe-file) forms first differ: ``"joints[9].upper_deg: 80 (given) vs 90"``."""
    if isinstance(given, dict) and isinstance(recorded, dict):
        for key in list(recorded) + [k for k in given if k not in recorded]:
            if given.get(key) != recorded.get(key):
                return first_difference(given.get(key), recorded.get(key), f"{path}.{key}" if path else str(key))
    elif isinstance(given, list) and isinstance(recorded, list) and len(given) == len(recorded):
        for i, (a, b) in enumerate(zip(given, recorded, strict=True)):
            if a != b:
                return first_difference(a, b, f"{path}[{i}]")
    elif isinstance(given, list) and isinstance(recorded, list):
        return f"{path}: {len(given)} entries (given) vs {len(recorded)}"
    return f"{path}: {given!r} (given) vs {recorded!r}"


def robot(args: argparse.Namespace) -> Any:
    """The robot of ``--robot`` (and ``--link-radius``)."""
    from ..robot import HRM

    return HRM.load(getattr(args, "robot", "default"), getattr(args, "link_radius", None))


def add_target_args(p: argparse.ArgumentParser) -> None:
    """``--robot``, ``--pipe``, ``--s``/``--offset``/``--target`` and the configuration NLP's options."""
    add_robot_arg(p)
    p.add_argument("--pipe", default="pipe1", help="built-in pipe name (pipe1, pipe2) or a pipe YAML file")
    p.add_argument("--s", type=float, default=None,
                   help=f"target arc length along the centerline [m] (default {DEFAULT_S_M} unless --target)")
    p.add_argument("--offset", type=float, nargs=2, metavar=("N", "B"), help="target offset in the cross-section [m]")
    p.add_argument("--target", type=float, nargs=3, metavar=("X", "Y", "Z"), help="target as a world point [m]")
    p.add_argument("--d-safe", type=float, default=0.03, help="safe distance of joint centres from the wall [m]")
    p.add_argument("--constraint", choices=["links", "joints"], default="links",
                   help="links: every capsule clear of the wall; joints: the paper's joint-only rule")
    p.add_argument("--objective", choices=["smooth", "paper"], default="smooth",
                   help="smooth: sum theta^2; paper: sum |theta| (Eq. 12)")


def add_crawl_args(p: argparse.ArgumentParser) -> None:
    """The SCA's options."""
    p.add_argument("--mode", choices=["auto", "continuous", "paper"], default="auto",
                   help="continuous follow-the-leader, the paper's discrete shift, or auto (continuous, "
                        "falling back to the paper's scheme if it does not verify)")
    p.add_argument("--dt", type=float, default=0.01, help="sample period [s]")


def crawl_options(args: argparse.Namespace) -> Any:
    """:class:`~hrmopt.crawl.CrawlOptions` of the command line."""
    from ..crawl import CrawlOptions

    return CrawlOptions(mode=args.mode, dt_s=args.dt)


def planner(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(robot, pipe, configuration planner) of the command line."""
    from ..configuration import PlannerOptions, cached_planner
    from ..pipe import Pipe

    hrm, pipe = robot(args), Pipe.load(args.pipe)
    opts = PlannerOptions(d_safe=args.d_safe, constraint=args.constraint, objective=args.objective)
    return hrm, pipe, cached_planner(hrm, pipe, opts)


def print_configuration(res: Any, out: Any) -> None:
    """The headline numbers of a :class:`~hrmopt.configuration.ConfigurationResult`."""
    state = "solved" if res.success else f"FAILED ({res.failure_reason()})"
    print(f"status      : {state} [{res.status}]", file=out)
    print(f"solve time  : {res.solve_time_s * 1e3:.2f} ms, {res.iterations} iterations", file=out)
    print(f"tip error   : {res.tip_error_m:.2e} m", file=out)
    print(f"clearance   : {res.min_clearance_m * 1e3:.2f} mm (certified, link {res.min_clearance_link})", file=out)
    print(f"q           : {fmt_q(res.q)}", file=out)


def print_report(title: str, res: Any, out: Any) -> None:
    """The verification report of a crawl (insertion or exit)."""
    rep = res.report
    print(f"{title}: {'collision-free' if res.success else 'COLLISION/LIMIT VIOLATION'}", file=out)
    print(f"  duration       : {rep.duration_s:.2f} s, {res.trajectory.n_samples} samples", file=out)
    print(f"  planning       : {res.planning_time_s * 1e3:.1f} ms + verification {res.verification_time_s * 1e3:.1f} ms",
          file=out)
    cert = rep.certificate
    print(f"  min clearance  : {rep.min_clearance_m * 1e3:.2f} mm, certified over the whole motion (link "
          f"{rep.min_clearance_link} at t = {rep.min_clearance_time_s:.2f} s; {cert.n_configurations} configurations, "
          f"{cert.certify_time_s * 1e3:.1f} ms)", file=out)
    print(f"  path deviation : {rep.max_path_deviation_m * 1e3:.2f} mm (max over joints)", file=out)
    print(f"  max speeds     : joints {rep.max_joint_speed_rad_s:.3f} rad/s, rail {rep.max_rail_speed_m_s:.4f} m/s",
          file=out)
    if not math.isnan(rep.final_tip_error_m):
        print(f"  final tip error: {rep.final_tip_error_m:.2e} m", file=out)


def check_output_path(path: str | None, field: str) -> None:
    """Raise :class:`InputError` before any work if ``path``'s folder does not exist."""
    if path is None:
        return
    from pathlib import Path

    folder = Path(path).expanduser().parent
    if not folder.is_dir():
        raise InputError(field, path, f"a file in an existing folder ({folder} does not exist)")


def exit_code(exc: BaseException) -> int:
    """Exit code of an error: 2 bad input, 3 infeasible, 4 hardware, 130 interrupted, 1 anything else."""
    if isinstance(exc, KeyboardInterrupt):
        return 130
    if isinstance(exc, (InputError, LimitError)):
        return 2
    if isinstance(exc, (InfeasibleError, TrackingError)):
        return EXIT_FAILED
    if isinstance(exc, HardwareError):
        return 4
    return 1
