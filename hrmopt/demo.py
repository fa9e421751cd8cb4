"""The demo mission: plan, insert, inspect, exit, and execute it all on emulated hardware.

This is what ``hrmopt demo`` runs on its built-in default (pipe1, target at
s = 0.65 m, the circle). Everything it computes is written into an output
folder: JSON results, PNG plots and a self-contained HTML 3-D viewer of the
whole mission.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .crawl import CrawlResult, crawl_out, plan_insertion
from .errors import InputError
from .pipe import Pipe
from .robot import HRM
from .robot_file import description_to_dict
from .motion.trajectory import Trajectory


@dataclass
class PhaseSummary:
    """One row of the demo's summary table."""

    phase: str
    planning_time_s: float
    duration_s: float
    min_clearance_m: float
    tip_error_m: float
    ok: bool
    note: str = ""


@dataclass
class DemoResult:
    """Everything the demo produced."""

    phases: list[PhaseSummary] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        """Every phase succeeded."""
        return all(p.ok for p in self.phases)


def run_demo(pipe: str = "pipe1", s: float = 0.65, path: str = "circle", out_dir: str | Path = "hrmopt-demo",
             *, execute: bool = True, viewer: bool = True,
             progress: Callable[[str], None] | None = None, robot: HRM | None = None) -> DemoResult:
    """``hrmopt demo``: :func:`run_mission` with a target on the centerline at ``s``.

    Args:
        pipe: Built-in pipe name or pipe YAML file.
        s: Arc length of the insertion target and of the inspected cross-section [m].
        path, out_dir, execute, viewer, progress: As in :func:`run_mission`.
        robot: The robot (default: the paper's).
    """
    return run_mission(robot if robot is not None else HRM.default(), Pipe.load(pipe), {"s": s}, path,
                       out_dir=out_dir, execute=execute, viewer=viewer, progress=progress)


def run_mission(robot: HRM, pipe: Pipe, target: Any, path: str = "circle", *, size_m: float | None = None,
                out_dir: str | Path = "hrmopt-mission", execute: bool = True, viewer: bool = True,
                progress: Callable[[str], None] | None = None, compensation: str = "gravity") -> DemoResult:
    """The whole mission: plan, insert, inspect, exit, execute on the emulator; every output into ``out_dir``.

    Args:
        robot, pipe: The robot and the pipe.
        target: Insertion target, ``{"s": s, "offset": [n, b]}`` or a world point [m]; the inspection
            path lies in the cross-section of the target's arc length.
        path: Inspection path, ``"circle"`` or ``"triangle"``.
        size_m: Circle radius or triangle side [m] (default 0.05 / 0.10).
        out_dir: Output folder (created): ``mission.json`` (robot, pipe, target, phases, files), the phase
            results, plots and ``mission.html``.
        execute: Execute the mission on the emulated hardware (gravity-loaded servos; the phase's
            clearance is the certificate of the read-back arm).
        viewer: Write the HTML 3-D viewer.
        compensation: Gravity compensation of the execution, ``"gravity"`` or ``"off"``.
        progress: Called with one line before each step.
    """
    from .inspection import inspect_path

    say = progress if progress is not None else (lambda line: None)
    folder = _output_folder(out_dir)
    tgt = pipe.target(target)
    s = pipe.project(tgt)[0]
    ipath = _inspection_path(pipe, path, s, size_m)  # checked before anything is planned
    result = DemoResult()
    t_start = time.perf_counter()

    say(f"planning the configuration for {pipe.name} at s = {s:.3f} m and the SCA insertion")
    inserted = _insertion_phases(robot, pipe, tgt, result, folder, say)
    if inserted is None:  # nothing is planned from a failed configuration or a colliding insertion
        return _finish(result, folder, t_start, robot, pipe, tgt)
    cfg, ins = inserted

    say(f"planning the {path} inspection (Eq. 13) and tracking it with the QP controller")
    insp = inspect_path(robot, pipe, path=ipath, q_start=cfg.q)
    result.phases.append(_inspection_phase(insp))

    say("planning the SCA exit")
    ex = crawl_out(robot, pipe, insp.executed.q_end)
    result.phases.append(_crawl_phase("exit", ex, has_target=False))

    mission = _mission(ins.trajectory, insp.executed, ex.trajectory, robot, pipe, cfg.target)
    result.files += _write_json(folder, cfg, ins, insp, ex, mission)
    if execute:
        say(f"executing the mission ({mission.duration_s:.1f} s) on emulated servos and rail")
        result.files += _execute(robot, pipe, mission, folder, result.phases, compensation)
    say("writing plots" + (" and the 3-D viewer" if viewer else ""))
    result.files += _write_plots(folder, robot, pipe, ins.trajectory, insp, mission)
    if viewer:
        result.files.append(_write_viewer(folder, robot, pipe, mission, f"{pipe.name}, s = {s:.3f} m, {path}"))
    return _finish(result, folder, t_start, robot, pipe, tgt)


