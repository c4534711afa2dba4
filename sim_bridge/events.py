"""Scene events and fault injections: parsing `T:NAME[:ARG...]`, validation, and the MAVLink event ids.

Names are the DRAGON_SIM_EVENT entries of params/mavlink/dragon.xml without the prefix, lower case. Arguments
(see `EVENT_SPECS`) are checked when an event is parsed or received, so a bad event is rejected with a clear
message (or a DENIED ACK) and changes nothing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from params.mavlink import dragon as mavlink


@dataclass(frozen=True)
class EventSpec:
    mav_id: int | None      # None: a scheduled (`--event`) fault only, not in the dialect
    args: tuple[str, ...]  # argument names
    n_required: int
    help: str


EVENT_SPECS = {
    "release_object": EventSpec(mavlink.DRAGON_SIM_EVENT_RELEASE_OBJECT, (), 0, "the hand releases the object"),
    "grab_object": EventSpec(mavlink.DRAGON_SIM_EVENT_GRAB_OBJECT, (), 0, "the hand holds the object again"),
    "release_on_grip": EventSpec(None, ("force",), 1, "from now on the hand lets go of the object once every end "
                                 "effector presses it with FORCE N or more (a person handing it over)"),
    "pull_object": EventSpec(None, ("fx", "fy", "fz", "duration"), 4,
                             "pulls the object with (FX, FY, FZ) N (ENU) for DURATION s (pulls it out of a grasp)"),
    "push_plate": EventSpec(mavlink.DRAGON_SIM_EVENT_PUSH_PLATE, ("fx", "fy", "duration"), 0,
                            "marker for a plate push phase; with FX:FY:DURATION also pushes the plate (N, ENU)"),
    "mocap_dropout": EventSpec(mavlink.DRAGON_SIM_EVENT_MOCAP_DROPOUT, ("duration",), 1,
                               "no motion-capture samples for DURATION s"),
    "mocap_latency": EventSpec(mavlink.DRAGON_SIM_EVENT_MOCAP_LATENCY, ("latency",), 1,
                               "extra motion-capture latency [s] from now on"),
    "rotor_loss": EventSpec(mavlink.DRAGON_SIM_EVENT_ROTOR_LOSS, ("rotor", "fraction"), 2,
                            "rotor module ROTOR keeps FRACTION of its thrust (both fans)"),
    "servo_stuck": EventSpec(mavlink.DRAGON_SIM_EVENT_SERVO_STUCK, ("servo", "stuck"), 1,
                             "servo SERVO (wire order) freezes where it is; STUCK=0 frees it"),
    "noise_scale": EventSpec(mavlink.DRAGON_SIM_EVENT_NOISE_SCALE, ("scale",), 1, "sensor noise scale factor"),
    "battery_soc": EventSpec(mavlink.DRAGON_SIM_EVENT_BATTERY_SOC, ("soc",), 1, "the pack's state of charge drops to SOC (0..1): a sagging or "
                             "failing pack"),
    "imu_dropout": EventSpec(mavlink.DRAGON_SIM_EVENT_IMU_DROPOUT, ("duration",), 1, "no IMU samples for DURATION s"),
}
EVENT_BY_ID = {s.mav_id: name for name, s in EVENT_SPECS.items() if s.mav_id is not None}


class EventError(ValueError):
    """An event that cannot be applied; the message says why."""


@dataclass(frozen=True)
class SimEvent:
    time: float
    name: str
    args: tuple[float, ...] = ()

    def as_dict(self) -> dict:
        return {"time": self.time, "name": self.name, "args": list(self.args)}


def check_event(name: str, args, n_rotors: int, n_servos: int, scene: str, time: float = 0.0) -> SimEvent:
    """Validate an event against the robot and scene; returns it or raises EventError."""
    if name not in EVENT_SPECS:
        raise EventError(f"unknown event '{name}'; known events: {', '.join(sorted(EVENT_SPECS))}")
    spec = EVENT_SPECS[name]
    args = tuple(float(a) for a in args)
    if not spec.n_required <= len(args) <= len(spec.args):
        want = ":".join(a.upper() for a in spec.args) or "no arguments"
        raise EventError(f"event '{name}' takes {want} ({spec.n_required} required), got {len(args)} argument(s)")
    if not all(math.isfinite(a) for a in args) or not math.isfinite(time) or time < 0:
        raise EventError(f"event '{name}': time and arguments must be finite numbers, time >= 0")
    if name in ("release_object", "grab_object", "release_on_grip", "pull_object") and scene not in ("box", "cylinder"):
        raise EventError(f"event '{name}' needs a scene with a held object (box, cylinder), not '{scene}'")
    if name == "push_plate":
        if scene not in ("plate", "hatch"):
            raise EventError(f"event 'push_plate' needs a plate scene (plate, hatch), not '{scene}'")
        if args and len(args) != 3:
            raise EventError("event 'push_plate' takes no arguments (marker) or FX:FY:DURATION")
        if args and not (abs(args[0]) <= 200 and abs(args[1]) <= 200 and 0 < args[2] <= 600):
            raise EventError("event 'push_plate': |FX|, |FY| <= 200 N and 0 < DURATION <= 600 s")
    if name == "release_on_grip" and not 0 < args[0] <= 200:
        raise EventError(f"event 'release_on_grip': force must be in (0, 200] N, got {args[0]}")
    if name == "pull_object" and not (max(abs(a) for a in args[:3]) <= 200 and 0 < args[3] <= 60):
        raise EventError("event 'pull_object': |FX|, |FY|, |FZ| <= 200 N and 0 < DURATION <= 60 s")
    if name == "battery_soc" and not 0 <= args[0] <= 1:
        raise EventError(f"event 'battery_soc': soc must be in [0, 1], got {args[0]}")
    if name == "imu_dropout" and not 0 < args[0] <= 3600:
        raise EventError(f"event 'imu_dropout': duration must be in (0, 3600] s, got {args[0]}")
    if name == "mocap_dropout" and not 0 < args[0] <= 3600:
        raise EventError(f"event 'mocap_dropout': duration must be in (0, 3600] s, got {args[0]}")
    if name == "mocap_latency" and not 0 <= args[0] <= 1.0:
        raise EventError(f"event 'mocap_latency': latency must be in [0, 1] s, got {args[0]}")
    if name == "rotor_loss":
        if args[0] != int(args[0]) or not 0 <= args[0] < n_rotors:
            raise EventError(f"event 'rotor_loss': rotor must be an integer in [0, {n_rotors - 1}], got {args[0]}")
        if not 0 <= args[1] <= 1:
            raise EventError(f"event 'rotor_loss': fraction must be in [0, 1], got {args[1]}")
    if name == "servo_stuck":
        if args[0] != int(args[0]) or not 0 <= args[0] < n_servos:
            raise EventError(f"event 'servo_stuck': servo must be an integer in [0, {n_servos - 1}], got {args[0]}")
        if len(args) > 1 and args[1] not in (0.0, 1.0):
            raise EventError(f"event 'servo_stuck': STUCK must be 0 or 1, got {args[1]}")
    if name == "noise_scale" and not 0 <= args[0] <= 100:
        raise EventError(f"event 'noise_scale': scale must be in [0, 100], got {args[0]}")
    return SimEvent(float(time), name, args)


def parse_event(text: str, n_rotors: int, n_servos: int, scene: str) -> SimEvent:
    """Parse `T:NAME[:ARG...]` (T in simulated seconds)."""
    parts = text.strip().split(":")
    if len(parts) < 2:
        raise EventError(f"event '{text}': expected T:NAME[:ARG...], e.g. 2.5:release_object")
    try:
        t = float(parts[0])
        args = [float(a) for a in parts[2:]]
    except ValueError:
        raise EventError(f"event '{text}': time and arguments must be numbers") from None
    return check_event(parts[1].strip().lower(), args, n_rotors, n_servos, scene, t)


# the arguments a live event carries where it differs from its spec: the wire has two argument slots; a live
# push_plate is a marker and a live servo_stuck always sticks
LIVE_ARG_COUNT = {"push_plate": 0, "servo_stuck": 1}


def live_arg_count(name: str) -> int:
    """How many of the event's arguments COMMAND_LONG(MAV_CMD_DRAGON_SIM_EVENT) carries (param2, param3)."""
    return LIVE_ARG_COUNT.get(name, len(EVENT_SPECS[name].args))


def event_from_command(param1: float, param2: float, param3: float, n_rotors: int, n_servos: int, scene: str,
                       time: float) -> SimEvent:
    """COMMAND_LONG(MAV_CMD_DRAGON_SIM_EVENT) -> event; param2, param3 are its first arguments."""
    if not math.isfinite(param1) or int(param1) not in EVENT_BY_ID or param1 != int(param1):
        raise EventError(f"unknown DRAGON_SIM_EVENT id {param1!r}")
    name = EVENT_BY_ID[int(param1)]
    return check_event(name, [param2, param3][:live_arg_count(name)], n_rotors, n_servos, scene, time)
