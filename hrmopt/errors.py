"""The hrmopt exception tree.

Every error a user can meet is an :class:`HrmoptError`. Errors carry data
(the offending field, its value and the allowed range; the device and fault)
so callers can react programmatically, and their message is one clear line.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class HrmoptError(Exception):
    """Base class of every exception raised by hrmopt."""


class InputError(HrmoptError, ValueError):
    """Malformed input: a field is missing, of the wrong type or out of range.

    Attributes:
        field: Name of the offending field (e.g. ``"segments[1].bend.radius"``).
        value: The value that was given.
        allowed: Human-readable description of what is allowed.
    """

    def __init__(self, field: str, value: Any, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is invalid: expected {allowed}")


class PipeSpecError(InputError):
    """A pipe specification (YAML or dict) is malformed."""


class TargetError(InputError):
    """A target is malformed or lies outside the pipe."""


class InfeasibleError(HrmoptError):
    """A problem has no solution (raised only where a failed result is not returned).

    Attributes:
        constraint: The violated constraint.
        value: Its value.
        required: What it must satisfy.
    """

    def __init__(self, constraint: str, value: float, required: str) -> None:
        self.constraint, self.value, self.required = constraint, value, required
        super().__init__(f"{constraint} is {value:.6g}, must be {required}")


class TrackingError(HrmoptError):
    """The real-time tracker could not compute a safe command (e.g. QP infeasible).

    Raised instead of returning a stale command, so that nothing unsafe reaches
    the actuators.

    Attributes:
        step: Control step at which no safe command was found (None if unknown).
        partial: What was executed up to that step (a :class:`~hrmopt.tracking.TrackingRun`), if any.
    """

    def __init__(self, message: str, step: int | None = None, partial: Any = None) -> None:
        self.step, self.partial = step, partial
        super().__init__(message if step is None else f"{message} (control step {step})")


class HardwareError(HrmoptError):
    """A device reported a fault or stopped answering.

    Attributes:
        device: Which device (e.g. ``"servo 3"`` or ``"rail"``).
        fault: What went wrong (e.g. ``"overload"``).
    """

    def __init__(self, device: str, fault: str) -> None:
        self.device = device
        self.fault = fault
        super().__init__(f"{device}: {fault}")


class LimitError(HrmoptError):
    """A command would leave the joint, rail or velocity limits; it was not sent."""


def check_positive(field: str, value: Any, upper: float | None = None) -> float:
    """``value`` as a float if it is a finite number > 0 (and < ``upper``), else :class:`InputError`."""
    allowed = "a finite number > 0" + (f" and < {upper:.4g}" if upper is not None else "")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(field, value, allowed)
    if upper is not None and value >= upper:
        raise InputError(field, value, allowed)
    return float(value)


def real_array(field: str, value: Any, allowed: str, error: type[InputError] = InputError, shown: Any = None) -> Any:
    """``value`` as a float numpy array, or ``error(field, value, allowed)`` if it is not one.

    Strings, ragged nesting and complex numbers are refused here, with the field's name, instead
    of failing (or warning and dropping the imaginary part) deep inside numpy. The shape and
    finiteness are the caller's to check. ``shown`` replaces ``value`` in the message (for big inputs).
    """
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "biuf":  # bool, integers, floats (not complex, strings, objects)
            raise TypeError(f"dtype {raw.dtype}")
        return raw.astype(float)
    except (TypeError, ValueError) as exc:
        raise error(field, value if shown is None else shown, allowed) from exc