def _insertion_phases(robot: HRM, pipe: Pipe, tgt: np.ndarray, result: DemoResult, folder: Path,
                      say: Callable[[str], None]) -> tuple[Any, CrawlResult] | None:
    """Plan the configuration and its verified insertion, adding their rows; None if either failed."""
    plan = plan_insertion(robot, pipe, tgt)
    cfg = plan.configuration
    result.phases.append(PhaseSummary("configuration", cfg.solve_time_s, 0.0, cfg.min_clearance_m, cfg.tip_error_m,
                                      cfg.success, cfg.status))
    if plan.insertion is None or plan.insertion.report is None:
        say(f"configuration planning failed: {cfg.failure_reason()}")
        return None
    ins = plan.insertion
    result.phases.append(_crawl_phase("insertion", ins, has_target=True))
    if not ins.success:
        say(f"insertion failed: {ins.failure_reason()}; the mission stops here")
        result.files += _write_json(folder, cfg, ins, None, None, None)
        return None
    return cfg, ins


def _inspection_path(pipe: Pipe, path: str, s: float, size_m: float | None) -> Any:
    """The mission's inspection path (an :class:`~hrmopt.inspection.InspectionPath`); InputError naming ``size_m``."""
    from .inspection import inspection_path

    if path not in ("circle", "triangle"):
        raise InputError("path", path, "'circle' or 'triangle'")
    if size_m is None:
        return inspection_path(pipe, path, s)
    try:
        return inspection_path(pipe, path, s, **{"radius_m" if path == "circle" else "side_m": float(size_m)})
    except InputError as exc:
        raise InputError("size_m", size_m, exc.allowed) from exc


def _write_viewer(folder: Path, robot: HRM, pipe: Pipe, mission: Trajectory, title: str) -> Path:
    """The offline 3-D viewer of the whole mission, with its target marked."""
    from .viz import write_viewer_html

    return write_viewer_html(robot, pipe, mission, folder / "mission.html", title=f"hrmopt mission: {title}",
                             markers={"target": mission.meta["target"]})


def _output_folder(out_dir: str | Path) -> Path:
    """``out_dir`` as a folder (created); InputError if it is an existing file."""
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise InputError("--out", str(folder), "a folder (this is an existing file)")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _crawl_phase(name: str, crawl: CrawlResult, *, has_target: bool) -> PhaseSummary:
    """The summary row of a verified SCA insertion or exit (an exit has no target: no tip error)."""
    report = crawl.report
    assert report is not None
    tip_error = report.final_tip_error_m if has_target else float("nan")
    return PhaseSummary(name, crawl.planning_time_s + crawl.verification_time_s, report.duration_s,
                        report.min_clearance_m, tip_error, crawl.success, crawl.failure_reason())


def _inspection_phase(insp: Any) -> PhaseSummary:
    """The summary row of the tracked inspection."""
    return PhaseSummary("inspection", insp.plan_time_s, insp.executed.duration_s, insp.min_clearance_m,
                        insp.tracking_error_max_m, insp.success,
                        insp.error or f"waypoint error max {insp.waypoint_error_max_m:.1e} m")


def _mission(insertion: Trajectory, inspection: Trajectory, exit_: Trajectory, robot: HRM, pipe: Pipe,
             target: np.ndarray) -> Trajectory:
    """Insertion, inspection and exit as one trajectory, with the pipe and the target in its meta."""
    joined = insertion.concatenate(inspection).concatenate(exit_)
    return Trajectory(joined.t_s, joined.q, joined.phase,
                      {"pipe": pipe.to_dict(), "target": target.tolist(), "kind": "mission",
                       "robot": description_to_dict(robot.description)})


