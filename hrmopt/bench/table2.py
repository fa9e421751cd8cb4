"""Table 2 of the paper, re-measured: the same problem for every method, in one run.

For pipe1 and pipe2 and the target at s = 0.65 m, five methods go from the
straight retracted configuration ``[rail_lower, 0, ..., 0]`` to a
collision-free configuration with the tip on the target:

* ``RRT``: og.RRT towards the goal region (tip within 1 mm), the paper's method;
* ``RRT + IK goals`` / ``RRT-Connect + IK goals``: the planners a user would
  pick, with goal states sampled by a numerical IK (:mod:`hrmopt.bench.rrt`);
* ``Optimize``: our configuration planner alone (one configuration, no motion);
* ``Optimize + SCA``: :func:`hrmopt.plan_insertion` (configuration, crawl from
  the same start, clearance certificate), a complete motion like the RRT paths.

Every time covers what the method needs to deliver its result from the start:
for the OMPL methods ``planner.solve`` (IK sampling included) plus the
clearance certificate of the returned path (:mod:`hrmopt.certificate`; it
bounds the motion between the path's states, so no densification); for
Optimize ``ConfigurationPlanner.solve``; for Optimize + SCA ``plan_insertion``
(configuration, crawl, certificate). Problem setup is excluded for all (the
NLP is built and its SQP compiled to C once before, like the OMPL problem and
the validator's compiled code; one untimed Optimize + SCA run first builds what
the crawl builds on first use). A failed run counts with its elapsed time (about the limit) in the
median, so a median over runs that mostly failed is a lower bound (shown with ">=").
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from ..configuration import ConfigurationPlanner
from ..crawl import CrawlOptions, plan_insertion
from ..errors import InputError
from ..pipe import Pipe
from ..robot import HRM
from ..robot_file import description_to_dict
from ..validity import StateValidator
from .rrt import METHOD_LABELS, RRTOptions, RRTProblem, lipschitz_weights, motion_resolution

#: Table 2 methods, in order: key -> label.
METHODS: dict[str, str] = {**METHOD_LABELS, "optimize": "Optimize", "optimize_sca": "Optimize + SCA"}
#: The paper's Table 2: (method, pipe) -> (time [s], tip error [m], minimum distance [m]).
PAPER: dict[tuple[str, str], tuple[float, float, float]] = {
    ("rrt", "pipe1"): (109.5849, 1.0259e-7, 0.0841),
    ("rrt", "pipe2"): (125.6237, 1.8367e-7, 0.0793),
    ("optimize", "pipe1"): (0.4461, 1.5474e-7, 0.0543),
    ("optimize", "pipe2"): (0.8863, 4.9493e-7, 0.0643),
}
PIPES = ("pipe1", "pipe2")
TARGET = {"s": 0.65}
#: Quick mode: seeds, time limit of the IK variants, time limit of plain RRT [s].
QUICK_SEEDS, QUICK_LIMIT_S, QUICK_RRT_LIMIT_S = 2, 12.0, 5.0
#: Full mode: seeds and time limit of every RRT variant [s].
FULL_SEEDS, FULL_LIMIT_S = 5, 120.0
#: The requirements of issue 6 item 1 (ratios against RRT + IK goals and RRT-Connect + IK goals) and issue 10.
MIN_RATIO_RRT_IK, MIN_RATIO_RRTCONNECT_IK, MAX_OPTIMIZE_TIP_ERROR_M = 100.0, 10.0, 1e-6


@dataclass(frozen=True)
class Table2Config:
    """What one Table 2 run measures.

    Attributes:
        quick: Quick mode (fewer seeds, short limits).
        seeds: Seeds per RRT method; repetitions of the (deterministic) Optimize methods.
        time_limit_s: Time limit of the IK variants [s].
        rrt_time_limit_s: Time limit of plain RRT [s].
        pipes: Pipe names.
        target: Target spec (``{"s": 0.65}``).
        rrt: Options of the OMPL runs.
    """

    quick: bool
    seeds: int
    time_limit_s: float
    rrt_time_limit_s: float
    pipes: tuple[str, ...] = PIPES
    target: tuple[tuple[str, float], ...] = tuple(TARGET.items())
    rrt: RRTOptions = field(default_factory=RRTOptions)

    @classmethod
    def make(cls, quick: bool, seeds: int | None = None, time_limit_s: float | None = None,
             rrt: RRTOptions | None = None) -> "Table2Config":
        """Defaults of the mode, overridden by ``seeds`` / ``time_limit_s`` / ``rrt`` when given."""
        n = (QUICK_SEEDS if quick else FULL_SEEDS) if seeds is None else seeds
        if not (isinstance(n, int) and n >= 1):
            raise InputError("seeds", seeds, "an integer >= 1")
        limit = (QUICK_LIMIT_S if quick else FULL_LIMIT_S) if time_limit_s is None else float(time_limit_s)
        if not (math.isfinite(limit) and limit > 0):
            raise InputError("time_limit_s", time_limit_s, "a time > 0 s")
        return cls(quick, n, limit, min(limit, QUICK_RRT_LIMIT_S) if quick else limit, rrt=rrt or RRTOptions())

    def limit_of(self, method: str) -> float:
        """Time limit of an RRT method [s]."""
        return self.rrt_time_limit_s if method == "rrt" else self.time_limit_s


# --------------------------------------------------------------------------- runs
def _row(method: str, pipe: str, seed: int, success: bool, time_s: float, **extra: Any) -> dict[str, Any]:
    row = {"method": method, "label": METHODS[method], "pipe": pipe, "seed": seed, "success": bool(success),
           "time_s": float(time_s)}
    row.update(extra)
    return row


def _compiled_planner(robot: HRM, pipe: Pipe, d_safe: float, progress: Any, t_start: float) -> ConfigurationPlanner:
    """The configuration planner, built and its SQP compiled to C (set-up, not timed; cached on disk)."""
    planner = ConfigurationPlanner(robot, pipe, d_safe=d_safe)
    t0 = time.perf_counter()
    compiled = planner.compile_sqp(wait=True)
    progress(f"[{time.perf_counter() - t_start:7.1f} s] {pipe.name}: NLP built in {planner.build_time_s:.2f} s, "
             f"SQP compiled to C: {compiled} ({time.perf_counter() - t0:.1f} s, 0 if cached)")
    return planner


def _optimize_row(planner: ConfigurationPlanner, validator: StateValidator, target: Any, rep: int,
                  with_sca: bool) -> dict[str, Any]:
    """One run of Optimize (``planner.solve``) or of Optimize + SCA (:func:`hrmopt.plan_insertion`)."""
    robot, pipe = planner.robot, planner.pipe
    t0 = time.perf_counter()
    if with_sca:
        options = CrawlOptions(start_rail_m=float(robot.q_lower[0]))  # the RRT methods' start
        plan = plan_insertion(robot, pipe, target, planner=planner, options=options)
        res = plan.configuration
    else:
        res = planner.solve(target)
    elapsed = time.perf_counter() - t0
    valid = validator.is_valid(res.q)
    extra: dict[str, Any] = {
        "status": res.status, "tip_error_m": res.tip_error_m, "final_min_clearance_m": res.min_clearance_m,
        "q_final": [float(x) for x in res.q], "solve_time_s": res.solve_time_s, "iterations": res.iterations,
        "valid_by_validator": bool(valid),
    }
    if not with_sca:
        return _row("optimize", pipe.name, rep, res.success and valid, elapsed, **extra)
    crawl = plan.insertion
    report = None if crawl is None else crawl.report
    ok = bool(plan.success and valid)
    extra.update({"attempts": plan.attempts, "status": "solved" if ok else f"failed ({res.status})"})
    if crawl is not None:
        extra.update({
            "crawl_planning_time_s": crawl.planning_time_s, "crawl_verification_time_s": crawl.verification_time_s,
            "path_min_clearance_m": None if report is None else report.min_clearance_m,
            "crawl_collision_free": None if report is None else report.collision_free,
            "n_path_states": len(crawl.trajectory.q), "motion_duration_s": crawl.trajectory.duration_s,
        })
    return _row("optimize_sca", pipe.name, rep, ok, elapsed, **extra)


def _rrt_row(problem: RRTProblem, method: str, seed: int, limit: float) -> dict[str, Any]:
    run = problem.run(method, seed, limit)  # type: ignore[arg-type]
    extra = {k: v for k, v in run.to_dict(with_path=True).items()
             if k not in ("label", "method", "pipe", "seed", "success", "time_s")}
    return _row(method, problem.pipe.name, seed, run.success, run.time_s, **extra)


# --------------------------------------------------------------------------- summary
def _median(xs: list[float]) -> float:
    return float(statistics.median(xs)) if xs else math.nan


def _finite(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key) is not None and math.isfinite(r[key])]


def summarize(rows: list[dict[str, Any]], config: Table2Config) -> dict[str, Any]:
    """Per method and pipe: success rate, median times, tip errors, clearances; speed ratios."""
    summary: dict[str, dict[str, Any]] = {}
    for pipe in config.pipes:
        for method in METHODS:
            rs = [r for r in rows if r["pipe"] == pipe and r["method"] == method]
            ok = [r for r in rs if r["success"]]
            rate = len(ok) / len(rs) if rs else 0.0
            summary[f"{method}/{pipe}"] = {
                "method": method, "label": METHODS[method], "pipe": pipe, "runs": len(rs), "successes": len(ok),
                "success_rate": rate,
                "median_time_s": _median([r["time_s"] for r in rs]),
                "median_time_is_lower_bound": rate <= 0.5 and method in METHOD_LABELS,
                "median_time_success_s": _median([r["time_s"] for r in ok]),
                "median_tip_error_m": _median(_finite(ok, "tip_error_m")),
                "max_tip_error_m": max(_finite(ok, "tip_error_m"), default=math.nan),
                "median_final_min_clearance_m": _median(_finite(ok, "final_min_clearance_m")),
                "median_path_min_clearance_m": _median(_finite(ok, "path_min_clearance_m")),
                "time_limit_s": config.limit_of(method) if method in METHOD_LABELS else None,
                "paper": PAPER.get((method, pipe)),
            }
    ratios = {}
    for pipe in config.pipes:
        r: dict[str, Any] = {}
        for base, other in (("optimize", "rrt"), ("optimize", "rrt_ik"), ("optimize", "rrtconnect_ik"),
                            ("optimize_sca", "rrtconnect_ik")):
            slow, fast = summary[f"{other}/{pipe}"], summary[f"{base}/{pipe}"]
            r[f"{base}_vs_{other}"] = {"ratio": slow["median_time_s"] / fast["median_time_s"],
                                       "lower_bound": slow["median_time_is_lower_bound"]}
        paper_rrt, paper_opt = PAPER[("rrt", pipe)][0], PAPER[("optimize", pipe)][0]
        r["paper_optimize_vs_rrt"] = paper_rrt / paper_opt
        ratios[pipe] = r
    return {"summary": summary, "ratios": ratios, "requirement": requirement(summary, ratios, config)}


def requirement(summary: dict[str, Any], ratios: dict[str, Any], config: Table2Config) -> dict[str, Any]:
    """Check issue 6's requirement on the medians of this run."""
    checks: dict[str, bool] = {}
    for pipe in config.pipes:
        r = ratios[pipe]
        opt = summary[f"optimize/{pipe}"]
        checks[f"{pipe}: Optimize >= {MIN_RATIO_RRT_IK:g}x faster than RRT + IK goals"] = \
            r["optimize_vs_rrt_ik"]["ratio"] >= MIN_RATIO_RRT_IK
        checks[f"{pipe}: Optimize >= {MIN_RATIO_RRTCONNECT_IK:g}x faster than RRT-Connect + IK goals"] = \
            r["optimize_vs_rrtconnect_ik"]["ratio"] >= MIN_RATIO_RRTCONNECT_IK
        checks[f"{pipe}: Optimize + SCA faster than RRT-Connect + IK goals"] = \
            r["optimize_sca_vs_rrtconnect_ik"]["ratio"] > 1.0
        checks[f"{pipe}: every Optimize run succeeds"] = opt["runs"] > 0 and opt["successes"] == opt["runs"]
        checks[f"{pipe}: Optimize tip error <= {MAX_OPTIMIZE_TIP_ERROR_M:g} m"] = \
            opt["max_tip_error_m"] <= MAX_OPTIMIZE_TIP_ERROR_M
    return {"met": all(checks.values()), "checks": checks}


