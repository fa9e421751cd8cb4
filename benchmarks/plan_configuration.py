"""Benchmark of the configuration NLP (Eq. 12): the public call, the SQP (default) vs Ipopt, per target.

For each pipe it prints the first call of the default planner (build + first
solve, the SQP in Python) and the time to compile the SQP to C (0 when it is
cached on disk: ``HRMOPT_CACHE=$(mktemp -d)`` measures it from scratch), then, per
reference target, the median wall time of ``plan_configuration(robot, pipe, target)``
(planner cached, warmed up, the SQP compiled) with the SQP and with
``solver="ipopt"``, their ratio and which solver answered; then the same on
random targets (median, p95, success rate).

    python benchmarks/plan_configuration.py [--repeats 21] [--n-random 50]
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import numpy as np

from hrmopt import HRM, Pipe, plan_configuration
from hrmopt.configuration import PlannerOptions, cached_planner

REFERENCE_S = (0.55, 0.65, 0.75)


def random_targets(rng: np.random.Generator, n: int) -> list[dict]:
    out = []
    for _ in range(n):
        r, ang = rng.uniform(0.0, 0.03), rng.uniform(0, 2 * math.pi)
        out.append({"s": float(rng.uniform(0.15, 0.72)), "offset": [r * math.cos(ang), r * math.sin(ang)]})
    return out


def timed_calls(robot: HRM, pipe: Pipe, target: dict, repeats: int, **options: object) -> tuple[np.ndarray, list]:
    """Wall times [s] of ``repeats`` public calls, and their results."""
    times, results = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        results.append(plan_configuration(robot, pipe, target, **options))
        times.append(time.perf_counter() - t0)
    return np.array(times), results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21, help="public calls per reference target and solver")
    ap.add_argument("--n-random", type=int, default=50, help="random feasible targets per pipe")
    args = ap.parse_args()
    robot = HRM.default()
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    medians: dict[str, list[float]] = {"sqp": [], "ipopt": []}
    for name in ("pipe1", "pipe2"):
        pipe = Pipe.load(name)
        t0 = time.perf_counter()
        first = plan_configuration(robot, pipe, {"s": REFERENCE_S[0]})
        first_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        compiled = cached_planner(robot, pipe, PlannerOptions(solver="sqp")).compile_sqp(wait=True)
        compile_s = time.perf_counter() - t0
        print(f"{name}: first call {first_s * 1e3:.0f} ms (build + solve, {first.solver}, in Python); "
              f"SQP compiled to C: {compiled} ({compile_s:.1f} s, 0 if cached)")
        for s in REFERENCE_S:
            tgt = {"s": s}
            for solver in ("sqp", "ipopt"):
                timed_calls(robot, pipe, tgt, 2, solver=solver)  # warm-up: planner built, first solves done
            t_sqp, r_sqp = timed_calls(robot, pipe, tgt, args.repeats, solver="sqp")
            t_ipopt, r_ipopt = timed_calls(robot, pipe, tgt, args.repeats, solver="ipopt")
            m_sqp, m_ipopt = float(np.median(t_sqp)), float(np.median(t_ipopt))
            medians["sqp"].append(m_sqp)
            medians["ipopt"].append(m_ipopt)
            solvers = sorted({r.solver for r in r_sqp})
            print(f"  s = {s:.2f}: median SQP {m_sqp * 1e3:6.2f} ms ({'/'.join(solvers)}, {r_sqp[-1].iterations} it)  "
                  f"Ipopt {m_ipopt * 1e3:6.2f} ms ({r_ipopt[-1].iterations} it)  ratio {m_ipopt / m_sqp:4.1f}x  "
                  f"objective gap {r_sqp[-1].objective - r_ipopt[-1].objective:+.1e}")
        for solver in ("sqp", "ipopt"):
            times, ok, used = [], [], []
            for tgt in random_targets(np.random.default_rng(0), args.n_random):
                dt, (res,) = timed_calls(robot, pipe, tgt, 1, solver=solver)
                times.append(dt[0])
                ok.append(res.success)
                used.append(res.solver == solver)
            t = np.array(times) * 1e3
            print(f"  random targets ({args.n_random}), {solver:5}: median {np.median(t):6.2f} ms  "
                  f"p95 {np.percentile(t, 95):6.2f} ms  success {100 * np.mean(ok):5.1f} %  "
                  f"answered by {solver}: {100 * np.mean(used):5.1f} %")
    m_sqp, m_ipopt = np.median(medians["sqp"]), np.median(medians["ipopt"])
    print(f"six reference targets: median of the medians SQP {m_sqp * 1e3:.2f} ms, Ipopt {m_ipopt * 1e3:.2f} ms, "
          f"ratio {m_ipopt / m_sqp:.1f}x; worst SQP median {max(medians['sqp']) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