def _execute(robot: HRM, pipe: Pipe, mission: Trajectory, folder: Path, phases: list[PhaseSummary],
             compensation: str = "gravity") -> list[Path]:
    """Run ``mission`` on the emulated servos and rail; append its row to ``phases``, return the files written.

    The row's clearance is the certificate of the read-back arm (what the loaded servos did); the
    phase fails if it is negative, even when every sample was sent.
    """
    from .exec.observed import read_back_certificate
    from .mission import execute_on_emulator

    run = execute_on_emulator(robot, mission, pipe=pipe, time_scale=6.0, log_path=folder / "execution.jsonl",
                              compensation=compensation)
    observed = read_back_certificate(robot, pipe, run.log_path)
    clearance = observed.min_clearance_m if observed is not None else float("nan")
    final_err = float(np.linalg.norm(run.tip_measured_m - robot.tip_position(mission.q_end)))
    phases.append(PhaseSummary("execution (emulated)", 0.0, run.result.duration_s, clearance,
                               run.result.tip_error_max_m, run.ok and clearance >= 0.0,
                               f"compensation {compensation}, tip error mean {run.result.tip_error_mean_m * 100:.3f} "
                               f"cm, final {final_err * 100:.3f} cm" + ("" if clearance >= 0.0 else
                                                                          "; the read-back arm left the pipe")))
    (folder / "execution.json").write_text(run.result.to_json())
    return [folder / "execution.json", folder / "execution.jsonl"]


def _write_json(folder: Path, cfg: Any, ins: Any, insp: Any, ex: Any, mission: Trajectory | None) -> list[Path]:
    """The phase results as JSON files (the phases that ran: ``None`` for those that did not)."""
    files = {
        "configuration.json": cfg,
        "insertion.json": ins,
        "inspection.json": insp,
        "exit.json": ex,
        "mission_trajectory.json": mission,
    }
    written = []
    for name, item in files.items():
        if item is not None:
            (folder / name).write_text(item.to_json())
            written.append(folder / name)
    return written


def _write_plots(folder: Path, robot: HRM, pipe: Pipe, insertion: Trajectory, insp: Any,
                 mission: Trajectory) -> list[Path]:
    from .viz import plot_trajectory
    from .viz.inspection_plot import plot_inspection
    from .viz.plots import plot_snapshots

    idx = np.linspace(0, insertion.n_samples - 1, 5).astype(int)
    labels = [f"t = {insertion.t_s[i]:.1f} s, rail {insertion.q[i, 0]:+.2f} m" for i in idx]
    files = [
        plot_snapshots(robot, pipe, [insertion.q[i] for i in idx], folder / "insertion_steps.png",
                       labels=labels, title="SCA insertion: the body follows the head along the final "
                                            "configuration's backbone"),
        plot_trajectory(mission, folder / "mission_joints.png", title="Mission: rail and joint angles"),
        plot_inspection(insp, folder / "inspection_tracking.png", pipe.radius_m),
    ]
    return files


def _finish(result: DemoResult, folder: Path, t_start: float, robot: HRM, pipe: Pipe,
            target: np.ndarray) -> DemoResult:
    """Write ``summary.json`` and ``mission.json`` (what was run: robot, pipe, target, phases, files)."""
    result.wall_time_s = time.perf_counter() - t_start
    summary, record = folder / "summary.json", folder / "mission.json"
    result.files += [summary, record]
    phases = [{k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in p.__dict__.items()}
              for p in result.phases]  # strict JSON: NaN becomes null
    data = {"ok": result.ok, "wall_time_s": result.wall_time_s, "phases": phases,
            "files": [str(f) for f in result.files]}
    summary.write_text(json.dumps(data, indent=1, allow_nan=False))
    mission = {**data, "robot": asdict(robot.description), "pipe": pipe.to_dict(), "target_m": target.tolist()}
    record.write_text(json.dumps(mission, indent=1, allow_nan=False))
    return result
