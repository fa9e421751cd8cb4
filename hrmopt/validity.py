"""State and motion validity for other planners (OMPL, sampling planners, your own).

:class:`StateValidator` answers the questions a sampling planner asks, with the
geometry of the clearance certificate (:mod:`hrmopt.certificate`):

* a configuration is **valid** when it is inside the joint and rail limits, every
  link capsule clears the wall, and every joint centre ``P_2 .. P_(n+1)`` lies
  within ``R - d_safe`` of the (extended) centerline (the rule of the paper's Eq. 12);
* :meth:`StateValidator.clearance` is the signed margin of the last two rules
  (the smaller of the capsule clearance and the joint-centre margin, metres), a
  certified lower bound within ``tolerance_m`` of the exact value;
* :meth:`StateValidator.motion_valid` checks the straight motion between two
  configurations continuously (not at a resolution), as the certificate does.

Fast path. The certifier is numpy and costs a fraction of a millisecond per call,
too slow for a planner's per-state callback. :meth:`StateValidator.is_valid` and
:meth:`StateValidator.valid_batch` first evaluate a CasADi function of ``q``
compiled to C (:mod:`hrmopt.fastverdict`; cached on disk, compiled by a background
thread and interpreted until then): forward kinematics, then the centerline
distance of the link ends, of ``FAST_PARTS_PER_LINK - 1`` interior points per
link and of the joint centres, with the certifier's formulas. Its verdict is

* **invalid** if a link point or a joint centre is closer to the wall than allowed
  (by more than :data:`ROUNDING_M`): the certified clearance, a lower bound, is then < 0 too;
* **valid** if every evaluated point clears the wall by more than the sag bound
  between two of them (``kappa h^2 / 8``, the certificate's curvature bound for
  ``h`` = link length / parts) plus ``tolerance_m / 2`` (where the certifier may stop
  refining below the true minimum) plus :data:`ROUNDING_M`, and every joint centre
  by the last two: the certified clearance is then >= 0;
* **undecided** otherwise (a fraction of a percent of random states): the same test with
  ``FINE_PARTS_PER_LINK - 1`` interior points per link decides, or (0.02 % of random
  states) the certifier.

So the answers are the certifier's, at a few microseconds per state.

Values. :meth:`StateValidator.batch` computes the certifier's value (within
``tolerance_m``) in hand-written C (:mod:`hrmopt.fastclearance`, about 2 us per state);
until that C is compiled, the certifier computes them.

Example (OMPL): see ``examples/ompl_state_validator.py``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from .certificate import TOLERANCE_M, Certifier, ClearanceCertificate
from .errors import InputError, real_array
from .fastclearance import ROUNDING_M, FastClearance
from .fastverdict import INVALID, UNDECIDED, VALID, BoundFunction, FastVerdict, run_chunked, verdict_functions
from .pipe import Pipe
from .robot import HRM

#: One configuration: an array or a sequence of nq numbers ``[rail_m, angles_rad...]``.
State = np.ndarray | Sequence[float]

class StateValidator:
    """Validity of configurations and straight motions of ``robot`` in ``pipe``.

    :meth:`is_valid` and :meth:`valid_batch` take the fast path (module docstring): a
    few microseconds per configuration once its C code is compiled, the same verdict as
    the certifier. :meth:`batch` computes the certifier's values in C (about 2 us per
    state once compiled). The other calls use the certifier directly. Not thread-safe
    (one validator per thread).

    Args:
        robot: The HRM.
        pipe: The pipe.
        d_safe: Joint centres stay within ``R - d_safe`` of the centerline [m] (Eq. 12); 0 disables the rule.
        tolerance_m: Accuracy of the certified clearance [m].
    """

    def __init__(self, robot: HRM, pipe: Pipe, d_safe: float = 0.03, tolerance_m: float = TOLERANCE_M) -> None:
        if not (isinstance(d_safe, (int, float)) and math.isfinite(d_safe) and 0.0 <= d_safe < pipe.radius_m):
            raise InputError("d_safe", d_safe, f"a distance in [0, {pipe.radius_m}) m (the pipe radius)")
        self.robot, self.pipe, self.d_safe = robot, pipe, float(d_safe)
        self.certifier = Certifier(robot, pipe, tolerance_m, joint_margin_m=self.d_safe)
        self._fast: FastVerdict | None = None
        self._values: FastClearance | None = None
        self._generation = -1
        self._bound: tuple[BoundFunction, BoundFunction, BoundFunction] | None = None

    # ------------------------------------------------------------ input checks
    def _state(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        arr = real_array(name, q, f"{self.robot.nq} real numbers [rail_m, {self.robot.n_joints} angles_rad]")
        if arr.shape != (self.robot.nq,):
            raise InputError(name, np.shape(q), f"shape ({self.robot.nq},): [rail_m, {self.robot.n_joints} angles_rad]")
        if not np.all(np.isfinite(arr)):
            raise InputError(name, arr.tolist(), "finite numbers (no NaN or inf)")
        return arr

    def _states(self, q_batch: np.ndarray) -> np.ndarray:
        arr = real_array("Q", q_batch, f"an (N, {self.robot.nq}) array of real numbers", shown=type(q_batch).__name__)
        if arr.ndim != 2 or arr.shape[1] != self.robot.nq:
            raise InputError("Q", np.shape(q_batch), f"shape (N, {self.robot.nq})")
        bad = ~np.all(np.isfinite(arr), axis=1)
        if bad.any():
            raise InputError(f"Q[{int(np.argmax(bad))}]", "non-finite values", "finite numbers (no NaN or inf)")
        return arr

    # ------------------------------------------------------------ fast path
    @property
    def fast_margins_m(self) -> tuple[float, float]:
        """(link-axis points, joint centres): clearances [m] beyond which the fast path decides alone.

        The certifier's value may sit ``tolerance_m / 2`` below the true minimum (it stops refining
        there), so a state is accepted only if every element clears the wall by more than that plus
        :data:`ROUNDING_M`; between two evaluated points ``h`` apart on a link axis the clearance
        may also sag by ``kappa h^2 / 8`` (the curvature bound of :mod:`hrmopt.certificate`), with
        ``h`` the link length over :data:`hrmopt.fastverdict.FINE_PARTS_PER_LINK` in the second stage.
        """
        fast = self._functions()
        return fast.accept_m + fast.fine_sag_m, fast.accept_m

    def _functions(self) -> FastVerdict:
        if self._fast is None:
            self._fast = verdict_functions(self.robot, self.pipe, self.d_safe, self.certifier.tolerance_m)
        return self._fast

    def _bind(self) -> tuple[BoundFunction, BoundFunction, BoundFunction]:
        """Buffers of the current fast functions (the compiled ones once they are loaded)."""
        generation, functions = self._functions().current()
        if generation != self._generation or self._bound is None:
            self._bound = (BoundFunction(functions[0]), BoundFunction(functions[1]), BoundFunction(functions[2]))
            self._generation = generation
        return self._bound

    @property
    def fast_path_compiled(self) -> bool:
        """True once the fast path and :meth:`batch` run compiled C.

        Before that the fast path runs interpreted CasADi functions and :meth:`batch` asks the certifier.
        """
        return self._functions().current()[0] > 0 and self._clearance().is_compiled

    def wait_compiled(self, timeout_s: float | None = None) -> bool:
        """Wait (at most ``timeout_s``) for the fast path's C code; True if it is compiled.

        Compiling takes seconds once per machine (the libraries are cached, :mod:`hrmopt.codegen`);
        until then the fast path is interpreted, with the same verdicts, more slowly, and
        :meth:`batch` is the certifier's (the same values within ``tolerance_m``, 5-10x slower).
        """
        fast = self._functions().wait(timeout_s)
        return self._clearance().native.wait(timeout_s) and fast

    def fast_verdict(self, q: State) -> float:
        """The fast path's verdict on ``q``: -2 outside the limits, -1 invalid, +1 valid, 0 undecided.

        Undecided configurations (an element within :attr:`fast_margins_m` of its bound, none
        beyond it) need the certifier. Malformed input (wrong shape) is reported as undecided,
        non-finite values as outside.
        """
        fast = self._fast if self._fast is not None else self._functions()
        bound = self._bound
        if bound is None or self._generation != fast.generation:
            bound = self._bind()
        coarse = bound[0]
        try:
            if len(q) != self.robot.nq or (isinstance(q, np.ndarray) and q.dtype.kind not in "biuf"):
                return UNDECIDED  # the certifier path's checks name the problem
            coarse.arg[:] = q
        except (TypeError, ValueError):
            return UNDECIDED
        coarse.trigger()
        verdict = coarse.res[0]
        if verdict == UNDECIDED:
            fine = bound[2]
            fine.arg[:] = coarse.arg
            fine.trigger()
            verdict = fine.res[0]
        return float(verdict)

    def fast_verdicts(self, q_batch: np.ndarray) -> np.ndarray:
        """:meth:`fast_verdict` of each configuration of an (N, nq) array, shape (N,)."""
        qs = np.ascontiguousarray(self._states(q_batch))
        _, chunk, fine = self._bind()
        out = run_chunked(chunk, qs, 1)[:, 0]
        for k in np.flatnonzero(out == UNDECIDED):  # the second stage, one by one (a fraction of a percent)
            fine.arg[:] = qs[k]
            fine.trigger()
            out[k] = fine.res[0]
        return out

    # ------------------------------------------------------------ states
    def batch(self, q_batch: np.ndarray) -> np.ndarray:
        """Signed clearance of each configuration of an (N, nq) array [m], shape (N,).

        The certifier's value (a certified lower bound within ``tolerance_m`` of the exact one),
        computed in C in two stages (:mod:`hrmopt.fastclearance`, about 2 us per state), with the
        certifier's branch and bound, also in C, for links through the wall. Until the C is compiled
        (seconds, once per machine, in the background; :meth:`wait_compiled`) the certifier computes
        every state.
        """
        qs = self._states(q_batch)
        if not len(qs):
            return np.empty(0)
        return self._clearance().values(qs)

    def _clearance(self) -> FastClearance:
        if self._values is None:
            self._values = _fast_clearance(self.robot, self.pipe, self.d_safe, self.certifier.tolerance_m)
        return self._values

    def clearance(self, q: State) -> float:
        """Signed clearance of one configuration [m]: < 0 means a capsule or a joint centre is too close.

        The certifier itself, whose sign :meth:`is_valid` reports; :meth:`batch` computes the same
        value within ``tolerance_m`` 35-45x faster for one state (``batch(q[None])[0]``;
        ``benchmarks/validity.py``).
        """
        return float(self.certifier.configuration_bounds(self._state(q)[None]).min())

    def within_limits(self, q: State) -> bool:
        """True if ``q`` is inside the joint and rail limits."""
        return self.robot.within_limits(self._state(q))

    def is_valid(self, q: State) -> bool:
        """True if ``q`` is inside the limits and its clearance is >= 0 (fast path, certifier if undecided)."""
        verdict = self.fast_verdict(q)
        if verdict == VALID:
            return True
        if verdict == INVALID:
            return False
        q = self._state(q)  # raises on malformed input
        return self.robot.within_limits(q) and self.clearance(q) >= 0.0

    def valid_batch(self, q_batch: np.ndarray) -> np.ndarray:
        """:meth:`is_valid` of each configuration of an (N, nq) array, shape (N,) bool.

        Once :meth:`batch`'s C is compiled, from its values ``v``: the certifier's value ``c`` and
        ``v`` are both lower bounds of the exact clearance ``e``, with ``c >= e - tolerance_m / 2`` (the
        certifier refines to there) and ``v >= e - tolerance_m``. So ``v >= tolerance_m / 2`` means
        ``c >= 0`` and ``v < -tolerance_m`` means ``c < 0``; the certifier decides the states in
        between (with :data:`ROUNDING_M` kept on both sides). Before that, from the verdicts of
        :meth:`fast_verdicts`. Either way the answers are the certifier's.
        """
        qs = self._states(q_batch)
        fast = self._clearance()
        if fast.is_compiled:
            inside = self.robot.rows_within_limits(qs)
            values, tol = fast.sign_values(qs), self.certifier.tolerance_m
            valid = inside & (values >= tol / 2.0 + ROUNDING_M)
            band = np.flatnonzero(inside & ~valid & (values >= -tol - ROUNDING_M))
            if len(band):
                valid[band] = self.certifier.configuration_bounds(qs[band]).min(axis=1) >= 0.0
            return valid
        verdicts = self.fast_verdicts(qs)
        valid = verdicts == VALID
        undecided = np.flatnonzero(verdicts == UNDECIDED)
        if len(undecided):
            valid[undecided] = self.certifier.configuration_bounds(qs[undecided]).min(axis=1) >= 0.0  # as is_valid
        return valid

    # ------------------------------------------------------------ motions
    def motion_certificate(self, q_a: State, q_b: State) -> ClearanceCertificate:
        """Certificate of the straight motion from ``q_a`` to ``q_b`` (capsules and joint centres)."""
        return self.certifier.certify(np.array([self._state(q_a, "q_a"), self._state(q_b, "q_b")]))

    def motion_valid(self, q_a: State, q_b: State) -> bool:
        """True if the whole straight motion from ``q_a`` to ``q_b`` is valid.

        The limits are a box, so both ends inside means the whole segment is; the
        clearance is certified continuously (every intermediate configuration).
        """
        qa, qb = self._state(q_a, "q_a"), self._state(q_b, "q_b")
        if not (self.robot.within_limits(qa) and self.robot.within_limits(qb)):
            return False
        return self.certifier.certify(np.array([qa, qb])).min_clearance_m >= 0.0


@functools.lru_cache(maxsize=16)
def _fast_clearance(robot: HRM, pipe: Pipe, d_safe: float, tolerance_m: float) -> FastClearance:
    """The compiled :meth:`StateValidator.batch` of a robot, pipe and rule, built once (16 most recent)."""
    return FastClearance(Certifier(robot, pipe, tolerance_m, joint_margin_m=d_safe), d_safe)
