"""Pipes: a specification (YAML/dict), its centerline and carried frame, targets, and the wall.

A pipe is an inner radius plus a centerline of straight runs and circular bends
(docs/pipes.md). The centerline starts at the world origin with tangent
t = +x, normal n = +y, binormal b = +z, and the frame (t, n, b) is carried
through every bend by the bend's rotation. A bend of angle ``angle_deg`` and
radius ``radius`` turns towards ``d = cos(plane) n + sin(plane) b``.

Beyond its ends the centerline is extended straight (backwards along -x before
the entrance, forwards along the exit tangent), so the tube constraints of the
planner are defined for every point of the robot (docs/configuration.md).

Example:
    >>> pipe = Pipe.load("pipe1")
    >>> round(pipe.length_m, 6)
    1.014159
    >>> pipe.point(pipe.length_m).round(6)
    array([0.45, 0.65, 0.  ])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import coal
import numpy as np
import yaml

from .centerline import Bend, CenterlineDistance, Piece, Straight, rotation
from .documents import read_document
from .errors import PipeSpecError, TargetError, real_array

#: Wall mesh resolution: vertices around the circumference, and degrees between rings in bends.
WALL_N_AROUND = 96
WALL_BEND_STEP_DEG = 2.0

_PIPE_KEYS = {"name", "radius", "segments"}
_BEND_KEYS = {"angle_deg", "radius", "plane_deg"}


Segment = Straight | Bend


class Pipe:
    """A curved pipe: inner radius, centerline with carried frame, and Coal wall geometry.

    Build one with :meth:`load` (built-in name or YAML path), :meth:`from_yaml`
    or :meth:`from_dict`. Arc length ``s`` [m] runs from the entrance (s = 0, at
    the world origin) to the exit (s = :attr:`length_m`).
    """

    def __init__(self, name: str, radius_m: float, segments: Sequence[Segment]) -> None:
        self.name = name
        self.radius_m = float(radius_m)
        self.segments: tuple[Segment, ...] = tuple(segments)
        self._pieces = self._build_pieces()
        self.length_m: float = self._pieces[-1].s1
        self._distance = CenterlineDistance(self._pieces, self._end_point, self._end_frame)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, spec: dict[str, Any]) -> Pipe:
        """Build from the dict form (``name``, ``radius``, ``segments``; docs/pipes.md); raises :class:`PipeSpecError`."""
        if not isinstance(spec, dict):
            raise PipeSpecError("pipe", type(spec).__name__, "a mapping with keys name, radius, segments")
        unknown = set(spec) - _PIPE_KEYS
        if unknown:
            raise PipeSpecError(sorted(unknown)[0], "unknown key", f"only keys {sorted(_PIPE_KEYS)}")
        name = str(spec.get("name", "pipe"))
        radius = _number(spec, "radius", "radius", positive=True)
        segs = spec.get("segments")
        if not isinstance(segs, list) or not segs:
            raise PipeSpecError("segments", segs, "a non-empty list of {straight: L} or {bend: {...}}")
        parsed = [_parse_segment(i, s, radius) for i, s in enumerate(segs)]
        return cls(name, radius, parsed)

    @classmethod
    def from_yaml(cls, path: str | Path) -> Pipe:
        """Load a pipe YAML file; raises :class:`PipeSpecError` if missing or malformed."""
        spec = read_document(path, "pipe file", "yaml", PipeSpecError)
        return cls.from_dict(spec)

    @classmethod
    def load(cls, name_or_path: str | Path) -> Pipe:
        """A built-in pipe by name (``"pipe1"``, ``"pipe2"``) or a YAML file path."""
        key = str(name_or_path)
        if key in builtin_pipes():
            ref = resources.files("hrmopt").joinpath("data", "pipes", f"{key}.yaml")
            return cls.from_dict(yaml.safe_load(ref.read_text()))
        if key.endswith((".yaml", ".yml")) or Path(key).exists():
            return cls.from_yaml(key)
        raise PipeSpecError("pipe", key, f"a built-in pipe {builtin_pipes()} or a YAML file path")

    def to_dict(self) -> dict[str, Any]:
        """The dict form (inverse of :meth:`from_dict`)."""
        segs: list[dict[str, Any]] = []
        for seg in self.segments:
            if isinstance(seg, Straight):
                segs.append({"straight": seg.length_m})
            else:
                segs.append({"bend": {"angle_deg": seg.angle_deg, "radius": seg.radius_m, "plane_deg": seg.plane_deg}})
        return {"name": self.name, "radius": self.radius_m, "segments": segs}

    def _build_pieces(self) -> list[Piece]:
        pieces: list[Piece] = []
        s, p, frame = 0.0, np.zeros(3), np.eye(3)
        for seg in self.segments:
            if isinstance(seg, Straight):
                piece = Piece(s, s + seg.length_m, p.copy(), frame.copy(), None)
                p = p + frame[:, 0] * seg.length_m
            else:
                piece = Piece(s, s + seg.length_m, p.copy(), frame.copy(), seg)
                d, w, c = piece.turn_axis_and_centre()
                phi = math.radians(seg.angle_deg)
                p = c + seg.radius_m * (-d * math.cos(phi) + frame[:, 0] * math.sin(phi))
                frame = rotation(w, phi) @ frame
            pieces.append(piece)
            s = piece.s1
        self._end_point, self._end_frame = p, frame
        return pieces

    # --------------------------------------------------------------- geometry
    def _piece_at(self, s: float) -> Piece:
        for piece in self._pieces:
            if s < piece.s1:
                return piece
        return self._pieces[-1]

    def frame(self, s: float) -> np.ndarray:
        """Carried frame at arc length ``s`` [m]: 3x3 matrix with columns (t, n, b)."""
        if s >= self.length_m:
            return self._end_frame.copy()
        piece = self._piece_at(max(s, 0.0))
        if piece.bend is None or s <= 0.0:
            return piece.frame0.copy()
        _, w, _ = piece.turn_axis_and_centre()
        return rotation(w, (s - piece.s0) / piece.bend.radius_m) @ piece.frame0

    def tangent(self, s: float) -> np.ndarray:
        """Unit tangent of the centerline at arc length ``s``."""
        return self.frame(s)[:, 0]

    def point(self, s: float) -> np.ndarray:
        """Centerline point at arc length ``s`` [m] (straight extensions outside [0, L])."""
        if s <= 0.0:
            return np.array([s, 0.0, 0.0])
        if s >= self.length_m:
            return self._end_point + self._end_frame[:, 0] * (s - self.length_m)
        piece = self._piece_at(s)
        if piece.bend is None:
            return piece.p0 + piece.t0 * (s - piece.s0)
        d, _, c = piece.turn_axis_and_centre()
        phi = (s - piece.s0) / piece.bend.radius_m
        return c + piece.bend.radius_m * (-d * math.cos(phi) + piece.t0 * math.sin(phi))

    def points(self, s: np.ndarray) -> np.ndarray:
        """Centerline points at many arc lengths, shape (N, 3)."""
        return np.array([self.point(float(x)) for x in np.ravel(s)])

    def cross_section_point(self, s: float, offset_nb_m: Sequence[float] | np.ndarray = (0.0, 0.0)) -> np.ndarray:
        """World point at arc length ``s`` offset by (n, b) in the local cross-section [m]."""
        f = self.frame(s)
        return self.point(s) + f[:, 1] * offset_nb_m[0] + f[:, 2] * offset_nb_m[1]

    @cached_property
    def min_bend_radius_m(self) -> float:
        """Smallest bend radius [m] (inf for a straight pipe)."""
        radii = [seg.radius_m for seg in self.segments if isinstance(seg, Bend)]
        return min(radii) if radii else math.inf

    # --------------------------------------------------------------- distance
    def project(self, p: np.ndarray) -> tuple[float, float]:
        """Closest point on the (extended) centerline: returns (s [m], distance [m])."""
        s, d = self.closest_arc_lengths(np.asarray(p, dtype=float)[None, :])
        return float(s[0]), float(d[0])

    def closest_arc_lengths(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest centerline arc length and distance for many points (N, 3), vectorised.

        Exact per piece (lines: clamped projections; bends: closest points on the arc), the
        extensions before the entrance and after the exit included. Returns ``(s [m], distance [m])``.
        """
        return self._distance.closest(points)

    def distances_to_centerline(self, points: np.ndarray) -> np.ndarray:
        """Distance of many points (N, 3) to the extended centerline [m], exact and vectorised."""
        return self._distance.distances(points)

    def distance_to_centerline(self, p: np.ndarray) -> float:
        """Distance from a point to the extended centerline [m]."""
        return self.project(p)[1]

    def contains(self, p: np.ndarray, margin_m: float = 0.0) -> bool:
        """True if ``p`` is inside the pipe (0 <= s <= L) at least ``margin_m`` from the wall."""
        s, d = self.project(p)
        return 0.0 <= s <= self.length_m and d <= self.radius_m - margin_m

    # ---------------------------------------------------------------- targets
    def target(self, spec: Any) -> np.ndarray:
        """A world target point from ``[x, y, z]`` or ``{"s": s, "offset": [n, b]}``.

        Raises :class:`TargetError` if malformed or not inside the pipe.
        """
        if isinstance(spec, dict):
            unknown = set(spec) - {"s", "offset"}
            if unknown:
                raise TargetError(f"target.{sorted(unknown)[0]}", "unknown key", "keys s and offset")
            s = spec.get("s")
            if not isinstance(s, (int, float)) or not math.isfinite(s) or not (0.0 <= s <= self.length_m):
                raise TargetError("target.s", s, f"an arc length in [0, {self.length_m:.6g}] m")
            off = real_array("target.offset", spec.get("offset", (0.0, 0.0)), "two finite numbers [n, b] in m",
                             TargetError)
            if off.shape != (2,) or not np.all(np.isfinite(off)):
                raise TargetError("target.offset", spec.get("offset"), "two finite numbers [n, b] in m")
            if np.linalg.norm(off) >= self.radius_m:
                raise TargetError("target.offset", off.tolist(), f"|offset| < pipe radius {self.radius_m} m")
            return self.cross_section_point(float(s), off)
        allowed = "[x, y, z] in m (three finite numbers) or {s, offset}"
        arr = real_array("target", spec, allowed, TargetError)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise TargetError("target", spec, allowed)
        s, d = self.project(arr)
        if not (0.0 <= s <= self.length_m) or d >= self.radius_m or arr[0] < 0.0:
            raise TargetError(
                "target", arr.tolist(), f"a point inside {self.name} (distance to centerline {d:.4f} m "
                f"must be < {self.radius_m} m, arc length {s:.4f} m within [0, {self.length_m:.4f}])"
            )
        return arr

    # ------------------------------------------------------------ CasADi form
    def casadi_point(self, s: ca.SX) -> ca.SX:
        """Symbolic centerline point c(s) (3x1 SX), with the straight extensions.

        Piecewise over the segments (C1 at the joins); used by the tube
        constraints ``||p - c(s)||^2 <= rho^2`` of the configuration NLP.
        """
        expr = self._casadi_line(s, self._end_point, self._end_frame[:, 0], self.length_m)
        for piece in reversed(self._pieces):
            if piece.bend is None:
                branch = self._casadi_line(s, piece.p0, piece.t0, piece.s0)
            else:
                d, _, c = piece.turn_axis_and_centre()
                phi = (s - piece.s0) / piece.bend.radius_m
                branch = ca.DM(c) + piece.bend.radius_m * (-ca.DM(d) * ca.cos(phi) + ca.DM(piece.t0) * ca.sin(phi))
            expr = ca.if_else(s < piece.s1, branch, expr)
        return ca.if_else(s < 0.0, self._casadi_line(s, np.zeros(3), np.array([1.0, 0, 0]), 0.0), expr)

    def casadi_closest(self, points: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Symbolic :meth:`closest_arc_lengths`: (arc length, squared distance), each 1 x P, of ``points`` (3 x P).

        The same pieces and formulas: clamped projections on the lines (the extensions included),
        the closest point of each arc; the nearest piece wins (the earlier one on a tie).
        """
        x, y, z = points[0, :], points[1, :], points[2, :]

        def line(p0: np.ndarray, t: np.ndarray, lo: float, hi: float, s0: float) -> tuple[ca.SX, ca.SX]:
            rx, ry, rz = x - p0[0], y - p0[1], z - p0[2]
            w = rx * t[0] + ry * t[1] + rz * t[2]
            u = ca.fmin(ca.fmax(w, lo), hi)
            return s0 + u, rx * rx + ry * ry + rz * rz - 2.0 * u * w + u * u

        best_s, best_d2 = line(np.zeros(3), np.array([1.0, 0.0, 0.0]), -1e9, 0.0, 0.0)
        candidates = []
        for piece in self._pieces:
            if piece.bend is None:
                candidates.append(line(piece.p0, piece.t0, 0.0, piece.s1 - piece.s0, piece.s0))
                continue
            d, _, c = piece.turn_axis_and_centre()
            t0, rb, phi_max = piece.t0, piece.bend.radius_m, math.radians(piece.bend.angle_deg)
            rx, ry, rz = x - c[0], y - c[1], z - c[2]
            phi = ca.atan2(rx * t0[0] + ry * t0[1] + rz * t0[2], -(rx * d[0] + ry * d[1] + rz * d[2]))
            # outside the arc's angular range the nearer end is the closest arc point
            phi = ca.if_else(phi < 0.0, ca.if_else(phi > -(math.pi - phi_max / 2), 0.0, phi_max), ca.fmin(phi, phi_max))
            cos_p, sin_p = ca.cos(phi), ca.sin(phi)
            ax, ay, az = (c[k] + rb * (-d[k] * cos_p + t0[k] * sin_p) for k in range(3))
            candidates.append((piece.s0 + phi * rb, (x - ax) ** 2 + (y - ay) ** 2 + (z - az) ** 2))
        candidates.append(line(self._end_point, self._end_frame[:, 0], 0.0, 1e9, self.length_m))
        for s, d2 in candidates:
            better = d2 < best_d2
            best_s, best_d2 = ca.if_else(better, s, best_s), ca.if_else(better, d2, best_d2)
        return best_s, best_d2

    @staticmethod
    def _casadi_line(s: ca.SX, p0: np.ndarray, t: np.ndarray, s0: float) -> ca.SX:
        return ca.DM(p0) + ca.DM(t) * (s - s0)

    # ------------------------------------------------------------------ wall
    def wall_mesh(self, n_around: int = WALL_N_AROUND,
                  bend_step_deg: float = WALL_BEND_STEP_DEG) -> tuple[np.ndarray, np.ndarray]:
        """Triangulated wall from s = 0 to L: (vertices (V,3), triangles (T,3)).

        Vertices lie on the true wall; between them the mesh deviates from the
        wall by at most :attr:`wall_tolerance_m`.
        """
        rings: list[float] = []
        for piece in self._pieces:
            if piece.bend is None:
                rings += [piece.s0]
            else:
                k = max(2, math.ceil(piece.bend.angle_deg / bend_step_deg))
                rings += list(np.linspace(piece.s0, piece.s1, k + 1)[:-1])
        rings.append(self.length_m)
        ang = 2 * math.pi * np.arange(n_around) / n_around
        verts = []
        for s in rings:
            f, c = self.frame(s), self.point(s)
            verts.append(c + self.radius_m * (np.outer(np.cos(ang), f[:, 1]) + np.outer(np.sin(ang), f[:, 2])))
        v = np.vstack(verts)
        tris = []
        for r in range(len(rings) - 1):
            a0, a1 = r * n_around, (r + 1) * n_around
            for j in range(n_around):
                j2 = (j + 1) % n_around
                tris.append([a0 + j, a0 + j2, a1 + j])
                tris.append([a0 + j2, a1 + j2, a1 + j])
        return v, np.array(tris, dtype=np.int64)

    @cached_property
    def wall_tolerance_m(self) -> float:
        """Bound on the distance between the wall mesh and the true wall [m]."""
        around = self.radius_m * (1 - math.cos(math.pi / WALL_N_AROUND))
        along = (self.min_bend_radius_m + self.radius_m) * (1 - math.cos(math.radians(WALL_BEND_STEP_DEG) / 2))
        return around + (along if math.isfinite(along) else 0.0)

    @cached_property
    def wall_geometry(self) -> coal.BVHModelOBBRSS:
        """The pipe wall as a Coal BVH mesh (world frame), built once per pipe."""
        v, t = self.wall_mesh()
        model = coal.BVHModelOBBRSS()
        model.beginModel(len(t), len(v))
        model.addVertices(v)
        model.addTriangles(t)
        model.endModel()
        return model

    def __repr__(self) -> str:
        return f"Pipe(name={self.name!r}, radius_m={self.radius_m}, length_m={self.length_m:.6f})"


def builtin_pipes() -> list[str]:
    """Names of the pipes shipped with hrmopt."""
    folder = resources.files("hrmopt").joinpath("data", "pipes")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _number(d: dict[str, Any], key: str, field: str, positive: bool = False) -> float:
    if key not in d:
        raise PipeSpecError(field, "missing", "a number")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise PipeSpecError(field, v, "a finite number")
    if positive and v <= 0:
        raise PipeSpecError(field, v, "a number > 0")
    return float(v)


def _parse_segment(i: int, seg: Any, pipe_radius: float) -> Segment:
    where = f"segments[{i}]"
    if not isinstance(seg, dict) or len(seg) != 1:
        raise PipeSpecError(where, seg, "one of {straight: length} or {bend: {angle_deg, radius, plane_deg}}")
    (kind, body), = seg.items()
    if kind == "straight":
        return Straight(_number(seg, "straight", f"{where}.straight", positive=True))
    if kind == "bend":
        if not isinstance(body, dict):
            raise PipeSpecError(f"{where}.bend", body, "a mapping with angle_deg, radius, plane_deg")
        unknown = set(body) - _BEND_KEYS
        if unknown:
            raise PipeSpecError(f"{where}.bend.{sorted(unknown)[0]}", "unknown key", f"only keys {sorted(_BEND_KEYS)}")
        angle = _number(body, "angle_deg", f"{where}.bend.angle_deg", positive=True)
        if angle > 180.0:
            raise PipeSpecError(f"{where}.bend.angle_deg", angle, "an angle in (0, 180] degrees")
        radius = _number(body, "radius", f"{where}.bend.radius", positive=True)
        if radius <= pipe_radius:
            raise PipeSpecError(f"{where}.bend.radius", radius, f"a bend radius > pipe radius {pipe_radius} m")
        plane = _number(body, "plane_deg", f"{where}.bend.plane_deg") if "plane_deg" in body else 0.0
        return Bend(angle, radius, plane)
    raise PipeSpecError(f"{where}.{kind}", "unknown segment type", "straight or bend")
