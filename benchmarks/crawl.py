"""Benchmark of the SCA insertion: generation and verification time, paper's shift vs follow-the-leader.

For the six reference targets and both modes: min Coal clearance, max joint
deviation from the head's path, duration, the median trajectory generation
time (``crawl_in`` with ``verify=False``) and the median ``crawl_in`` with
verification. Then the median whole ``plan_insertion`` (configuration + crawl +
verification, default ``auto`` mode) per target, and the same figures for a
16-joint robot in a longer pipe against the 8-joint robot at pipe1 s = 0.65.

``--fit-study``: instead, the continuous crawl on 30 targets (the reference
ones and 24 seeded random ones with offsets) for several trust regions and
iteration counts of the chain fit (:class:`hrmopt.crawl.chain_fit.ChainFitter`).

    python benchmarks/crawl.py [--repeats 7] [--fit-study]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np

from hrmopt import HRM, ConfigurationPlanner, CrawlOptions, CrawlResult, Pipe, RobotDescription, crawl_in, plan_insertion
from hrmopt.crawl.backbone import Backbone
from hrmopt.crawl.chain_fit import fitter_for

REFERENCE = [(name, s) for name in ("pipe1", "pipe2") for s in (0.55, 0.65, 0.75)]
#: The 16-joint case: a 1.6 m arm, a rail long enough to start it outside, a pipe and target 0.65 m deeper.
LONG_PIPE = {"name": "pipe1_long", "radius": 0.1, "segments": [
    {"straight": 0.25}, {"bend": {"angle_deg": 90, "radius": 0.2, "plane_deg": 0}}, {"straight": 1.2}]}
LONG_TARGET_S = 1.3


def median_ms(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall and CPU (this process) time of ``fn()`` over ``repeats`` calls after one warm-up [ms].

    On a shared machine the wall time includes waiting for a core; the CPU time does not.
    """
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)) * 1e3, float(np.median(cpu)) * 1e3


def ms(t: tuple[float, ...]) -> str:
    """``wall (cpu)`` of a :func:`median_ms` result."""
    return f"{t[0]:.2f} ({t[1]:.2f})"


def insertion_figures(robot: HRM, pipe: Pipe, planner: ConfigurationPlanner, s: float,
                      repeats: int) -> tuple[tuple[float, float], tuple[float, float], CrawlResult]:
    """(generation, plan_insertion) median (wall, CPU) ms and the verified insertion of one target."""
    plan = plan_insertion(robot, pipe, {"s": s}, planner=planner)
    assert plan.success and plan.insertion is not None
    q = plan.configuration.q
    gen = median_ms(lambda: crawl_in(robot, pipe, q, CrawlOptions(verify=False)), repeats)
    total = median_ms(lambda: plan_insertion(robot, pipe, {"s": s}, planner=planner), repeats)
    return gen, total, plan.insertion


