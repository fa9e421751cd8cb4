#!/usr/bin/env python
"""Benchmark of StateValidator: single-state and batch validity, fast path vs the certifier.

Per pipe, on N configurations (half uniform within the limits, half near a planned
configuration, where states are close to the wall): median time per state of

* ``is_valid(q)`` with a list ``q`` (what an OMPL callback passes), compiled fast path;
* ``is_valid`` decided by the certifier alone (``clearance(q) >= 0``), the numpy path;
* ``valid_batch(Q)`` (verdicts) and ``batch(Q)`` (signed clearances, the C of
  ``hrmopt/fastclearance.c``) for the N states at once;

the share of states the verdict leaves undecided (for the certifier) and the share
for which ``batch`` bisects a link through the wall; then the whole-call time of ``batch`` and of the certifier for a few states. Medians over
``--repeats`` runs of the wall time and of this process's CPU time (which a
shared, loaded machine inflates less); compare ratios measured together.

    python benchmarks/validity.py [--n 10000] [--repeats 5] [--d-safe 0.03]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable

import numpy as np

from hrmopt import HRM, Pipe, StateValidator, plan_configuration


def states(robot: HRM, pipe: Pipe, n: int, seed: int = 0) -> np.ndarray:
    """Half uniform within the limits, half near the planned configuration for s = 0.65 m."""
    rng = np.random.default_rng(seed)
    qs = rng.uniform(robot.q_lower, robot.q_upper, (n, robot.nq))
    q_plan = plan_configuration(robot, pipe, {"s": 0.65}).q
    qs[: n // 2] = np.clip(q_plan + rng.normal(0.0, 0.02, (n // 2, robot.nq)), robot.q_lower, robot.q_upper)
    return qs


def per_state_us(run: Callable[[], object], count: int, repeats: int) -> tuple[float, float]:
    """Medians over ``repeats`` of the wall and CPU time of ``run()``, divided by ``count`` [us]."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run()
        wall.append((time.perf_counter() - t0) / count * 1e6)
        cpu.append((time.process_time() - c0) / count * 1e6)
    return statistics.median(wall), statistics.median(cpu)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=10_000, help="configurations per pipe (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions of each timing (default: %(default)s)")
    parser.add_argument("--d-safe", type=float, default=0.03, help="joint-centre rule [m] (default: %(default)s)")
    args = parser.parse_args(argv)
    robot = HRM.default()
    print("median time per state [us], wall / CPU")
    print(f"{'pipe':6} {'is_valid':>13} {'certifier':>15} {'ratio':>6} {'valid_batch':>13} {'batch':>13} "
          f"{'undecided':>10} {'refined':>9} {'valid':>6}")
    for name in ("pipe1", "pipe2"):
        pipe = Pipe.load(name)
        validator = StateValidator(robot, pipe, d_safe=args.d_safe)
        t0 = time.perf_counter()
        compiled = validator.wait_compiled(300.0)
        wait_s = time.perf_counter() - t0
        qs = states(robot, pipe, args.n)
        lists = qs.tolist()
        single = per_state_us(lambda v=validator, xs=lists: [v.is_valid(q) for q in xs], len(lists), args.repeats)
        few = qs[:: max(1, len(qs) // 200)]
        exact = per_state_us(lambda v=validator, xs=few: [v.clearance(q) >= 0.0 for q in xs], len(few), args.repeats)
        batch_valid = per_state_us(lambda v=validator, xs=qs: v.valid_batch(xs), len(qs), args.repeats)
        batch_exact = per_state_us(lambda v=validator, xs=qs: v.batch(xs), len(qs), max(1, args.repeats // 2))
        undecided = float(np.mean(validator.fast_verdicts(qs) == 0.0))
        valid = float(np.mean(validator.valid_batch(qs)))
        refined = float(np.mean(validator._clearance().refined(qs)))  # batch's share with a bisected link
        cells = [f"{w:6.2f} /{c:6.2f}" for w, c in (single, exact, batch_valid, batch_exact)]
        print(f"{name:6} {cells[0]:>13} {cells[1]:>15} {exact[1] / single[1]:6.0f} {cells[2]:>13} {cells[3]:>13} "
              f"{undecided:10.3%} {refined:9.2%} {valid:6.1%}   (compiled: {compiled}, waited {wait_s:.1f} s)")
        crossover(validator, qs, args.repeats)
    return 0


def crossover(validator: StateValidator, qs: np.ndarray, repeats: int) -> None:
    """Whole-call time of ``batch`` (its C) against the certifier for small batches."""
    parts = []
    for n in (1, 16, 64, 256, 1024):
        few = qs[:n]
        compiled = per_state_us(lambda xs=few: validator.batch(xs), 1, repeats)[0] / 1e3
        certifier = per_state_us(lambda xs=few: validator.certifier.configuration_bounds(xs), 1, repeats)[0] / 1e3
        parts.append(f"N={n}: {compiled:.3f} / {certifier:.2f}")
    print(f"       batch of N states, batch / certifier [ms]: {', '.join(parts)}")


if __name__ == "__main__":
    raise SystemExit(main())
