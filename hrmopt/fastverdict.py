"""The verdict of :meth:`hrmopt.validity.StateValidator.is_valid` as compiled CasADi functions of ``q``.

Forward kinematics, then the centerline distances of the link ends, of interior points per link
and of the joint centres, with the certifier's formulas (:mod:`hrmopt.fastclearance`), folded
into one number: -2 outside the limits, -1 invalid, +1 valid, 0 undecided (the rules are in
:mod:`hrmopt.validity`). A daemon thread compiles the functions to C (:mod:`hrmopt.codegen`,
cached on disk); until then they run interpreted, with the same verdicts. This module also has
the small helpers for calling such functions on many configurations with few copies: a chunked
map over row-major arrays and a call buffer bound to fixed arrays.
"""

from __future__ import annotations

import functools
import logging
import math
import threading
from typing import Any

import casadi as ca
import numpy as np

from .certificate import Certifier
from .codegen import compiled_function
from .fastclearance import ROUNDING_M, centerline_squared_distances_sx, larger, largest, smaller, symbolic_link_ends
from .pipe import Pipe
from .robot import HRM

log = logging.getLogger(__name__)

#: Configurations per call of the chunked verdict.
BATCH_CHUNK = 1024
#: Verdicts: outside the limits (or non-finite), invalid, undecided, valid.
OUTSIDE, INVALID, UNDECIDED, VALID = -2.0, -1.0, 0.0, 1.0
#: Parts each link axis is split into by the first stage (more parts: fewer states left undecided, slower C).
FAST_PARTS_PER_LINK = 4
#: Parts per link of the second stage, for the configurations the first leaves undecided.
FINE_PARTS_PER_LINK = 16


def chunked(fn: ca.Function, nq: int, size: int, name: str) -> ca.Function:
    """``fn`` mapped over ``size`` configurations: one flat row-major (size, nq) input, a row-major output."""
    flat = ca.MX.sym("Q", nq * size)
    mapped = fn.map(size)(ca.reshape(flat, nq, size))
    return ca.Function(name, [flat], [ca.reshape(mapped, -1, 1)])


class BackgroundCompiled:
    """CasADi functions handed out interpreted until a daemon thread has compiled them all to C."""

    def __init__(self, functions: tuple[ca.Function, ...], name: str) -> None:
        self.interpreted = functions
        self._functions = functions
        self.generation = 0
        self._done = threading.Event()
        self._lock = threading.Lock()
        threading.Thread(target=self._compile, name=f"hrmopt-compile-{name}", daemon=True).start()

    def _compile(self) -> None:
        try:
            compiled = tuple(compiled_function(fn) for fn in self.interpreted)
            if all(fn.class_name() == "External" for fn in compiled):
                with self._lock:
                    self._functions, self.generation = compiled, 1
        except Exception as exc:  # noqa: BLE001 - the interpreted functions stay in use
            log.warning("compiling %s failed (%s); staying interpreted", self.interpreted[0].name(), exc)
        finally:
            self._done.set()

    def current(self) -> tuple[int, tuple[ca.Function, ...]]:
        """(generation: 0 interpreted, 1 compiled; the functions)."""
        with self._lock:
            return self.generation, self._functions

    def wait(self, timeout_s: float | None) -> bool:
        """Block until the compile finished (at most ``timeout_s``); True if compiled."""
        self._done.wait(timeout_s)
        return self.generation > 0


def run_chunked(bound: BoundFunction, qs: np.ndarray, width: int) -> np.ndarray:
    """A chunk function over all rows of ``qs`` (C-contiguous), row-major (len(qs), width) result."""
    size = len(bound.res) // width
    n = len(qs)
    out = np.empty((n, width))
    full = n - n % size
    for i in range(0, full, size):  # the buffers point into the caller's arrays: no copies
        bound.buffer.set_arg(0, qs[i:i + size].data)
        bound.buffer.set_res(0, out[i:i + size].data)
        bound.trigger()
    bound.buffer.set_arg(0, bound.arg.data)
    bound.buffer.set_res(0, bound.res.data)
    if full < n:
        bound.arg.reshape(size, -1)[:n - full] = qs[full:]
        bound.trigger()
        out[full:] = bound.res.reshape(size, width)[:n - full]
    return out


class BoundFunction:
    """A CasADi function with a low-overhead call buffer bound to fixed input and output arrays."""

    def __init__(self, fn: ca.Function) -> None:
        self.arg = np.zeros(fn.nnz_in(0))
        self.res = np.zeros(fn.nnz_out(0))
        self.buffer: Any
        self.buffer, self.trigger = fn.buffer()
        self.buffer.set_arg(0, self.arg.data)
        self.buffer.set_res(0, self.res.data)
        self.function = fn  # keeps the function alive as long as its buffer


def _all(conditions: list[ca.SX]) -> ca.SX:
    return functools.reduce(ca.logic_and, conditions)


