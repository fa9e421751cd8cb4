"""Emulated HRM hardware on pseudo-terminals: a Dynamixel bus and a Modbus rail drive.

The real dynamixel-sdk and minimalmodbus code paths run against these devices,
so tests and demos need no hardware::

    with emulated_hardware(load_hardware_config(), time_scale=5.0,
                           initial_q=traj.q_start) as hw:
        result = Executor(hw.config, time_scale=5.0).run(traj)
        hw.bus.goal_writes()      # every goal the servos received

``hw.config`` is the given configuration with its ports replaced by the pty
paths (``hw.bus_port``, ``hw.rail_port``). By default the devices run in their
own process (:mod:`.process`), so the host's CPU load cannot delay their
answers beyond what the emulated wire time says; ``hw.bus`` and ``hw.rail``
then forward attribute reads and method calls to it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ...errors import InputError
from ..config import HardwareConfig, load_hardware_config
from ..control_table import MODELS
from ..units import rad_to_counts
from .dynamixel_bus import BusRecord, DynamixelBus
from .faults import BUS_FAULTS, RAIL_FAULTS, Fault
from .modbus_rail import ModbusRail, RailRecord
from .physics import ArmPhysics, PhysicsSpec, StopHit
from .process import EmulatorProcess, EmulatorSpec, RemoteDevice
from .servo import EmulatedServo

__all__ = [
    "ArmPhysics",
    "BUS_FAULTS",
    "KINEMATIC",
    "PhysicsSpec",
    "StopHit",
    "RAIL_FAULTS",
    "BusRecord",
    "DynamixelBus",
    "EmulatedHardware",
    "EmulatedServo",
    "Fault",
    "ModbusRail",
    "RailRecord",
    "RemoteDevice",
    "build_devices",
    "emulated_hardware",
    "start_emulated_hardware",
]


@dataclass
class EmulatedHardware:
    """A running emulated bus + rail and the configuration that points at them.

    ``bus`` / ``rail`` are the devices themselves (in-process) or
    :class:`RemoteDevice` forwarders to the emulator process.
    """

    bus: Any
    rail: Any
    config: HardwareConfig
    process: EmulatorProcess | None = field(default=None, repr=False)

    @property
    def bus_port(self) -> str:
        """tty path of the emulated Dynamixel bus."""
        return str(self.bus.port)

    @property
    def rail_port(self) -> str:
        """tty path of the emulated rail drive."""
        return str(self.rail.port)

    def stop(self) -> None:
        """Stop both emulators (idempotent)."""
        if self.process is not None:
            self.process.stop()
            return
        self.bus.stop()
        self.rail.stop()


#: ``physics=KINEMATIC``: the no-load emulator, each output follows its profile exactly.
KINEMATIC = None
#: The default physics: gravity-loaded joints with true parameters drawn from seed 0.
DEFAULT_PHYSICS = PhysicsSpec()


def build_devices(config: HardwareConfig, time_scale: float = 1.0, faults: Iterable[Fault] = (),
                  initial_q: np.ndarray | None = None, models: Mapping[int, str] | None = None,
                  rail_homed: bool = True, physics: PhysicsSpec | None = DEFAULT_PHYSICS
                  ) -> tuple[DynamixelBus, ModbusRail]:
    """The emulated bus and rail drive (not started); see :func:`start_emulated_hardware`."""
    faults = tuple(faults)
    q0 = np.zeros(1 + config.n_joints) if initial_q is None else np.asarray(initial_q, dtype=float)
    if initial_q is None:
        q0[0] = config.rail.zero_offset_m
    models = dict(models or {})
    servos = [
        EmulatedServo(j.id, MODELS[models.get(j.id, j.model)],
                      rad_to_counts(float(q0[1 + i]), j.sign, j.zero_offset_counts), baud=config.bus.baud)
        for i, j in enumerate(config.joints)
    ]
    if physics is not None:
        arm = ArmPhysics(servos, [j.sign for j in config.joints], [j.zero_offset_counts for j in config.joints],
                         [(rad_to_counts(j.lower_rad, j.sign, j.zero_offset_counts),
                           rad_to_counts(j.upper_rad, j.sign, j.zero_offset_counts)) for j in config.joints], physics)
        for i, servo in enumerate(servos):
            servo.physics, servo.index = arm, i
    bus = DynamixelBus(servos, time_scale=time_scale, faults=[f for f in faults if f.on_bus], baud=config.bus.baud)
    bus.physics = arm if physics is not None else None
    rail = ModbusRail(config.rail, time_scale=time_scale, position_m=float(q0[0]),
                      faults=[f for f in faults if not f.on_bus], homed=rail_homed)
    return bus, rail


def start_emulated_hardware(config: HardwareConfig | None = None, time_scale: float = 1.0,
                            faults: Iterable[Fault] = (), initial_q: np.ndarray | None = None,
                            models: Mapping[int, str] | None = None, rail_homed: bool = True,
                            own_process: bool = True, physics: PhysicsSpec | None = DEFAULT_PHYSICS
                            ) -> EmulatedHardware:
    """Start the emulators (call :meth:`EmulatedHardware.stop` when done).

    Args:
        config: Hardware configuration (default: the shipped one); IDs, signs,
            zero offsets, the bus baud rate and the rail map come from it.
        time_scale: Simulated seconds per wall second (> 1 runs faster than real time).
        faults: Faults to inject (:class:`Fault`).
        initial_q: Initial ``[rail_m, theta_1..n rad]`` (default: rail at its zero
            offset, joints at 0); one value per configured joint plus the rail.
        models: Model name each ID reports, overriding the configured one (to test
            the model check).
        rail_homed: Whether the rail drive starts homed.
        own_process: Serve the devices from a child process (default) instead of
            threads of this process.
        physics: The servos' physics (:class:`PhysicsSpec`: gravity-loaded joints whose
            true parameters are drawn from its seed; default seed 0), or
            :data:`KINEMATIC` (``None``) for the no-load model in which every output
            follows its profile exactly.
    """
    cfg = config if config is not None else load_hardware_config()
    if initial_q is not None and np.shape(initial_q) != (1 + cfg.n_joints,):
        raise InputError("initial_q", np.shape(initial_q), f"shape ({1 + cfg.n_joints},): rail + {cfg.n_joints} joints")
    kwargs = {"config": cfg, "time_scale": time_scale, "faults": tuple(faults), "initial_q": initial_q,
              "models": dict(models or {}), "rail_homed": rail_homed, "physics": physics}
    if not own_process:
        bus, rail = build_devices(**kwargs)  # type: ignore[arg-type]
        bus.start()
        rail.start()
        return EmulatedHardware(bus, rail, _host_config(cfg.with_ports(bus.port, rail.port), time_scale))
    process = EmulatorProcess(EmulatorSpec(kwargs))
    return EmulatedHardware(RemoteDevice(process, "bus", process.bus_port),
                            RemoteDevice(process, "rail", process.rail_port),
                            _host_config(cfg.with_ports(process.bus_port, process.rail_port), time_scale), process)


#: Smallest settle window the host gets against emulated devices, in wall-clock seconds.
MIN_SETTLE_WALL_S = 0.3
#: Largest Bus Watchdog the register holds [ms] (address 98: 1..127, unit 20 ms).
MAX_WATCHDOG_MS = 2540


#: Largest rail communication timeout the host writes to the emulated drive [ms] (the configuration's limit).
MAX_COMM_TIMEOUT_MS = 60000


def _host_config(cfg: HardwareConfig, time_scale: float) -> HardwareConfig:
    """The configuration the host uses against the emulator.

    The settle window (arm back on plan before the rail moves) is simulated time, so a fast time
    scale shrinks it: 0.5 s at 10x is 50 ms of wall clock, which a busy machine can miss. It is
    kept at :data:`MIN_SETTLE_WALL_S` of wall clock at least. The Bus Watchdog the host writes to
    the servos is simulated time too (500 ms at 5x is 100 ms of wall clock: one late status packet
    and its retry on a loaded machine trip it, and the tripped servos freeze their goals mid-run):
    it is stretched by the time scale, to the register's largest value (127 x 20 ms) at most, and
    so is the rail drive's communication timeout (to :data:`MAX_COMM_TIMEOUT_MS` at most).
    """
    settle = max(cfg.execution.settle_timeout_s, MIN_SETTLE_WALL_S * time_scale)
    bus, rail = cfg.bus, cfg.rail
    if bus.watchdog_ms > 0:
        stretched = 20 * math.ceil(bus.watchdog_ms * time_scale / 20)
        bus = replace(bus, watchdog_ms=min(MAX_WATCHDOG_MS, max(bus.watchdog_ms, stretched)))
    if rail.comm_timeout_ms > 0:  # likewise the rail drive's communication timeout (1 s at 10x: 100 ms of wall clock)
        stretched = math.ceil(rail.comm_timeout_ms * time_scale)
        rail = replace(rail, comm_timeout_ms=min(MAX_COMM_TIMEOUT_MS, max(rail.comm_timeout_ms, stretched)))
    return replace(cfg, bus=bus, rail=rail, execution=replace(cfg.execution, settle_timeout_s=settle))


@contextmanager
def emulated_hardware(config: HardwareConfig | None = None, time_scale: float = 1.0,
                      faults: Iterable[Fault] = (), initial_q: np.ndarray | None = None,
                      models: Mapping[int, str] | None = None, rail_homed: bool = True,
                      own_process: bool = True, physics: PhysicsSpec | None = DEFAULT_PHYSICS
                      ) -> Iterator[EmulatedHardware]:
    """Context manager around :func:`start_emulated_hardware` (stops the emulators on exit)."""
    hw = start_emulated_hardware(config, time_scale, faults, initial_q, models, rail_homed, own_process, physics)
    try:
        yield hw
    finally:
        hw.stop()
