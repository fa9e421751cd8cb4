"""The HRM: a robot description, its URDF, and the loaded Pinocchio + Coal model.

A :class:`RobotDescription` (number of joints, link lengths, D-H alphas, limits,
capsule radius) generates the URDF text (:meth:`RobotDescription.to_urdf`): a
prismatic rail along world +x, then ``n_joints`` revolute joints following the
standard D-H convention of the paper (Table 1, Eq. 1):

    ^{i-1}T_i = Rz(theta_i) * Tz(d_i) * Tx(a_i) * Rx(alpha_i),  d_i = 0,

so joint ``i`` rotates about the z axis of frame ``i-1`` and link ``i`` is the
segment of length ``a_i`` along the x axis of frame ``i``'s parent-side frame.
A ``tip`` frame is D-H frame ``n``. :class:`HRM` loads that URDF into Pinocchio
and builds one Coal capsule per link (urdfdom cannot parse ``<capsule>``, so the
URDF declares cylinders of the capsule's straight length and :class:`HRM`
turns each one into the capsule of the same radius and axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from .errors import InputError, check_positive
from .kinematics import BatchKinematics

if TYPE_CHECKING:
    from .inertia import InertialSpec

#: Name of the rail (prismatic) joint.
RAIL_JOINT = "rail"
#: Name of the tool frame at the end of the last link.
TIP_FRAME = "tip"
#: Rounding allowed when checking that the arm fits the rail travel [m] (12 x 0.1 is 1.2000000000000002).
RAIL_FIT_TOLERANCE_M = 1e-9


def _default_alphas(n: int) -> tuple[float, ...]:
    # Paper Table 1: alpha = -90 deg for odd links, +90 deg for even links.
    return tuple(-math.pi / 2 if i % 2 == 1 else math.pi / 2 for i in range(1, n + 1))


@dataclass(frozen=True)
class RobotDescription:
    """Geometry and limits of an HRM (defaults: the paper's robot, Table 1).

    Links may differ in length and joints in limits: ``link_lengths_m`` and ``joint_limits_rad``
    give one value per link / joint; left ``None``, every link is ``link_length_m`` long and every
    joint has the limits ``joint_lower_rad .. joint_upper_rad``. Per-link and per-joint values
    that are all alike are stored in the scalar form (so both spellings give equal descriptions);
    read the per-link values from :attr:`a_m`, :attr:`lower_limits_rad` and :attr:`upper_limits_rad`.

    Attributes:
        n_joints: Number of revolute joints (even: joints come in loop-bodies of 2).
        link_length_m: D-H ``a_i`` of every link [m]; with ``link_lengths_m`` given, their mean.
        alphas_rad: D-H twist of each link [rad]; ``None`` means -pi/2, +pi/2, ...
        joint_lower_rad, joint_upper_rad: Revolute joint limits [rad]; with ``joint_limits_rad``
            given, the widest lower and upper limit.
        rail_lower_m, rail_upper_m: Rail (prismatic joint) limits [m];
            rail = 0 puts joint 1 on the pipe entrance plane.
        link_radius_m: Radius of each link's collision capsule [m].
        joint_velocity_limit_rad_s: Joint speed limit [rad/s] (Dynamixel X-series).
        rail_velocity_limit_m_s: Rail speed limit [m/s] (ball-screw rail).
        rail_acceleration_limit_m_s2: Rail acceleration limit [m/s^2].
        name: Robot name written into the URDF.
        link_lengths_m: D-H ``a_i`` of each link, base to tip [m]; ``None``: all ``link_length_m``.
        joint_limits_rad: ``(lower, upper)`` of each revolute joint [rad]; ``None``: all
            ``(joint_lower_rad, joint_upper_rad)``.
        inertia: What hangs on the links (:class:`hrmopt.inertia.InertialSpec`, the ``inertia:``
            block of a robot file); ``None``: the default estimate. The inertial model, the
            gravity compensator and the loaded-arm certificate use it.
    """

    n_joints: int = 8
    link_length_m: float = 0.1
    alphas_rad: tuple[float, ...] | None = None
    joint_lower_rad: float = -math.pi / 2
    joint_upper_rad: float = math.pi / 2
    rail_lower_m: float = -1.2
    rail_upper_m: float = 0.0
    link_radius_m: float = 0.025
    joint_velocity_limit_rad_s: float = 4.0
    rail_velocity_limit_m_s: float = 0.05
    rail_acceleration_limit_m_s2: float = 0.2
    name: str = field(default="hrm")
    link_lengths_m: tuple[float, ...] | None = None
    joint_limits_rad: tuple[tuple[float, float], ...] | None = None
    inertia: InertialSpec | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.n_joints, int) or self.n_joints < 2 or self.n_joints % 2:
            raise InputError("n_joints", self.n_joints, "an even integer >= 2")
        self._normalise_links()
        self._normalise_limits()
        check_positive("link_radius_m", self.link_radius_m)
        check_positive("joint_velocity_limit_rad_s", self.joint_velocity_limit_rad_s)
        check_positive("rail_velocity_limit_m_s", self.rail_velocity_limit_m_s)
        check_positive("rail_acceleration_limit_m_s2", self.rail_acceleration_limit_m_s2)
        shortest = min(self.a_m)
        if self.link_radius_m >= shortest:
            raise InputError("link_radius_m", self.link_radius_m, f"< the shortest link = {shortest}")
        if not (math.isfinite(self.rail_lower_m) and math.isfinite(self.rail_upper_m)):
            raise InputError("rail limits", (self.rail_lower_m, self.rail_upper_m), "finite numbers")
        if self.rail_lower_m >= self.rail_upper_m:
            raise InputError("rail_lower_m", self.rail_lower_m, f"< rail_upper_m = {self.rail_upper_m}")
        travel = self.rail_upper_m - self.rail_lower_m
        if self.arm_length_m > travel + RAIL_FIT_TOLERANCE_M:
            # The SCA starts straight and retracted, a whole arm length behind the final rail position.
            raise InputError("rail_lower_m", self.rail_lower_m,
                             f"<= {self.rail_upper_m - self.arm_length_m:.6g} m: the rail must travel at least the arm "
                             f"length {self.arm_length_m:.6g} m ({self._arm_text()}) for the crawl")
        if self.alphas_rad is None:
            object.__setattr__(self, "alphas_rad", _default_alphas(self.n_joints))
        alphas = tuple(float(a) for a in self.alphas_rad or ())
        if len(alphas) != self.n_joints or not all(math.isfinite(a) for a in alphas):
            raise InputError("alphas_rad", self.alphas_rad, f"{self.n_joints} finite angles [rad]")
        object.__setattr__(self, "alphas_rad", alphas)

    def _normalise_links(self) -> None:
        """Check the link lengths; store equal ones in the scalar form, a mean in ``link_length_m`` otherwise."""
        if self.link_lengths_m is None:
            check_positive("link_length_m", self.link_length_m)
            return
        try:
            lengths = tuple(float(a) for a in self.link_lengths_m)
        except (TypeError, ValueError) as exc:
            raise InputError("link_lengths_m", self.link_lengths_m, f"{self.n_joints} lengths > 0 [m]") from exc
        if len(lengths) != self.n_joints:
            raise InputError("link_lengths_m", self.link_lengths_m, f"{self.n_joints} lengths > 0 [m] (one per link)")
        for i, a in enumerate(lengths):
            check_positive(f"link_lengths_m[{i}]", a)
        equal = all(a == lengths[0] for a in lengths)
        object.__setattr__(self, "link_length_m", lengths[0] if equal else sum(lengths) / len(lengths))
        object.__setattr__(self, "link_lengths_m", None if equal else lengths)

    def _normalise_limits(self) -> None:
        """Check the joint limits; store equal ones in the scalar form, the widest in the scalars otherwise."""
        pairs = self.joint_limits_rad
        if pairs is None:
            pairs = ((self.joint_lower_rad, self.joint_upper_rad),)
            names = ["joint_lower_rad/joint_upper_rad"]
        else:
            if len(pairs) != self.n_joints:
                raise InputError("joint_limits_rad", pairs, f"{self.n_joints} pairs (lower, upper) [rad], one per joint")
            names = [f"joint_limits_rad[{i}]" for i in range(len(pairs))]
        clean = []
        for name, pair in zip(names, pairs):
            try:
                lo, hi = (float(v) for v in pair)
            except (TypeError, ValueError) as exc:
                raise InputError(name, pair, "a pair (lower, upper) [rad]") from exc
            if not (-math.pi <= lo < hi <= math.pi):
                raise InputError(name, (lo, hi), "-pi <= lower < upper <= pi")
            clean.append((lo, hi))
        if self.joint_limits_rad is None:
            return
        equal = all(p == clean[0] for p in clean)
        object.__setattr__(self, "joint_lower_rad", min(lo for lo, _ in clean))
        object.__setattr__(self, "joint_upper_rad", max(hi for _, hi in clean))
        object.__setattr__(self, "joint_limits_rad", None if equal else tuple(clean))

    def _arm_text(self) -> str:
        if self.link_lengths_m is None:
            return f"{self.n_joints} x {self.link_length_m} m"
        return " + ".join(f"{a:g}" for a in self.a_m) + " m"

    @property
    def a_m(self) -> tuple[float, ...]:
        """D-H ``a_i`` of links 1..n, base to tip [m] (``link_lengths_m``, or ``link_length_m`` repeated)."""
        return self.link_lengths_m if self.link_lengths_m is not None else (self.link_length_m,) * self.n_joints

    @property
    def lower_limits_rad(self) -> tuple[float, ...]:
        """Lower limit of joints 1..n [rad]."""
        if self.joint_limits_rad is None:
            return (self.joint_lower_rad,) * self.n_joints
        return tuple(lo for lo, _ in self.joint_limits_rad)

    @property
    def upper_limits_rad(self) -> tuple[float, ...]:
        """Upper limit of joints 1..n [rad]."""
        if self.joint_limits_rad is None:
            return (self.joint_upper_rad,) * self.n_joints
        return tuple(hi for _, hi in self.joint_limits_rad)

    @property
    def arm_length_m(self) -> float:
        """Length of the straight arm from joint 1 to the tip [m] (the sum of the link lengths)."""
        if self.link_lengths_m is None:
            return self.n_joints * self.link_length_m
        return float(sum(self.link_lengths_m))

    @property
    def loop_body_lengths_m(self) -> tuple[float, ...]:
        """Length of each loop-body (links 2k-1 and 2k), base to tip [m]."""
        a = self.a_m
        return tuple(a[i] + a[i + 1] for i in range(0, self.n_joints, 2))

    @property
    def loop_body_length_m(self) -> float:
        """Length S of one loop-body (two links) [m]; with unequal links, the mean."""
        return 2.0 * self.link_length_m

    def to_urdf(self) -> str:
        """The URDF text of this robot (deterministic: the committed file is compared to it)."""
        r = self.link_radius_m
        lines = [
            '<?xml version="1.0"?>',
            "<!-- Generated by hrmopt.robot.RobotDescription.to_urdf(); do not edit. -->",
            f'<robot name="{self.name}">',
            '  <link name="world"/>',
            '  <link name="carriage"/>',
            f'  <joint name="{RAIL_JOINT}" type="prismatic">',
            '    <parent link="world"/>',
            '    <child link="carriage"/>',
            '    <origin xyz="0 0 0" rpy="0 0 0"/>',
            '    <axis xyz="1 0 0"/>',
            f'    <limit lower="{_f(self.rail_lower_m)}" upper="{_f(self.rail_upper_m)}"'
            f' effort="100" velocity="{_f(self.rail_velocity_limit_m_s)}"/>',
            "  </joint>",
        ]
        parent = "carriage"
        origin = ("0 0 0", "0 0 0")
        limits = zip(self.a_m, self.lower_limits_rad, self.upper_limits_rad)
        for i, (a, lower, upper) in enumerate(limits, start=1):
            link = f"link_{i}"
            lines += [
                f'  <joint name="joint_{i}" type="revolute">',
                f'    <parent link="{parent}"/>',
                f'    <child link="{link}"/>',
                f'    <origin xyz="{origin[0]}" rpy="{origin[1]}"/>',
                '    <axis xyz="0 0 1"/>',
                f'    <limit lower="{_f(lower)}" upper="{_f(upper)}"'
                f' effort="10" velocity="{_f(self.joint_velocity_limit_rad_s)}"/>',
                "  </joint>",
                f'  <link name="{link}">',
                "    <collision>",
                f'      <origin xyz="{_f(a / 2)} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>',
                f'      <geometry><cylinder radius="{_f(r)}" length="{_f(a)}"/></geometry>',
                "    </collision>",
                "  </link>",
            ]
            parent = link
            origin = (f"{_f(a)} 0 0", f"{_f(self.alphas_rad[i - 1])} 0 0")  # type: ignore[index]
        lines += [
            f'  <link name="{TIP_FRAME}"/>',
            f'  <joint name="{TIP_FRAME}_joint" type="fixed">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{TIP_FRAME}"/>',
            f'    <origin xyz="{origin[0]}" rpy="{origin[1]}"/>',
            "  </joint>",
            "</robot>",
            "",
        ]
        return "\n".join(lines)

    def write_urdf(self, path: str | Path) -> Path:
        """Write :meth:`to_urdf` to ``path`` and return it."""
        p = Path(path)
        p.write_text(self.to_urdf())
        return p


def _is_markup(path: str | Path) -> bool:
    """True if the file's text starts with ``<`` (XML: a URDF whatever its name); False if unreadable."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return f.read(4096).lstrip("\ufeff \t\r\n").startswith("<")
    except OSError:
        return False  # the YAML reader reports the missing file


def _f(x: float) -> str:
    """Deterministic float formatting for the URDF (17 significant digits)."""
    return repr(float(x)) if x != 0 else "0"


class HRM:
    """A hyper-redundant manipulator on a rail: Pinocchio model + Coal capsules.

    Configuration ``q = [rail_m, theta_1, ..., theta_n]`` (Pinocchio order).

    Example:
        >>> robot = HRM.default()
        >>> robot.tip_position(robot.q_straight(rail_m=-0.4))
        array([0.4, 0. , 0. ])
    """

    def __init__(self, description: RobotDescription | None = None) -> None:
        self.description = description if description is not None else RobotDescription()
        self.urdf_text = self.description.to_urdf()
        self.model: pin.Model = pin.buildModelFromXML(self.urdf_text)
        self.data: pin.Data = self.model.createData()
        self.collision_model: pin.GeometryModel = self._capsule_model()
        self.collision_data: pin.GeometryData = pin.GeometryData(self.collision_model)
        self.tip_frame_id: int = self.model.getFrameId(TIP_FRAME)
        self.rail_joint_id: int = self.model.getJointId(RAIL_JOINT)
        self.joint_ids: list[int] = [self.model.getJointId(f"joint_{i}") for i in range(1, self.n_joints + 1)]

    @classmethod
    def default(cls) -> HRM:
        """The paper's 9-DOF robot (rail + 8 revolute joints, Table 1)."""
        return cls(RobotDescription())

    @classmethod
    def load(cls, path: str | Path, link_radius_m: float | None = None) -> HRM:
        """A robot from a file: a robot YAML (one D-H row per joint) or a URDF, see docs/robot.md.

        A file is a URDF if its name ends in ``.urdf`` or its text starts with ``<`` (XML, e.g.
        ``arm.xml``). ``"default"`` is the paper's robot. ``link_radius_m`` [m], if given, replaces
        the capsule radius (a URDF without cylinder, capsule or sphere collision geometry needs it).
        """
        if str(path) == "default":
            desc = RobotDescription()
        elif str(path).lower().endswith(".urdf") or _is_markup(path):
            from .urdf_import import description_from_urdf

            desc = description_from_urdf(path, link_radius_m)
        else:
            from .documents import read_document
            from .robot_file import description_from_dict

            desc = description_from_dict(read_document(path, "robot file", "yaml"))
        if link_radius_m is not None and desc.link_radius_m != link_radius_m:
            check_positive("link_radius_m", link_radius_m)
            desc = replace(desc, link_radius_m=float(link_radius_m))
        return cls(desc)

    def save(self, path: str | Path) -> Path:
        """Write this robot as a robot YAML file (readable by :meth:`load`) and return the path."""
        import yaml

        from .robot_file import description_to_dict

        p = Path(path)
        p.write_text(yaml.safe_dump(description_to_dict(self.description), sort_keys=False))
        return p

    # ------------------------------------------------------------- properties
    @property
    def n_joints(self) -> int:
        """Number of revolute joints."""
        return self.description.n_joints

    @property
    def nq(self) -> int:
        """Configuration size (rail + revolute joints)."""
        return self.description.n_joints + 1

    @property
    def link_length_m(self) -> float:
        """D-H link length a [m] (with unequal links: their mean; see :attr:`link_lengths_m`)."""
        return self.description.link_length_m

    @cached_property
    def link_lengths_m(self) -> np.ndarray:
        """D-H link lengths ``a_1 .. a_n`` [m], shape (n,)."""
        return np.array(self.description.a_m, dtype=float)

    @property
    def link_radius_m(self) -> float:
        """Collision capsule radius [m]."""
        return self.description.link_radius_m

    @property
    def arm_length_m(self) -> float:
        """Straight arm length, joint 1 to tip [m]."""
        return self.description.arm_length_m

    @cached_property
    def q_lower(self) -> np.ndarray:
        """Lower configuration limits (rail [m], joints [rad])."""
        return np.array(self.model.lowerPositionLimit, dtype=float)

    @cached_property
    def q_upper(self) -> np.ndarray:
        """Upper configuration limits (rail [m], joints [rad])."""
        return np.array(self.model.upperPositionLimit, dtype=float)

    @cached_property
    def velocity_limit(self) -> np.ndarray:
        """Velocity limits (rail [m/s], joints [rad/s])."""
        d = self.description
        return np.r_[d.rail_velocity_limit_m_s, np.full(self.n_joints, d.joint_velocity_limit_rad_s)]

    def q_straight(self, rail_m: float = 0.0) -> np.ndarray:
        """The straight configuration (all joint angles 0) at a rail position [m]."""
        q = np.zeros(self.nq)
        q[0] = rail_m
        return q

    # ------------------------------------------------------------- validation
    def check_configuration(self, q: np.ndarray, field_name: str = "q") -> np.ndarray:
        """Return ``q`` as a float array, or raise :class:`InputError` if malformed.

        Checks shape and finiteness (limits are checked by :meth:`within_limits`).
        """
        arr = np.asarray(q, dtype=float).reshape(-1) if np.ndim(q) <= 1 else np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise InputError(field_name, np.shape(q), f"shape ({self.nq},): [rail_m, {self.n_joints} angles_rad]")
        if not np.all(np.isfinite(arr)):
            raise InputError(field_name, arr.tolist(), "finite numbers")
        return arr

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True if ``q`` is inside the joint and rail limits (up to ``tol``)."""
        return bool(np.all(q >= self.q_lower - tol) and np.all(q <= self.q_upper + tol))

    def rows_within_limits(self, q_batch: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """:meth:`within_limits` of each row of an (N, nq) array, shape (N,) bool."""
        return np.all((q_batch >= self.q_lower - tol) & (q_batch <= self.q_upper + tol), axis=1)

    # ------------------------------------------------------------- kinematics
    def forward(self, q: np.ndarray) -> None:
        """Run Pinocchio forward kinematics and frame placements into ``self.data``."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """World positions of joints 1..n and the tip, shape (n+1, 3) [m]."""
        self.forward(q)
        pts = [self.data.oMi[j].translation for j in self.joint_ids]
        pts.append(self.data.oMf[self.tip_frame_id].translation)
        return np.array(pts)

    @cached_property
    def batch_kinematics(self) -> BatchKinematics:
        """Vectorised numpy forward kinematics of this model (:class:`hrmopt.kinematics.BatchKinematics`)."""
        return BatchKinematics(self.model, self.tip_frame_id, self.joint_ids)

    def link_ends_batch(self, qs: np.ndarray) -> np.ndarray:
        """Link ends (joints 1..n and the tip) of many configurations, shape (M, n+1, 3) [m].

        Vectorised numpy forward kinematics built from the Pinocchio model, equal to :meth:`joint_positions`.
        """
        return self.batch_kinematics.link_ends(qs)

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """World position of the tip [m]."""
        self.forward(q)
        return self.data.oMf[self.tip_frame_id].translation.copy()

    def tip_pose(self, q: np.ndarray) -> pin.SE3:
        """World placement of the tip frame (x axis = camera / last-link direction)."""
        self.forward(q)
        return self.data.oMf[self.tip_frame_id].copy()

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6 x nq tip Jacobian in the world-aligned tip frame (linear rows first)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)

    # ---------------------------------------------------------------- geometry
    def _capsule_model(self) -> pin.GeometryModel:
        """Collision model with one Coal capsule per link (from the URDF cylinders)."""
        r = self.link_radius_m
        gm = pin.GeometryModel()
        for i, a in enumerate(self.description.a_m, start=1):
            jid = self.model.getJointId(f"joint_{i}")
            # Capsule axis is its local z; rotate z onto the link's x axis, centre mid-link.
            placement = pin.SE3(pin.rpy.rpyToMatrix(0.0, math.pi / 2, 0.0), np.array([a / 2, 0.0, 0.0]))
            geom = pin.GeometryObject(f"link_{i}_capsule", jid, placement, coal.Capsule(r, a))
            gm.addGeometryObject(geom)
        return gm

    def capsule_segments(self, q: np.ndarray) -> np.ndarray:
        """End points of each link capsule's axis, shape (n, 2, 3) [m]."""
        pts = self.joint_positions(q)
        return np.stack([pts[:-1], pts[1:]], axis=1)

    def __repr__(self) -> str:
        d = self.description
        links = f"link_length_m={d.link_length_m}" if d.link_lengths_m is None else f"link_lengths_m={d.link_lengths_m}"
        return f"HRM(n_joints={d.n_joints}, {links}, link_radius_m={d.link_radius_m})"