class FastVerdict:
    """The fast path of one (robot, pipe, d_safe, tolerance): CasADi functions, compiled in the background.

    ``coarse(q)`` is the verdict built symbolically from forward kinematics and the centerline
    distances of the link ends, of ``parts - 1`` interior points per link and of the joint
    centres; ``chunk`` maps it over :data:`BATCH_CHUNK` configurations (one flat input, a
    row-major ``(BATCH_CHUNK, nq)`` array); ``fine(q)`` is the same
    verdict with ``fine_parts`` parts per link, for the configurations ``coarse`` leaves
    undecided. A daemon thread compiles the three to C (:func:`hrmopt.codegen.compiled_function`,
    cached on disk); :meth:`current` hands out the interpreted functions until then.
    """

    def __init__(self, robot: HRM, pipe: Pipe, d_safe: float, tolerance_m: float,
                 parts: int = FAST_PARTS_PER_LINK, fine_parts: int = FINE_PARTS_PER_LINK) -> None:
        self.robot, self.pipe, self.d_safe = robot, pipe, d_safe
        self.kappa_per_m = Certifier(robot, pipe, tolerance_m).kappa_per_m
        ends0 = robot.link_ends_batch(robot.q_straight()[None])[0]
        self.length_m = float(np.linalg.norm(np.diff(ends0, axis=0), axis=1).max())
        self.offset_m = robot.link_radius_m + pipe.wall_tolerance_m  # the certificate's capsule offset
        self.accept_m = tolerance_m / 2.0 + ROUNDING_M
        name = f"validity_{pipe.name}".replace("-", "_")
        name = name if name.isidentifier() else "validity"
        coarse, self.sag_m = self._verdict(parts, name)
        fine, self.fine_sag_m = self._verdict(max(parts, fine_parts), f"{name}_fine")
        chunk = chunked(coarse, robot.nq, BATCH_CHUNK, f"{name}_chunk")  # row-major (BATCH_CHUNK, nq) in one vector
        self._background = BackgroundCompiled((coarse, chunk, fine), name)
        self.interpreted = self._background.interpreted

    @property
    def generation(self) -> int:
        """0 while interpreted, 1 once compiled."""
        return self._background.generation

    def _verdict(self, parts: int, name: str) -> tuple[ca.Function, float]:
        """The verdict function with ``parts`` parts per link (or more, see below), and its sag bound [m]."""
        robot, pipe = self.robot, self.pipe
        parts = max(parts, math.ceil(self.length_m / (2.0 * self.offset_m)))  # the sag bound needs h / 2 <= offset
        h = self.length_m / parts
        sag = self.kappa_per_m * h * h / 8.0
        q = ca.SX.sym("q", robot.nq)
        ends = symbolic_link_ends(robot, q)
        fractions = [k / parts for k in range(1, parts)]
        inner = ca.horzcat(*[ends[:, j] + f * (ends[:, j + 1] - ends[:, j])
                             for j in range(robot.n_joints) for f in fractions])
        d2_ends = centerline_squared_distances_sx(pipe, ends)
        d2_joints = largest(d2_ends[1:])  # sqrt is monotone: the largest distance is the root of the largest square
        d2_links = larger(d2_joints, larger(d2_ends[0], largest(centerline_squared_distances_sx(pipe, inner))))
        capsule = pipe.radius_m - self.offset_m - ca.sqrt(larger(d2_links, 0.0))
        joints = pipe.radius_m - self.d_safe - ca.sqrt(larger(d2_joints, 0.0))
        lo, hi = robot.q_lower - 1e-9, robot.q_upper + 1e-9  # the test of HRM.within_limits (false for NaN)
        inside = _all([ca.logic_and(q[i] >= lo[i], q[i] <= hi[i]) for i in range(robot.nq)])
        verdict = ca.if_else(
            ca.logic_not(inside), OUTSIDE,
            ca.if_else(smaller(capsule, joints) < -ROUNDING_M, INVALID,
                       ca.if_else(ca.logic_and(capsule >= self.accept_m + sag, joints >= self.accept_m),
                                  VALID, UNDECIDED)))
        return ca.Function(name, [q], [verdict], {"cse": True}), sag

    def current(self) -> tuple[int, tuple[ca.Function, ...]]:
        """(generation: 0 interpreted, 1 compiled; the coarse, chunk and fine functions)."""
        return self._background.current()

    def wait(self, timeout_s: float | None) -> bool:
        """Block until the compile finished (at most ``timeout_s``); True if compiled."""
        return self._background.wait(timeout_s)


@functools.lru_cache(maxsize=16)
def verdict_functions(robot: HRM, pipe: Pipe, d_safe: float, tolerance_m: float) -> FastVerdict:
    """The fast path of a robot, pipe and rule, built once (kept for the 16 most recent)."""
    return FastVerdict(robot, pipe, d_safe, tolerance_m)
