"""Simulation profiles: `ideal` (the simulated robot is its description exactly: today's world, bit for bit) and
`realistic` (sim_bridge/profiles/realistic.yaml: the robot as built, every figure with its source), or a user
file in the same schema. A profile is a flat table of numbers; `draw_robot` turns its spreads into one robot
per seed (its own child of the simulator's SeedSequence, so the ideal streams are untouched).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from params.robot_description import RobotDescription
from params.yaml_load import safe_load as yaml_safe_load

PROFILE_DIR = Path(__file__).with_name("profiles")
PROFILE_NAMES = ("ideal", "realistic")

# section -> key -> allowed [lo, hi]
_SERVO_KEYS = {"gear_ratio": (0.1, 100.0), "stall_torque_nm": (0.01, 100.0), "no_load_speed": (0.1, 100.0),
               "position_p_gain": (1.0, 16383.0), "position_d_gain": (0.0, 16383.0),
               "encoder_counts": (16.0, 1e6), "velocity_lsb": (1e-5, 1.0), "write_latency_s": (0.0, 0.1),
               "read_latency_s": (0.0, 0.1)}
SCHEMA: dict[str, dict[str, tuple[float, float]]] = {
    "body": {"mass_sigma": (0.0, 0.3), "com_sigma_m": (0.0, 0.05), "inertia_sigma": (0.0, 0.5)},
    "rotor": {"thrust_coeff_sigma": (0.0, 0.3), "time_constant_s": (0.0, 0.5), "drag_torque_ratio_m": (0.0, 0.1),
              "drag_ratio_sigma": (0.0, 1.0), "max_speed_hz": (10.0, 5000.0), "esc_curve": (0.0, 1.0),
              "force_noise_n": (0.0, 10.0)},
    "imu": {"rate_hz": (1.0, 1000.0), "gyro_noise_density": (0.0, 0.1), "accel_noise_density": (0.0, 1.0),
            "gyro_lpf_hz": (0.1, 10000.0), "accel_lpf_hz": (0.1, 10000.0), "gyro_bias_sigma": (0.0, 1.0),
            "accel_bias_sigma": (0.0, 10.0), "gyro_random_walk": (0.0, 0.1), "accel_random_walk": (0.0, 1.0),
            "rotor_mass_kg": (0.0, 1.0), "balance_grade_mm_s": (0.0, 100.0), "gyro_vibration_ratio": (0.0, 10.0)},
    "mocap": {"rate_hz": (1.0, 1000.0), "latency_s": (0.0, 0.2), "jitter_mean_s": (0.0, 0.1),
              "position_noise_m": (0.0, 0.1), "attitude_noise_rad": (0.0, 0.1), "dropout_prob": (0.0, 0.5)},
    "joint_servo": dict(_SERVO_KEYS),
    "gimbal_servo": dict(_SERVO_KEYS),
    "servo_common": {"pwm_limit": (1.0, 10000.0)},
}


class ProfileError(ValueError):
    """A profile name or file that cannot be used (one message naming the file, key and allowed values)."""


@dataclass(frozen=True)
class Profile:
    """A validated realistic-type profile: `values[section][key]` numbers, `sources` beside them."""
    name: str
    origin: str  # built-in name or file path
    values: dict
    sources: dict

    def __getitem__(self, section: str) -> dict:
        return self.values[section]

    def table(self) -> list[tuple[str, float, str]]:
        """(section.key, value, source) rows in schema order (the report's profile table)."""
        return [(f"{s}.{k}", self.values[s][k], self.sources[s][k]) for s in SCHEMA for k in SCHEMA[s]]


def load_profile(name_or_path: str) -> Profile | None:
    """'ideal' -> None (today's world), 'realistic' -> the packaged profile, else a YAML file of that schema.
    Raises ProfileError with one clear message."""
    if name_or_path == "ideal":
        return None
    if name_or_path in PROFILE_NAMES:
        path = PROFILE_DIR / f"{name_or_path}.yaml"
    else:
        path = Path(name_or_path)
        if path.suffix.lower() not in (".yaml", ".yml"):
            raise ProfileError(f"unknown profile '{name_or_path}'; use ideal, realistic or a FILE.yaml")
        if not path.is_file():
            raise ProfileError(f"profile file {name_or_path}: no such file")
    try:
        raw = yaml_safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ProfileError(f"profile file {path}: cannot read it as YAML ({e.__class__.__name__})") from None
    return parse_profile(raw, str(path) if name_or_path not in PROFILE_NAMES else name_or_path)


def parse_profile(raw, origin: str) -> Profile:
    if not isinstance(raw, dict):
        raise ProfileError(f"profile {origin}: expected a mapping of sections")
    name = raw.get("name", Path(origin).stem)
    extra = set(raw) - set(SCHEMA) - {"name"}
    if extra:
        raise ProfileError(f"profile {origin}: unknown section(s) {sorted(extra)}; allowed: {list(SCHEMA)}")
    values, sources = {}, {}
    for section, keys in SCHEMA.items():
        sec = raw.get(section)
        if not isinstance(sec, dict):
            raise ProfileError(f"profile {origin}: section '{section}' missing or not a mapping")
        unknown = set(sec) - set(keys)
        if unknown:
            raise ProfileError(f"profile {origin}: {section}: unknown key(s) {sorted(unknown)}; allowed: {list(keys)}")
        values[section], sources[section] = {}, {}
        for key, (lo, hi) in keys.items():
            where = f"profile {origin}: {section}.{key}"
            entry = sec.get(key)
            if not isinstance(entry, dict) or set(entry) != {"value", "source"}:
                raise ProfileError(f"{where}: expected {{value: NUMBER, source: TEXT}}")
            v, src = entry["value"], entry["source"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ProfileError(f"{where}={v!r} is invalid; allowed: a number in [{lo:g}, {hi:g}]")
            if not isinstance(src, str) or not src.strip():
                raise ProfileError(f"{where}: every figure needs a non-empty source")
            values[section][key], sources[section][key] = float(v), src.strip()
    return Profile(str(name), origin, values, sources)


# ------------------------------------------------------------------------------------------------ servos
@dataclass(frozen=True)
class ServoPhysics:
    """A Dynamixel-class position servo seen at the joint: P loop on the encoder driving a DC motor through the
    PWM, tau = tau_stall clip(KPP e_counts / pwm_limit) - (tau_stall / w_0) w (motor line), times the gear."""
    kp: float  # Nm/rad at the joint
    kv: float  # Nm s/rad at the joint (back-EMF line, plus the loop's D term)
    max_torque: float  # Nm at the joint
    max_speed: float  # rad/s at the joint
    velocity_lsb: float  # rad/s at the joint
    write_latency: float
    read_latency: float


def servo_physics(spec: dict, pwm_limit: float) -> ServoPhysics:
    """Joint-side gains of a Dynamixel X-series servo from its control-table gains and datasheet motor line:
    KPP = P/128, KPD = D/16 (ROBOTIS X-series control table); counts = N angle 4096 / 2 pi; torque at the joint
    = N tau_servo."""
    n = spec["gear_ratio"]
    rad_per_count = 2.0 * math.pi / spec["encoder_counts"]
    tau_s, w0 = spec["stall_torque_nm"], spec["no_load_speed"]
    kp_servo = tau_s * (spec["position_p_gain"] / 128.0) / (pwm_limit * rad_per_count)  # Nm per servo rad
    kd_servo = tau_s * (spec["position_d_gain"] / 16.0) / (pwm_limit * rad_per_count)
    kv_servo = tau_s / w0 + kd_servo
    return ServoPhysics(n * n * kp_servo, n * n * kv_servo, n * tau_s, w0 / n, spec["velocity_lsb"] / n,
                        spec["write_latency_s"], spec["read_latency_s"])


# ------------------------------------------------------------------------------------------------ draws
@dataclass
class RobotDraws:
    """One simulated robot's manufacturing draws (per seed)."""
    body_errors: dict = field(default_factory=dict)  # body name -> (mass factor, com offset xyz, inertia factor)
    thrust_factor: np.ndarray = field(default_factory=lambda: np.ones(0))  # per fan
    drag_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per fan, signed (Nm/N)
    imu_gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    imu_accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def summary(self) -> dict:
        r = lambda a: [round(float(x), 6) for x in np.ravel(a)]
        return {"body_errors": {k: {"mass_factor": round(m, 6), "com_offset_m": r(c), "inertia_factor": round(i, 6)}
                                for k, (m, c, i) in self.body_errors.items()},
                "fan_thrust_factor": r(self.thrust_factor), "fan_drag_ratio_m": r(self.drag_ratio),
                "imu_gyro_bias": r(self.imu_gyro_bias), "imu_accel_bias": r(self.imu_accel_bias)}


def body_names(desc: RobotDescription) -> list[str]:
    """The chain's mass bodies that get their own error draw (model.py's body names)."""
    names = []
    for i, link in enumerate(desc.links):
        if i > 0:
            names.append(f"inter_{desc.joints[i - 1].name}")
        names += [link.name, f"gimbal{i + 1}_roll", f"gimbal{i + 1}_pitch"]
    return names


def draw_robot(profile: Profile, desc: RobotDescription, rng: np.random.Generator) -> RobotDraws:
    """Per-body mass factor N(1, s_m) (clipped to [0.5, 1.5]), CoG offset N(0, s_c) per axis, inertia factor
    (mass factor) x N(1, s_i); per-fan thrust coefficient N(1, s_k) and drag ratio +-k_d N(1, s_d) (the pair
    counter-rotates); IMU turn-on biases N(0, s_b) per axis. Draw order is fixed (determinism)."""
    b, r, imu = profile["body"], profile["rotor"], profile["imu"]
    names = body_names(desc)
    n = len(names)
    mass = np.clip(1.0 + b["mass_sigma"] * rng.standard_normal(n), 0.5, 1.5)
    com = b["com_sigma_m"] * rng.standard_normal((n, 3))
    inertia = mass * np.clip(1.0 + b["inertia_sigma"] * rng.standard_normal(n), 0.5, 1.5)
    n_fans = sum(l.gimbal.fans.count for l in desc.links)
    thrust = np.clip(1.0 + r["thrust_coeff_sigma"] * rng.standard_normal(n_fans), 0.5, 1.5)
    signs = np.array([1.0 if j % 2 == 0 else -1.0 for l in desc.links for j in range(l.gimbal.fans.count)])
    drag = signs * r["drag_torque_ratio_m"] * np.clip(1.0 + r["drag_ratio_sigma"] * rng.standard_normal(n_fans),
                                                      0.0, 2.0)
    gyro_bias = imu["gyro_bias_sigma"] * rng.standard_normal(3)
    accel_bias = imu["accel_bias_sigma"] * rng.standard_normal(3)
    errors = {nm: (float(mass[k]), tuple(float(v) for v in com[k]), float(inertia[k])) for k, nm in enumerate(names)}
    return RobotDraws(errors, thrust, drag, gyro_bias, accel_bias)
