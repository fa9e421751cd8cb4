"""Time-parameterised joint trajectories and their verification report.

A :class:`Trajectory` is what every phase (insertion, inspection, exit)
produces and what :mod:`hrmopt.exec` executes: sample times ``t_s`` [s], one
configuration row ``q`` per sample (``[rail_m, theta_1_rad, ..., theta_n_rad]``)
and a phase label per sample. Its JSON form is:
``{"t": [...], "q": [[...], ...], "phase": [...]}``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..documents import parse_document, read_document
from ..errors import InputError


@dataclass(frozen=True)
class Trajectory:
    """Sampled joint trajectory.

    Attributes:
        t_s: Sample times [s], shape (N,), strictly increasing, starting at 0.
        q: Configurations, shape (N, nq): rail [m] then joint angles [rad].
        phase: One label per sample (``"insert"``, ``"inspect"``, ``"exit"`` ...).
    """

    t_s: np.ndarray
    q: np.ndarray
    phase: tuple[str, ...]
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        q = np.atleast_2d(np.asarray(self.q, dtype=float))
        if q.shape[0] != t.shape[0]:
            raise InputError("q", q.shape, f"{t.shape[0]} rows (one per sample time)")
        if len(self.phase) != t.shape[0]:
            raise InputError("phase", len(self.phase), f"{t.shape[0]} labels (one per sample)")
        if t.size and not np.all(np.isfinite(t)):
            raise InputError("t", "non-finite", "finite sample times")
        if not np.all(np.isfinite(q)):
            raise InputError("q", "non-finite", "finite configurations")
        if t.size > 1 and np.any(np.diff(t) <= 0.0):
            raise InputError("t", "not increasing", "strictly increasing sample times")
        t.setflags(write=False)
        q.setflags(write=False)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "phase", tuple(str(p) for p in self.phase))

    def __repr__(self) -> str:
        phases = list(dict.fromkeys(self.phase))  # in order of appearance
        kind = self.meta.get("kind")
        return (f"Trajectory({len(self.t_s)} samples over {self.duration_s:.2f} s, nq = {self.q.shape[1]}, "
                f"phases {phases}" + (f", kind {kind!r}" if kind else "") + ")")

    # ------------------------------------------------------------------ basics
    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.t_s[-1] - self.t_s[0]) if self.t_s.size else 0.0

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.t_s.shape[0])

    @property
    def q_start(self) -> np.ndarray:
        """First configuration."""
        return self.q[0]

    @property
    def q_end(self) -> np.ndarray:
        """Last configuration."""
        return self.q[-1]

    def sample(self, time_s: float) -> np.ndarray:
        """Configuration at ``time_s`` by linear interpolation (clamped to the ends)."""
        return np.array([np.interp(time_s, self.t_s, self.q[:, j]) for j in range(self.q.shape[1])])

    def resample(self, dt_s: float) -> Trajectory:
        """The same motion sampled every ``dt_s`` [s] (linear interpolation; the last sample kept).

        Phases are taken from the nearest earlier original sample.
        """
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise InputError("dt_s", dt_s, "a finite sample period > 0 s")
        if self.n_samples < 2:
            return self
        t = np.arange(self.t_s[0], self.t_s[-1], dt_s)
        t = np.r_[t, self.t_s[-1]] if t[-1] < self.t_s[-1] - 1e-12 else t
        q = np.column_stack([np.interp(t, self.t_s, self.q[:, j]) for j in range(self.q.shape[1])])
        src = np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, self.n_samples - 1)
        return Trajectory(t - t[0], q, tuple(self.phase[i] for i in src), dict(self.meta))

    def phase_slice(self, phase: str) -> Trajectory:
        """The samples of one phase, times shifted to start at 0."""
        idx = [i for i, p in enumerate(self.phase) if p == phase]
        if not idx:
            raise InputError("phase", phase, f"one of {sorted(set(self.phase))}")
        t = self.t_s[idx]
        return Trajectory(t - t[0], self.q[idx], tuple(self.phase[i] for i in idx))

    def concatenate(self, other: Trajectory, gap_s: float | None = None) -> Trajectory:
        """This trajectory followed by ``other`` (its first sample ``gap_s`` after our last).

        ``gap_s`` defaults to the other trajectory's first sample period. If the
        other trajectory starts with the configuration we end with, that duplicate
        sample is dropped.
        """
        if other.n_samples == 0:
            return self
        if self.n_samples == 0:
            return other
        if other.q.shape[1] != self.q.shape[1]:
            raise InputError("other.q", other.q.shape, f"(N, {self.q.shape[1]})")
        q2, t2, ph2 = other.q, other.t_s - other.t_s[0], other.phase
        if np.allclose(q2[0], self.q[-1], atol=1e-12, rtol=0.0) and other.n_samples > 1:
            q2, t2, ph2 = q2[1:], t2[1:], ph2[1:]
            offset = self.t_s[-1]
        else:
            if gap_s is None:
                gap_s = float(np.diff(other.t_s)[0]) if other.n_samples > 1 else 0.01
            offset = self.t_s[-1] + gap_s
        return Trajectory(
            np.concatenate([self.t_s, t2 + offset]),
            np.vstack([self.q, q2]),
            self.phase + tuple(ph2),
        )

    # -------------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: ``{"t": [...], "q": [[...]], "phase": [...]}``."""
        d: dict[str, Any] = {
            "t": [round(float(x), 9) for x in self.t_s],
            "q": [[float(x) for x in row] for row in self.q],
            "phase": list(self.phase),
        }
        if self.meta:
            d["meta"] = self.meta
        return d

    def to_json(self, path: str | Path | None = None) -> str:
        """Serialise to JSON text; also write it to ``path`` if given."""
        text = json.dumps(self.to_dict())
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Trajectory:
        """Inverse of :meth:`to_dict`; raises :class:`~hrmopt.errors.InputError` on bad data."""
        if not isinstance(d, dict):
            raise InputError("trajectory", type(d).__name__, "a JSON object with keys t, q, phase")
        if "t" not in d and "q" in d and "target" in d:  # a ConfigurationResult's JSON (hrmopt plan --json)
            raise InputError("trajectory", "a configuration result (one q, no times)",
                             "a trajectory file: write one with hrmopt insert --json (or exit/inspect --json)")
        for key in ("t", "q"):
            if key not in d:
                raise InputError(key, "missing", "a list (trajectory JSON needs t, q, phase)")
        q = np.asarray(d["q"], dtype=float)
        if q.ndim != 2:
            raise InputError("q", q.shape, "a list of configuration rows")
        phase = d.get("phase") or ["unknown"] * len(d["t"])
        return cls(np.asarray(d["t"], dtype=float), q, tuple(phase), dict(d.get("meta", {})))

    @classmethod
    def from_json(cls, path_or_text: str | Path) -> Trajectory:
        """Load from a JSON file path or JSON text."""
        p = Path(str(path_or_text))
        if p.suffix == ".json" or p.exists():
            data = read_document(p, "trajectory file", "json")
        else:
            data = parse_document(str(path_or_text), "trajectory text", "trajectory file", "json")
        if isinstance(data, dict) and "trajectory" in data and "t" not in data:
            data = data["trajectory"]
        return cls.from_dict(data)
