"""Signed clearance of many configurations at once, in compiled C (the fast ``StateValidator.batch``).

The value computed is the certifier's (:meth:`hrmopt.certificate.Certifier.configuration_bounds`,
smallest element): the smaller of every link capsule's clearance ``R - r - tol_mesh - max d``
over its axis and of the joint-centre margins ``R - D_safe - d(P_j)`` (Eq. 12), as a certified
lower bound within ``tolerance_m`` of the exact value. Two stages, with the certifier's formulas,
in C (``fastclearance.c``, appended to the C that CasADi generates for the forward kinematics,
and called once for the whole batch):

1. coarse (:data:`COARSE_PARTS` parts per link): per link ``U_l = R - offset - max_k d(p_k)``
   over the link's evaluated points, an upper bound of its clearance (the points are on the link),
   and ``L_l = U_l - sag_l``, a certified lower bound: between two points ``h`` apart the clearance
   sags by at most ``kappa h^2 / 8`` (the curvature bound of :mod:`hrmopt.certificate`, the
   minimum of ``chord_lower_bound``), where it holds (``min g - h / 2 >= -offset``, the
   certifier's test in ``_best_bound``), else by the 1-Lipschitz bound ``h / 2``. The joint
   margins are exact at the joint centres. Per state ``v_up = min(min_l U_l, joint margin)``:
   only the links with ``L_l < v_up`` (candidates) can hold the minimum.
2. fine: ``L_l`` of link ``l`` alone with enough parts that its sag is at most
   ``tolerance_m - ROUNDING_M``, evaluated on the states where ``l`` is a candidate.

Result: the minimum of the fine ``L_l`` of the candidates, the coarse ``L_l`` of the others
(>= ``v_up``, which is >= the exact value) and the joint margin: a lower bound within the fine
sag of the exact value. Where a candidate's fine bound had to use the Lipschitz bound (a link
through the wall: ``h / 2`` is not within tolerance) and may be the minimum, that link gets the
certifier's branch and bound (:meth:`~hrmopt.certificate.Certifier.element_bounds`): split in
8, then in 4, every piece whose bound is below the smallest evaluated clearance minus
``tolerance_m / 2``, at most ``max_depth`` times. About 1 % of random states need it with
``D_safe`` = 0.03 m (where a joint centre's margin is usually lower), half with ``D_safe`` = 0.

Pruning. A link's largest squared centerline distance is ``max_k min_i d2_i(p_k)`` over its
points ``p_k`` and the centerline pieces ``i``, and any one piece's ``d2_i(p)`` is an upper bound
of ``min_i d2_i(p)``. So a point is first evaluated on the piece closest to its neighbour; only
if that value is above the running maximum can it raise the maximum, and only then is it
evaluated on every piece. The maximum is exact (``values(..., prune=False)`` evaluates every
point on every piece and gives the same numbers). Until the C is compiled (seconds, once per
machine and pipe; cached), the certifier computes the values; after that it is never called.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .certificate import Certifier
from .codegen import CompiledLater
from .errors import InputError
from .kinematics import CasadiKinematics
from .centerline import Bend
from .pipe import Pipe
from .robot import HRM

#: The C of :class:`FastClearance` (appended to CasADi's code for the link ends).
DRIVER_SOURCE = Path(__file__).with_name("fastclearance.c")
#: Parts per link of the first stage.
COARSE_PARTS = 4
#: Margin kept for the rounding of two evaluations of the same value [m].
ROUNDING_M = 1e-9


def smaller(a: ca.SX, b: ca.SX | float) -> ca.SX:
    """Elementwise minimum as a select (generated C inlines it; ``fmin`` is a libm call)."""
    return ca.if_else(a < b, a, b)


def larger(a: ca.SX, b: ca.SX | float) -> ca.SX:
    """Elementwise maximum as a select."""
    return ca.if_else(a > b, a, b)


def largest(row: ca.SX) -> ca.SX:
    """Largest entry of a column or row vector (a balanced tree of selects)."""
    return _tree(row, larger)


def _tree(row: ca.SX, pick: Any) -> ca.SX:
    items = [row[k] for k in range(row.numel())]
    while len(items) > 1:
        items = [pick(items[k], items[k + 1]) if k + 1 < len(items) else items[k] for k in range(0, len(items), 2)]
    return items[0]


def _centerline_pieces(pipe: Pipe) -> list[tuple[str, Any]]:
    """The extended centerline as lines ``(p0, t, lo, hi)`` and arcs ``(C, -d, t0, R_b, (cos phi, sin phi))``.

    A line is ``p0 + u t`` for ``u`` in ``[lo, hi]``; consecutive straight runs form one line,
    and so do the extension before the entrance with a first straight run and a last one with
    the extension after the exit. Every arc has a line (maybe a single point) at each end. An
    arc turns its start tangent ``t0`` by ``phi`` towards ``d``, about the centre ``C = p0 + R_b d``
    (the construction of :class:`~hrmopt.pipe.Pipe`).
    """
    out: list[tuple[str, Any]] = []
    p0, t, lo, hi = np.zeros(3), np.array([1.0, 0.0, 0.0]), -np.inf, 0.0
    s = 0.0
    for seg in pipe.segments:
        if isinstance(seg, Bend):
            out.append(("line", (p0, t, lo, hi)))
            frame = pipe.frame(s)
            plane, phi = math.radians(seg.plane_deg), math.radians(seg.angle_deg)
            d = math.cos(plane) * frame[:, 1] + math.sin(plane) * frame[:, 2]
            out.append(("arc", (pipe.point(s) + seg.radius_m * d, -d, frame[:, 0], seg.radius_m,
                                (math.cos(phi), math.sin(phi)))))
            s += seg.length_m
            p0, t, lo, hi = pipe.point(s), pipe.tangent(s), 0.0, 0.0
        else:
            s += seg.length_m
            hi += seg.length_m
    out.append(("line", (p0, t, lo, np.inf)))
    return out


def centerline_squared_distances_sx(pipe: Pipe, points: ca.SX) -> ca.SX:
    """Squared distances (1 x P) [m^2] of the columns of ``points`` (3 x P) to the extended centerline.

    The symbolic form of :meth:`hrmopt.pipe.Pipe.distances_to_centerline` before its square
    root, with the same formulas (no trigonometry), on :func:`_centerline_pieces`. Outside an
    arc's angular wedge its closest point is one of its ends, which also ends a neighbouring
    line: that line's distance is never larger, so the arc contributes nothing there.
    """
    x, y, z = points[0, :], points[1, :], points[2, :]
    best: ca.SX | None = None
    far = 4.0 * pipe.length_m ** 2 + 1e6  # "nothing": larger than any squared distance that can win
    for kind, data in _centerline_pieces(pipe):
        if kind == "line":
            (px, py, pz), (tx, ty, tz), lo, hi = data
            rx, ry, rz = x - px, y - py, z - pz
            w = rx * tx + ry * ty + rz * tz
            u = w if lo == -np.inf else larger(w, lo)
            u = u if hi == np.inf else smaller(u, hi)
            d2 = rx * rx + ry * ry + rz * rz - 2.0 * u * w + u * u
        else:
            (cx, cy, cz), e1, e2, rb, (cmax, smax) = data
            rx, ry, rz = x - cx, y - cy, z - cz
            a2 = rx * e1[0] + ry * e1[1] + rz * e1[2]
            a1 = rx * e2[0] + ry * e2[1] + rz * e2[2]
            wedge = ca.logic_and(a1 >= 0.0, a1 * cmax - a2 * smax <= 0.0)
            d_arc = rx * rx + ry * ry + rz * rz - 2.0 * rb * ca.sqrt(a1 * a1 + a2 * a2) + rb * rb
            d2 = ca.if_else(wedge, d_arc, far)
        best = d2 if best is None else smaller(best, d2)
    assert best is not None
    return best


def symbolic_link_ends(robot: HRM, q: ca.SX) -> ca.SX:
    """Link ends ``P_1 .. P_(n+1)`` (3 x (n+1)) [m] of ``robot`` at the symbolic configuration ``q``."""
    placements = CasadiKinematics(robot.model).joint_placements(q)
    tip = robot.model.frames[robot.tip_frame_id]
    R_tip, p_tip = placements[tip.parentJoint]
    return ca.horzcat(*[placements[j][1] for j in robot.joint_ids],
                      p_tip + ca.mtimes(R_tip, ca.DM(tip.placement.translation)))


class LinkBounds:
    """Per-link certified clearance bounds as CasADi expressions of ``q`` (the certifier's formulas).

    A link split into ``k`` parts is evaluated at its ``k + 1`` points: ``U = R - offset - max d``
    (an upper bound of its clearance, the points being on the link) and ``L = U - sag``, a lower
    bound: ``kappa h^2 / 8`` where the curvature bound holds, else the Lipschitz ``h / 2``.
    :attr:`fine_parts` per link make the curvature sag at most the certifier's tolerance.
    """

    def __init__(self, certifier: Certifier) -> None:
        robot, pipe = certifier.robot, certifier.pipe
        self.certifier = certifier
        self.offset_m = robot.link_radius_m + pipe.wall_tolerance_m  # the certificate's capsule offset
        ends0 = robot.link_ends_batch(robot.q_straight()[None])[0]
        self.lengths_m = np.linalg.norm(np.diff(ends0, axis=0), axis=1)  # rigid links
        kappa, tol = certifier.kappa_per_m, certifier.tolerance_m
        # sag kappa h^2 / 8 <= tol - rounding (and h / 2 <= offset, as in the fast verdict)
        self.fine_parts = [max(COARSE_PARTS, math.ceil(length * math.sqrt(kappa / (8.0 * (tol - ROUNDING_M)))),
                               math.ceil(length / (2.0 * self.offset_m))) for length in self.lengths_m]
        self.fine_sag_m = max(kappa * (length / k) ** 2 / 8.0 for length, k in zip(self.lengths_m, self.fine_parts))

    def symbolic(self, q: ca.SX, links: list[int], parts: list[int]) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """Per link of ``links``: (U_l, L_l, 1 where L_l used the Lipschitz bound), and the ends (3 x (n+1))."""
        pipe, off = self.certifier.pipe, self.offset_m
        ends = symbolic_link_ends(self.certifier.robot, q)
        upper, lower, lipschitz = [], [], []
        for j, k in zip(links, parts):
            points = ca.horzcat(*[ends[:, j] + (i / k) * (ends[:, j + 1] - ends[:, j]) for i in range(k + 1)])
            d2 = largest(centerline_squared_distances_sx(pipe, points))  # sqrt is monotone
            u = pipe.radius_m - off - ca.sqrt(larger(d2, 0.0))
            h = float(self.lengths_m[j]) / k
            usable = u - h / 2.0 >= -off  # every segment's curvature bound holds (certificate._best_bound)
            upper.append(u)
            lower.append(ca.if_else(usable, u - self.certifier.kappa_per_m * h * h / 8.0, u - h / 2.0))
            lipschitz.append(ca.if_else(usable, 0.0, 1.0))
        return ca.vertcat(*upper), ca.vertcat(*lower), ca.vertcat(*lipschitz), ends


class FastClearance:
    """The two stages (module docstring) for one robot, pipe, joint margin and tolerance, in C.

    The C (``fastclearance.c``, appended to CasADi's code for the link ends) is built in the
    background (:class:`hrmopt.codegen.CompiledLater`, cached on disk); until it is loaded,
    :meth:`values` asks the certifier, whose value the C computes.

    Args:
        certifier: The certifier whose value is computed (its robot, pipe, tolerance and
            ``joint_margin_m``; it also computes the few states the fast stages cannot).
        d_safe: The joint-centre rule's distance [m] (the certifier's ``joint_margin_m``).
    """

    def __init__(self, certifier: Certifier, d_safe: float) -> None:
        robot, pipe = certifier.robot, certifier.pipe
        self.certifier, self.d_safe = certifier, float(d_safe)
        self.links = LinkBounds(certifier)
        name = f"clearance_{pipe.name}".replace("-", "_")
        name = name if name.isidentifier() else "clearance"
        q = ca.SX.sym("q", robot.nq)
        ends = ca.Function(f"{name}_ends", [q], [symbolic_link_ends(robot, q)], {"cse": True})
        self.native = CompiledLater(ends, self._source(ends, f"{name}_batch").encode(), ".c",
                                    lambda lib: _Driver(lib, f"{name}_batch"), probe=False, name=f"{name}_batch",
                                    fallback="the certifier for StateValidator.batch")

    def _source(self, ends: ca.Function, driver: str) -> str:
        """CasADi's C for ``ends``, the constants of this robot and pipe, and ``fastclearance.c``."""
        gen = ca.CodeGenerator(f"{driver}.c", {"with_header": False})
        gen.add(ends)
        pieces = _centerline_pieces(self.certifier.pipe)
        rows = []
        for kind, data in pieces:
            if kind == "line":
                p0, t, lo, hi = data
                rows.append([*p0, *t, lo, hi, 0.0, 0.0, 0.0, 0.0])
            else:
                centre, e1, e2, rb, (cmax, smax) = data
                rows.append([*centre, *e1, *e2, rb, cmax, smax])
        sizes = {"FC_NQ": ends.nnz_in(0), "FC_NL": len(self.links.lengths_m), "FC_NPIECE": len(pieces),
                 "FC_COARSE": COARSE_PARTS, "FC_MAX_DEPTH": self.certifier.max_depth, "FC_ENDS": ends.name(),
                 "FC_DRIVER": driver, "FC_SZ_ARG": ends.sz_arg(), "FC_SZ_RES": ends.sz_res(), "FC_SZ_IW": ends.sz_iw(),
                 "FC_SZ_W": ends.sz_w()}
        scalars = {"fc_radius": self.certifier.pipe.radius_m, "fc_offset": self.links.offset_m,
                   "fc_dsafe": self.d_safe, "fc_kappa": self.certifier.kappa_per_m,
                   "fc_tolerance": self.certifier.tolerance_m, "fc_rounding": ROUNDING_M}
        lines = [f"#define {key} {value}" for key, value in sizes.items()]
        lines += [f"static const double {key} = {_c_double(value)};" for key, value in scalars.items()]
        lines.append(f"static const double fc_length[FC_NL] = {{{', '.join(map(_c_double, self.links.lengths_m))}}};")
        lines.append(f"static const int fc_fine[FC_NL] = {{{', '.join(map(str, self.links.fine_parts))}}};")
        kinds = ", ".join("0" if kind == "line" else "1" for kind, _ in pieces)
        lines.append(f"static const int fc_kind[FC_NPIECE] = {{{kinds}}};")
        lines.append("static const double fc_piece[FC_NPIECE][12] = {"
                     + ", ".join("{" + ", ".join(map(_c_double, row)) + "}" for row in rows) + "};")
        return gen.dump() + "\n" + "\n".join(lines) + "\n" + DRIVER_SOURCE.read_text()

    @property
    def is_compiled(self) -> bool:
        """True once the C is loaded (before that :meth:`values` asks the certifier)."""
        return self.native.is_compiled

    def values(self, qs: np.ndarray, prune: bool = True) -> np.ndarray:
        """Certified signed clearance of each configuration of a finite (N, nq) array [m], shape (N,).

        ``prune=False`` evaluates every point against every centerline piece (the same values;
        for tests). Until the C is loaded, the certifier computes the values.
        """
        return self._run(qs, prune, sign_only=False)[0]

    def sign_values(self, qs: np.ndarray) -> np.ndarray:
        """:meth:`values`, except that a configuration with an evaluated point below ``-tolerance_m``
        (invalid whatever the rest) gets that point's clearance, an upper bound of its value, and no
        refinement. For callers that need only the sign (:meth:`hrmopt.validity.StateValidator.valid_batch`)."""
        return self._run(qs, True, sign_only=True)[0]

    def refined(self, qs: np.ndarray) -> np.ndarray:
        """Which configurations of a finite (N, nq) array needed the branch and bound (module docstring)."""
        return self._run(qs, True, sign_only=False)[1].astype(bool)

    def _run(self, qs: np.ndarray, prune: bool, sign_only: bool) -> tuple[np.ndarray, np.ndarray]:
        """(values, refined flags) from the C, or from the certifier (no flags) until it is loaded."""
        arr = np.ascontiguousarray(qs, dtype=float)  # the C reads N * nq numbers: check the shape first
        nq = self.certifier.robot.nq
        if arr.ndim != 2 or arr.shape[1] != nq:
            raise InputError("Q", np.shape(qs), f"shape (N, {nq})")
        if not self.native.is_compiled:
            return self.certifier.configuration_bounds(arr).min(axis=1), np.zeros(len(arr), dtype=np.uint8)
        return self.native.function(arr, prune, sign_only)


def _c_double(value: float) -> str:
    """``value`` as a C double literal that reads back exactly (infinities as ``HUGE_VAL``)."""
    value = float(value)
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "(-HUGE_VAL)"
    return repr(value)


class _Driver:
    """The loaded ``FC_DRIVER`` of ``fastclearance.c``: ``(qs, prune, sign_only) -> (values, refined flags)``."""

    def __init__(self, library: Path, name: str) -> None:
        try:
            self._lib = ctypes.CDLL(str(library))
            self._fn = getattr(self._lib, name)
        except (OSError, AttributeError) as exc:  # CompiledLater then keeps the fallback
            raise RuntimeError(f"cannot load {name} from {library}: {exc}") from exc
        self._fn.restype = ctypes.c_longlong
        self._fn.argtypes = [ctypes.c_void_p, ctypes.c_longlong, ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                             ctypes.c_void_p]

    def __call__(self, qs: np.ndarray, prune: bool, sign_only: bool) -> tuple[np.ndarray, np.ndarray]:
        values, refined = np.empty(len(qs)), np.zeros(len(qs), dtype=np.uint8)
        self._fn(qs.ctypes.data, len(qs), int(prune), int(sign_only), values.ctypes.data, refined.ctypes.data)
        return values, refined


