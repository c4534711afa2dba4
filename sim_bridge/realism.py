"""The realistic profile's per-frame models that sit between the flight stack's hardware units and the physics:
the ESC's real duty -> thrust curve, the servos' own gains and the way they report their state. All vectorised
over fans / servos and run once per frame or per sensor sample (never per physics step).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from params.robot_description import RobotDescription
from sim_bridge.hardware import EscThrustMap
from sim_bridge.model import ModelOptions
from sim_bridge.profiles import Profile, RobotDraws, ServoPhysics, servo_physics


class EscCurve:
    """The thrust a fan really gives for a duty: the description's bench tables (one per reference voltage,
    jsk_dragon.md 2.4) interpolated linearly in battery voltage, beyond the end tables scaled by (V/V_ref)^1.5,
    times the fan's own thrust coefficient. The lab's firmware instead picks the nearest table and scales it by
    (V_ref/V)^1.5: the two agree only at the reference voltages (up to ~2 % apart between them). The flight
    stack's driver with ESC_V_BLEND 1 blends the duties of the two tables around V, which comes within 0.003-0.08 %
    of this curve. `interpolate` False keeps the flight stack's own map, `esc_map` (then only the per-fan
    coefficient differs)."""

    def __init__(self, esc_map: EscThrustMap, thrust_factor: np.ndarray, interpolate: bool = True):
        self.map, self.interpolate = esc_map, bool(interpolate)
        order = np.argsort(esc_map.voltages)
        self.volts = [float(esc_map.voltages[k]) for k in order]
        self.factor = np.asarray(thrust_factor, float)

    @property
    def kernel_mode(self) -> int:
        """period_kernel.fan_targets' `interpolate`: 1 the bench tables interpolated; else the flight stack's map,
        0 with the nearest table, 2 blended around the voltage (EscThrustMap.voltage_blend)."""
        return 1 if self.interpolate else (2 if self.map.voltage_blend else 0)

    def thrust(self, duties: list, voltage: float) -> np.ndarray:
        v = self.volts
        if not self.interpolate:
            return np.array(self.map.thrust(duties, voltage)) * self.factor
        if voltage <= v[0] or voltage >= v[-1]:
            ref = v[0] if voltage <= v[0] else v[-1]
            base = np.array(self.map.thrust(duties, ref)) * (voltage / ref) ** 1.5
        else:
            k = next(i for i in range(len(v) - 1) if v[i] <= voltage <= v[i + 1])
            w = (voltage - v[k]) / (v[k + 1] - v[k])
            base = (1.0 - w) * np.array(self.map.thrust(duties, v[k])) + w * np.array(self.map.thrust(duties, v[k + 1]))
        return base * self.factor


def servo_models(profile: Profile, desc: RobotDescription) -> list[ServoPhysics]:
    """Per servo (wire order: joints, then gimbal roll/pitch per link) its Dynamixel model at the joint."""
    pwm = profile["servo_common"]["pwm_limit"]
    joint, gimbal = servo_physics(profile["joint_servo"], pwm), servo_physics(profile["gimbal_servo"], pwm)
    return [joint] * desc.n_joints + [gimbal] * (2 * desc.n_links)


def realistic_model_options(base: ModelOptions, profile: Profile, draws: RobotDraws,
                            servos: list[ServoPhysics]) -> ModelOptions:
    return replace(base, body_errors=tuple((n, m, c, i) for n, (m, c, i) in draws.body_errors.items()),
                   rotor_time_constant=profile["rotor"]["time_constant_s"],
                   fan_yaw_gear=tuple(float(v) for v in draws.drag_ratio),
                   servo_gains=tuple((s.kp, s.kv, s.max_torque) for s in servos))


class ServoReadout:
    """What a Dynamixel bus read returns: the state at the read instant, `read_latency` before the frame (taken
    at the sensor sample instants), its encoder count, and the velocity the servo computes from its encoder:
    the count difference since the previous read over the read interval, in the servo's velocity LSB
    (so it is quantised twice: encoder counts, then the velocity unit)."""

    def __init__(self, servos: list[ServoPhysics], count_scale: np.ndarray):
        self.latency = np.array([s.read_latency for s in servos])
        self.lsb = np.array([s.velocity_lsb for s in servos])
        self.count_scale = np.asarray(count_scale, float)
        self.max_latency = float(self.latency.max())
        self.reset()

    def reset(self) -> None:
        self.samples: list[tuple[float, np.ndarray, np.ndarray]] = []  # (t, angles, torques), ascending t
        self.prev: tuple | None = None  # previous read: (t, counts, reported velocity)

    def capture(self, t: float, angles: np.ndarray, torques: np.ndarray) -> None:
        self.samples.append((t, angles, torques))
        while len(self.samples) > 2 and self.samples[1][0] <= t - self.max_latency - 1e-9:
            self.samples.pop(0)

    def read(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(angles, torques, reported velocity) of the read for the frame at t (the newest sample at least the
        read latency old; the oldest kept if none is)."""
        due = t - self.max_latency + 1e-9
        pick = self.samples[0]
        for s in self.samples:
            if s[0] <= due:
                pick = s
        ts, angles, torques = pick
        counts = np.rint(angles / self.count_scale)
        if self.prev is None or ts <= self.prev[0]:
            velocity = np.zeros_like(angles) if self.prev is None else self.prev[2]
        else:
            raw = (counts - self.prev[1]) * self.count_scale / (ts - self.prev[0])
            velocity = np.rint(raw / self.lsb) * self.lsb
        self.prev = (ts, counts, velocity)
        return angles, torques, velocity