def fit_study(robot: HRM, pipes: dict[str, Pipe], planners: dict[str, ConfigurationPlanner], repeats: int) -> None:
    """Crawl quality and generation time against the chain fit's trust region and iterations."""
    rng = np.random.default_rng(3)
    targets = []
    for name in pipes:
        for s in [0.55, 0.65, 0.75, *rng.uniform(0.4, 0.72, 12)]:
            r, ang = rng.uniform(0.0, 0.03), rng.uniform(0.0, 2 * math.pi)
            config = planners[name].solve({"s": float(s), "offset": [r * math.cos(ang), r * math.sin(ang)]})
            if config.success:
                targets.append((name, config.q))
    fitter = fitter_for(robot)
    defaults = fitter.max_step_rad, fitter.iterations
    print(f"{len(targets)} targets; head = largest distance of the tip from its path over all samples")
    print(f"{'trust':>7} {'iter':>4} {'verified':>8} {'min clear':>9} {'max dev':>8} {'mean dev':>8} "
          f"{'max head':>8} {'mean head':>9} {'max joint speed':>15} {'generate':>9}")
    for trust, iterations in ((0.05, 2), (0.05, 4), (0.05, 6), (0.05, 30), (0.1, 3), (0.1, 4), (0.1, 30)):
        fitter.max_step_rad, fitter.iterations = trust, iterations
        rows = []
        for name, q in targets:
            res = crawl_in(robot, pipes[name], q, CrawlOptions(mode="continuous"))
            rep = res.report
            assert rep is not None
            head = Backbone.of(robot, q).distances(robot.link_ends_batch(res.trajectory.q)[:, -1]).max()
            rows.append((res.success, rep.min_clearance_m, rep.max_path_deviation_m, head, rep.max_joint_speed_rad_s))
        pipe, q = pipes[targets[1][0]], targets[1][1]  # pipe1 s = 0.65
        fast = CrawlOptions(mode="continuous", verify=False)
        gen, _ = median_ms(lambda: crawl_in(robot, pipe, q, fast), repeats)  # noqa: B023 (called here)
        a = np.array(rows)
        print(f"{trust:7.2f} {iterations:4d} {int(a[:, 0].sum()):8d} {a[:, 1].min() * 1e3:6.2f} mm {a[:, 2].max() * 1e3:5.2f} mm "
              f"{a[:, 2].mean() * 1e3:5.2f} mm {a[:, 3].max() * 1e3:5.2f} mm {a[:, 3].mean() * 1e3:6.2f} mm "
              f"{a[:, 4].max():9.2f} rad/s {gen:6.2f} ms")
    fitter.max_step_rad, fitter.iterations = defaults


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--fit-study", action="store_true", help="quality against the chain fit's settings")
    args = ap.parse_args()
    robot = HRM.default()
    pipes = {n: Pipe.load(n) for n in ("pipe1", "pipe2")}
    planners = {n: ConfigurationPlanner(robot, p) for n, p in pipes.items()}
    for planner in planners.values():  # set-up, not timed: the SQP's C (once per machine, cached)
        planner.compile_sqp(wait=True)
    if args.fit_study:
        fit_study(robot, pipes, planners, args.repeats)
        return
    print("times: median wall (CPU) [ms]; generate = crawl_in(verify=False), +verify = crawl_in")
    print(f"{'target':12} {'mode':10} {'clearance':>10} {'deviation':>10} {'duration':>9} {'generate':>14} {'+verify':>14}")
    for name, s in REFERENCE:
        q = planners[name].solve({"s": s}).q
        for mode in ("paper", "continuous"):
            pipe, fast, verified = pipes[name], CrawlOptions(mode=mode, verify=False), CrawlOptions(mode=mode)
            gen = median_ms(lambda: crawl_in(robot, pipe, q, fast), args.repeats)  # noqa: B023 (called here)
            full = median_ms(lambda: crawl_in(robot, pipe, q, verified), args.repeats)  # noqa: B023
            rep = crawl_in(robot, pipe, q, verified).report
            assert rep is not None
            print(f"{name} s={s:.2f} {mode:10} {rep.min_clearance_m * 1e3:7.2f} mm {rep.max_path_deviation_m * 1e3:7.2f} mm "
                  f"{rep.duration_s:7.2f} s {ms(gen):>14} {ms(full):>14}")
    print()
    print("auto mode; plan_insertion = configuration + crawl + verification")
    print(f"{'target':12} {'generate':>14} {'plan_insertion':>16}")
    gens, totals = [], []
    for name, s in REFERENCE:
        gen, total, _ = insertion_figures(robot, pipes[name], planners[name], s, args.repeats)
        gens.append(gen)
        totals.append(total)
        print(f"{name} s={s:.2f} {ms(gen):>14} {ms(total):>16}")
    print(f"median       {ms(tuple(np.median(gens, axis=0))):>14} {ms(tuple(np.median(totals, axis=0))):>16}")
    print()
    robot16 = HRM(RobotDescription(n_joints=16, rail_lower_m=-2.4))
    pipe16 = Pipe.from_dict(LONG_PIPE)
    planner16 = ConfigurationPlanner(robot16, pipe16)
    planner16.compile_sqp(wait=True)
    rows = {8: insertion_figures(robot, pipes["pipe1"], planners["pipe1"], 0.65, args.repeats),
            16: insertion_figures(robot16, pipe16, planner16, LONG_TARGET_S, args.repeats)}
    for n, (gen, total, ins) in rows.items():
        rep = ins.report
        assert rep is not None
        target = "pipe1 s=0.65" if n == 8 else f"{pipe16.name} s={LONG_TARGET_S}"
        print(f"{n:2d} joints, {target}: generate {ms(gen)} ms, plan_insertion {ms(total)} ms "
              f"({ins.trajectory.meta['mode']}, {len(ins.trajectory.t_s)} samples, clearance "
              f"{rep.min_clearance_m * 1e3:.2f} mm, deviation {rep.max_path_deviation_m * 1e3:.2f} mm)")
    (g16, t16, _), (g8, t8, _) = rows[16], rows[8]
    print(f"16 / 8 joints: generate {g16[0] / g8[0]:.2f}x ({g16[1] / g8[1]:.2f}x CPU), "
          f"plan_insertion {t16[0] / t8[0]:.2f}x ({t16[1] / t8[1]:.2f}x CPU)")


if __name__ == "__main__":
    main()
