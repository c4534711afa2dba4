"""What crosses the SITL link, as Python objects: one sensor frame (bridge -> flight stack) and one actuator
command (flight stack -> bridge), in wire units and frames (NED/FRD, counts, duty; docs/sitl_protocol.md).
The MAVLink codec maps these 1:1 onto messages; the in-process Simulator API returns and takes them directly.
The `Wire*` names keep them apart from the flight stack's decoded types in hal/types.py (SI, ENU/FLU).
"""
from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields

import numpy as np


@dataclass(frozen=True)
class WireImuSample:
    time_s: float
    gyro: np.ndarray  # rad/s, FRD
    accel: np.ndarray  # m/s^2 specific force, FRD


@dataclass(frozen=True)
class PoseSample:
    """A motion-capture pose: `time_s` is when it was taken (latency is in when it is delivered)."""
    time_s: float
    position: np.ndarray  # NED
    q: np.ndarray  # w, x, y, z, FRD -> NED


@dataclass(frozen=True)
class ObjectPoseSample:
    object_id: int
    name: str
    pose: PoseSample


@dataclass(frozen=True)
class WireServoStates:
    time_s: float
    position: np.ndarray  # int16 counts, wire order (joints, then gimbal roll/pitch per link)
    velocity: np.ndarray  # rad/s
    load: np.ndarray  # int16 torque units
    error: np.ndarray  # uint8: 0 ok, 1 stuck, 2 overload


@dataclass(frozen=True)
class WireBatteryState:
    time_s: float
    voltage: float  # V (pack)
    current: float  # A
    remaining_percent: int


@dataclass(frozen=True)
class WireGroundTruth:
    time_s: float
    root_position: np.ndarray  # NED
    root_q: np.ndarray  # FRD -> NED
    cog_position: np.ndarray  # NED
    cog_velocity: np.ndarray  # NED
    root_rates: np.ndarray  # FRD


@dataclass(frozen=True)
class WireSensorFrame:
    """Everything the bridge sends for frame `seq` at simulation time `time_s` (in protocol order)."""
    seq: int
    time_s: float
    period_s: float
    lockstep: bool
    imu: tuple[WireImuSample, ...]
    mocap: tuple[PoseSample, ...]
    servo: WireServoStates
    battery: WireBatteryState | None
    objects: tuple[ObjectPoseSample, ...]
    truth: WireGroundTruth
    events: tuple = ()  # SimEvents applied in the period that ended with this frame

    @property
    def time_usec(self) -> int:
        return int(round(self.time_s * 1e6))


@dataclass(frozen=True)
class ActuatorCommand:
    """DRAGON_ACTUATOR_COMMAND: ESC duty per fan, servo targets in counts, torque-enable bitmask."""
    frame_seq: int
    time_usec: int
    armed: bool
    esc_duty: np.ndarray
    servo_target: np.ndarray  # int counts
    servo_torque_enable: int = 0xFFFFFFFF
    extras: dict = field(default_factory=dict, compare=False)
    # (n_fans, n_servos) this command has passed `validate` for, when it cannot change any more (see there)
    _valid_for: tuple = field(default=(), init=False, compare=False, repr=False)

    def validate(self, n_fans: int, n_servos: int) -> None:
        """Raise ValueError (the message says what) unless the command fits the robot and the wire ranges.
        (Range checks on Python lists: for a few values that is cheaper than numpy reductions, and it runs for
        every received command.) A command whose arrays are read-only and own their data (as the codec makes
        them) is checked once: the bridge's decoder and the simulator both validate every command."""
        if self._valid_for == (n_fans, n_servos):
            return
        duty = np.asarray(self.esc_duty, dtype=float)
        tgt = np.asarray(self.servo_target)
        if duty.shape != (n_fans,):
            raise ValueError(f"expected {n_fans} ESC duties, got {duty.shape[0] if duty.ndim else 'a scalar'}")
        if tgt.shape != (n_servos,):
            raise ValueError(f"expected {n_servos} servo targets, got {tgt.shape[0] if tgt.ndim else 'a scalar'}")
        if not all(0.0 <= d <= 1.0 for d in duty.tolist()):  # also false for NaN
            raise ValueError("ESC duties must be finite and in [0, 1]")
        if tgt.dtype.kind not in "iu":
            if not np.all(np.isfinite(tgt)) or np.any(tgt != np.round(tgt)):
                raise ValueError("servo targets must be integer counts")
        if n_servos:
            counts = tgt.tolist()
            if not (min(counts) >= -32768 and max(counts) <= 32767):
                raise ValueError("servo targets must be int16 counts")
        if self.frame_seq < 0 or self.time_usec < 0:
            raise ValueError("frame_seq and time_usec must be non-negative")
        if duty is self.esc_duty and tgt is self.servo_target and _frozen(duty) and _frozen(tgt):
            object.__setattr__(self, "_valid_for", (n_fans, n_servos))


def _frozen(a: np.ndarray) -> bool:
    """Read-only and owning its data (so no writable view of it exists elsewhere)."""
    return not a.flags.writeable and a.base is None


def fast_constructor(cls):
    """A constructor of the frozen dataclass `cls` taking all its fields in order, which sets the instance's
    __dict__ at once: the __init__ dataclasses generate for a frozen class sets the fields one by one through
    object.__setattr__, a third of the Python cost of the simulator's per-frame objects. The same instance
    (equality, repr, hash); only for classes without __post_init__ and whose fields all take part in __init__."""
    names = [f.name for f in fields(cls)]
    if hasattr(cls, "__post_init__") or any(not f.init or f.default_factory is not MISSING for f in fields(cls)):
        raise TypeError(f"{cls.__name__}: fast_constructor needs plain fields and no __post_init__")
    scope = {"new": object.__new__, "set_dict": object.__setattr__, "cls": cls}
    exec(f"def make({', '.join(names)}):\n    o = new(cls)\n"  # noqa: S102 - generated from the dataclass' fields
         f"    set_dict(o, '__dict__', {{{', '.join(f'{n!r}: {n}' for n in names)}}})\n    return o\n", scope)
    make = scope["make"]
    make.__doc__ = f"{cls.__name__}({', '.join(names)}), built at once (link_types.fast_constructor)"
    return make