# --------------------------------------------------------------------------- output
def _fmt(x: Any, spec: str = ".4g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def table_markdown(result: dict[str, Any]) -> str:
    """The Markdown report: our Table 2 next to the paper's, speed ratios, requirement."""
    cfg, summary, ratios, setup = result["config"], result["summary"], result["ratios"], result["setup"]
    radius = setup["link_radius_m"]
    lines = [
        "# Table 2: the same problem for every method",
        "",
        f"Target s = {dict(cfg['target'])['s']} m on each pipe; start = straight retracted configuration "
        f"[{setup['start_rail_m']:g}, 0, ..., 0] for every method; RRT state validity = StateValidator "
        f"(certified capsule clearance >= 0 and every joint centre within R - D_safe = {setup['rho_joint_m']:g} m "
        f"of the extended centerline), motion checks = {_motion_text(setup)}; planner settings: range "
        f"{_fmt(setup['rrt_range_m'])} (RRT variants) and {_fmt(setup['connect_range_m'])} (RRT-Connect) in the "
        f"C-space metric, goal bias {setup['goal_bias']:g} (RRT + IK goals), "
        f"IK goal pool {setup['ik_pool_size']}, IK seeds' joints within {setup['ik_seed_spread']:g} x their limits; "
        f"RRT times include the certificate of the returned path, Optimize + SCA is plan_insertion "
        f"(configuration, crawl, certificate); {cfg['seeds']} seed(s); time limit {cfg['time_limit_s']:g} s "
        f"(plain RRT {cfg['rrt_time_limit_s']:g} s); mode: {'quick' if cfg['quick'] else 'full'}.",
        "",
        "| Method | Pipe | Success | Median time [s] | Paper time [s] | Tip error [m] | Paper tip error [m] "
        "| Min. distance [m] | Axis-to-wall [m] | Paper min. distance [m] | Path min. clearance [m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary.values():
        paper = s["paper"] or (None, None, None)
        med = _fmt(s["median_time_s"], ".4g")
        if s["median_time_is_lower_bound"]:
            med = ">= " + med
        clear = s["median_final_min_clearance_m"]
        lines.append(
            f"| {s['label']} | {s['pipe']} | {s['successes']}/{s['runs']} | {med} | {_fmt(paper[0])} "
            f"| {_fmt(s['median_tip_error_m'], '.2e')} | {_fmt(paper[1], '.4e')} | {_fmt(clear, '.4f')} "
            f"| {_fmt(clear + radius if math.isfinite(clear) else math.nan, '.4f')} | {_fmt(paper[2])} "
            f"| {_fmt(s['median_path_min_clearance_m'], '.4f')} |")
    lines += [
        "",
        "Median time over all runs (a failed run counts with its elapsed time, so '>=' marks a median over "
        "runs that mostly failed: a lower bound). Tip error and distances: medians over successful runs. "
        "Min. distance: Coal clearance between the link capsules (radius "
        f"{radius:g} m) and the wall at the final configuration; axis-to-wall adds the capsule radius. "
        "The paper's minimum distances (0.0841 / 0.0793 m) exceed R - r = 0.075 m, the most any capsule "
        "surface can keep, so they cannot be capsule-to-wall distances. Path min. clearance: certified capsule "
        "clearance over the whole motion (hrmopt.certificate; the RRT path's straight segments and the SCA "
        "trajectory alike).",
        "",
        "## Speed ratios (median time of the slower method / median time of the faster one, this run)",
        "",
        "| Pipe | Optimize vs RRT | Optimize vs RRT + IK goals | Optimize vs RRT-Connect + IK goals "
        "| Optimize + SCA vs RRT-Connect + IK goals | Paper: Optimize vs RRT |",
        "|---|---|---|---|---|---|",
    ]
    keys = ("optimize_vs_rrt", "optimize_vs_rrt_ik", "optimize_vs_rrtconnect_ik", "optimize_sca_vs_rrtconnect_ik")
    for pipe, r in ratios.items():
        cells = [(">= " if r[k]["lower_bound"] else "") + _fmt(r[k]["ratio"], ".3g") for k in keys]
        lines.append(f"| {pipe} | " + " | ".join(cells) + f" | {_fmt(r['paper_optimize_vs_rrt'], '.3g')} |")
    req = result["requirement"]
    lines += ["", f"## Requirement: {'met' if req['met'] else 'NOT met'}", ""]
    lines += [f"- [{'x' if ok else ' '}] {name}" for name, ok in req["checks"].items()]
    lines += ["", f"Total benchmark time: {result['elapsed_s']:.1f} s.", ""]
    return "\n".join(lines)


def _figures(robot: HRM, pipes: dict[str, Pipe], rows: list[dict[str, Any]], out_dir: Path) -> list[str]:
    """Fig. 5-like PNG per pipe: the final configuration of each method (:func:`hrmopt.viz.plots.plot_robot_in_pipe`).

    Optimize and Optimize + SCA end in the same configuration: drawn once.
    """
    from ..viz.plots import plot_robot_in_pipe

    paths = []
    for name, pipe in pipes.items():
        qs, labels = [], []
        for method, label in METHODS.items():
            row = _pick_shown(rows, method, name)
            if row is None or method == "optimize_sca":
                continue
            if method == "optimize":
                label = "Optimize (= final state of Optimize + SCA)"
            if not row["success"]:
                label += f" (failed; closest state, tip {row['tip_error_m']:.2f} m off)"
            qs.append(np.asarray(row["q_final"]))
            labels.append(label)
        planar = bool(np.ptp(pipe.points(np.linspace(0.0, pipe.length_m, 50))[:, 2]) < 1e-9)
        out = plot_robot_in_pipe(robot, pipe, qs, out_dir / f"fig5_{name}.png", labels=labels,
                                 title=f"{name}: final configuration of each method (target s = 0.65 m)",
                                 elev_deg=90.0 if planar else 28.0, azim_deg=-90.0 if planar else -50.0)
        paths.append(str(out))
    return paths


def _pick_shown(rows: list[dict[str, Any]], method: str, pipe: str) -> dict[str, Any] | None:
    """The run shown in the figure: the successful run of median time, else the closest try."""
    rs = [r for r in rows if r["method"] == method and r["pipe"] == pipe and r.get("q_final") is not None]
    ok = sorted((r for r in rs if r["success"]), key=lambda r: r["time_s"])
    if ok:
        return ok[(len(ok) - 1) // 2]
    tried = [r for r in rs if r.get("tip_error_m") is not None and math.isfinite(r["tip_error_m"])]
    return min(tried, key=lambda r: r["tip_error_m"]) if tried else None


def run_table2(quick: bool, out_dir: Path, seeds: int | None = None, time_limit_s: float | None = None,
               progress: Callable[[str], None] = print, rrt: RRTOptions | None = None,
               robot: HRM | None = None) -> dict[str, Any]:
    """Run all five methods on both pipes and write ``table2.md``, ``table2.json``, ``fig5_<pipe>.png``.

    Args:
        quick: Quick mode (2 seeds, 12 s for the IK variants, 5 s for plain RRT) or
            full mode (5 seeds, 120 s), unless overridden.
        out_dir: Output directory (created).
        seeds: Seeds per RRT method (and repetitions of the Optimize methods).
        time_limit_s: Time limit of the RRT variants [s] (plain RRT: at most 5 s in quick mode).
        progress: Called with one line per run.
        rrt: Options of the OMPL runs (default: :class:`RRTOptions`, the peer's best settings).
        robot: The robot (default: the paper's); every row records it and its pipe.

    Returns:
        The JSON-ready result (config, runs, summary, ratios, requirement, files).
    """
    config = Table2Config.make(quick, seeds, time_limit_s, rrt)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    robot = robot if robot is not None else HRM.default()
    robot_spec = description_to_dict(robot.description)
    rows: list[dict[str, Any]] = []
    pipes: dict[str, Pipe] = {}
    setup: dict[str, Any] = {}

    def report(row: dict[str, Any]) -> None:
        rows.append({**row, "robot": robot_spec, "pipe_spec": pipes[row["pipe"]].to_dict()})
        run = f"{'rep' if row['method'].startswith('optimize') else 'seed'} {row['seed']}"
        progress(f"[{time.perf_counter() - t_start:7.1f} s] {row['pipe']} {row['label']:<24} {run}: "
                 f"{'ok  ' if row['success'] else 'FAIL'} {row['time_s']:8.3f} s  tip {_fmt(row.get('tip_error_m'), '.1e')} m"
                 f"  clearance {_fmt(row.get('final_min_clearance_m'), '.4f')} m  ({row.get('status', '')})")

    for name in config.pipes:
        pipe = pipes[name] = Pipe.load(name)
        problem = RRTProblem(robot, pipe, dict(config.target), config.rrt)
        planner = _compiled_planner(robot, pipe, config.rrt.d_safe, progress, t_start)
        _optimize_row(planner, problem.validator, dict(config.target), 0, with_sca=True)  # one-off set-up work
        for k in range(config.seeds):  # interleaved, so that the load of a shared machine hits every method alike
            report(_optimize_row(planner, problem.validator, dict(config.target), k, with_sca=False))
            report(_optimize_row(planner, problem.validator, dict(config.target), k, with_sca=True))
            for method in METHOD_LABELS:
                report(_rrt_row(problem, method, k + 1, config.limit_of(method)))
        setup = _setup(problem)
    elapsed = time.perf_counter() - t_start
    result: dict[str, Any] = {"config": _config_dict(config), "setup": setup, "runs": rows}
    result.update(summarize(rows, config))
    result["files"] = {"figures": _figures(robot, pipes, rows, out_dir)}
    result["elapsed_s"] = time.perf_counter() - t_start
    result["elapsed_runs_s"] = elapsed
    md = table_markdown(result)
    (out_dir / "table2.md").write_text(md)
    result["files"].update({"markdown": str(out_dir / "table2.md"), "json": str(out_dir / "table2.json")})
    (out_dir / "table2.json").write_text(json.dumps(_no_nan(result), indent=1, default=_json_default))
    return result


def _setup(problem: RRTProblem) -> dict[str, Any]:
    robot, opts, v = problem.robot, problem.options, problem.validator
    extent = float(np.linalg.norm(robot.q_upper - robot.q_lower))  # RealVectorStateSpace.getMaximumExtent()
    return {
        "start_rail_m": float(problem.q_start[0]), "rho_joint_m": problem.pipe.radius_m - v.d_safe,
        "link_radius_m": robot.link_radius_m, "motion_check": opts.motion_check, "motion_step_m": opts.motion_step_m,
        "max_extent": extent, "resolution": motion_resolution(robot, extent, opts.motion_step_m),
        "rrt_range_m": opts.rrt_range_m, "connect_range_m": opts.connect_range_m, "goal_bias": opts.goal_bias,
        "goal_tolerance_m": opts.goal_tolerance_m,
        "ik_pool_size": opts.ik_pool_size, "ik_attempts": opts.ik_attempts, "ik_seed_spread": opts.ik_seed_spread,
        "lipschitz_weights": lipschitz_weights(robot).tolist(), "validator_compiled": v.fast_path_compiled,
    }


def _motion_text(setup: dict[str, Any]) -> str:
    if setup["motion_check"] == "certified":
        return "StateValidator.motion_valid (continuous, certified)"
    return (f"OMPL's discrete motion validator every {setup['motion_step_m'] * 1e3:g} mm of link-point motion "
            f"(resolution {setup['resolution']:.3g})")


def _config_dict(config: Table2Config) -> dict[str, Any]:
    d = asdict(config)
    d["target"] = [list(t) for t in config.target]
    return d


def _no_nan(x: Any) -> Any:
    """NaN and inf become null (strict JSON)."""
    if isinstance(x, dict):
        return {k: _no_nan(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_no_nan(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    raise TypeError(type(x).__name__)


def run_bench_table2(quick: bool, out_dir: str, seeds: int | None = None, time_limit_s: float | None = None,
                     out: TextIO = sys.stdout, rrt: RRTOptions | None = None, robot: HRM | None = None) -> int:
    """CLI handler of ``hrmopt bench table2``: run, print progress and the table; 0 on completion.

    ``rrt`` overrides the options of the OMPL runs (``benchmarks/table2.py --motion-check``).

    Raises :class:`~hrmopt.errors.InputError` on invalid arguments and an
    :class:`~hrmopt.errors.HrmoptError` if the benchmark cannot run (e.g. OMPL missing), before
    anything is written. The requirement's outcome is in the table and the JSON, not in the exit code.
    """
    from .ompl_glue import import_ompl

    import_ompl()  # no table of failures without the peer

    def say(line: str) -> None:
        print(line, file=out, flush=True)

    result = run_table2(quick, Path(out_dir), seeds, time_limit_s, progress=say, rrt=rrt, robot=robot)
    say("")
    say(Path(result["files"]["markdown"]).read_text())
    say("wrote " + ", ".join([result["files"]["markdown"], result["files"]["json"], *result["files"]["figures"]]))
    return 0
