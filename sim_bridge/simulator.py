"""The in-process simulator: robot + scene physics, actuator models (ESC, rotor lag, servos with delay and speed
limit), sensor models, scene events and faults. `step(command) -> WireSensorFrame` is the whole bridge minus the
sockets, so tests and benchmarks run it directly; the MAVLink server (sim_bridge/server.py) wraps it.

Timeline: frame k is the sensor state at t_k = k T; the command answering frame k is held over [t_k, t_k + T),
then frame k+1 is produced. Events due by t_k (scheduled or received live) are applied before that period.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from params.robot_description import RobotDescription, load_description
from sim_bridge.atmosphere import AtmosphereConfig
from sim_bridge.backend import make_backend
from sim_bridge.events import EventError, SimEvent, check_event
from sim_bridge.hardware import BatteryModel, EscThrustMap, ServoScales
from sim_bridge.link_types import (
    ActuatorCommand,
    ObjectPoseSample,
    WireBatteryState,
    WireGroundTruth,
    WireSensorFrame,
    WireServoStates,
    fast_constructor,
)
from sim_bridge.model import ModelOptions, build_model
from sim_bridge.profiles import Profile, draw_robot
from sim_bridge.realism import EscCurve, ServoReadout, realistic_model_options, servo_models
from sim_bridge.scenes import SceneOptions
from sim_bridge.sensors import BoardImu, ImuModel, MocapModel, SensorConfig, ned_frd_quat
from sim_bridge.servos import ServoTrajectory
from sim_bridge.wind import WindConfig, WindModel, link_drag_areas

# children of the seed's SeedSequence: 0-4 the ideal world's streams (thrust, IMU, mocap, battery, spare),
# then the realistic profile's manufacturing draws and the wind
_STREAMS, _DRAW_STREAM, _WIND_STREAM = 5, 5, 6
# the per-frame objects, built at once (the same instances as their dataclass constructors make)
_new_frame, _new_object_pose = (fast_constructor(c) for c in (WireSensorFrame, ObjectPoseSample))


def _event_time(ev: SimEvent) -> float:
    return ev.time


@dataclass(frozen=True)
class SimConfig:
    rate_hz: float = 100.0  # sensor frame / control rate
    model: ModelOptions = field(default_factory=ModelOptions)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    scene: SceneOptions = field(default_factory=SceneOptions)
    thrust_noise: float = 0.1  # N, std dev of white noise on each fan's thrust target per physics step
    initial_soc: float = 1.0
    initial_pose: str = "normal"
    initial_position: tuple[float, float, float] | None = None  # root origin ENU; None = resting on the floor
    initial_yaw: float = 0.0
    initial_thrust: tuple[float, ...] | None = None  # per fan, rotors already spinning (tests start in the air)
    lockstep: bool = True  # only reported in DRAGON_SIM_FRAME
    rotor_loss: tuple[tuple[int, float], ...] = ()  # (module, remaining fraction) from t = 0
    stuck_servos: tuple[int, ...] = ()
    noise_scale: float = 1.0
    profile: Profile | None = None  # None: the ideal world (the description exactly); see sim_bridge/profiles.py
    wind: WindConfig | None = None  # None: still air
    physics: str = "mujoco"  # mujoco (the physics of record) | jsbsim (lumped cross-check: sim_bridge/jsbsim_backend.py)
    atmosphere: AtmosphereConfig | None = None  # None: ISA sea level (the ESC tables' air)
    # the ideal world's ESC map is the inverse of the flight stack's driver: with ESC_V_BLEND 1 (its default) or 0
    esc_voltage_blend: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= self.model.physics_hz):
            raise ValueError(f"rate_hz={self.rate_hz!r} must be in [1, physics_hz]")
        if abs(self.model.physics_hz / self.rate_hz - round(self.model.physics_hz / self.rate_hz)) > 1e-9:
            raise ValueError(f"physics_hz ({self.model.physics_hz}) must be an integer multiple of rate_hz "
                             f"({self.rate_hz})")
        for name, hz in (("imu_hz", self.sensors.imu_hz), ("mocap_hz", self.sensors.mocap_hz)):
            r = self.model.physics_hz / hz
            if r < 1 or abs(r - round(r)) > 1e-9:
                raise ValueError(f"{name} ({hz}) must divide physics_hz ({self.model.physics_hz})")
        if not (0 <= self.thrust_noise <= 10 and 0 <= self.initial_soc <= 1 and 0 <= self.noise_scale <= 100):
            raise ValueError("thrust_noise in [0, 10] N, initial_soc in [0, 1], noise_scale in [0, 100]")
        if self.physics not in ("mujoco", "jsbsim"):
            raise ValueError(f"physics '{self.physics}' is invalid; allowed: mujoco, jsbsim")


class Simulator:
    """SITL physics with hardware-unit I/O. Deterministic: same seed, same config, same commands -> the same
    frames, bit for bit (all noise from one seeded numpy SeedSequence, split per stream)."""

    def __init__(self, desc: RobotDescription | None = None, scene: str = "empty", config: SimConfig | None = None,
                 seed: int = 0, events: tuple[SimEvent, ...] = (), compiled: bool = True):
        """compiled: run each period of the realistic profile on MuJoCo through the compiled kernel
        (sim_bridge/period_kernel.py, bound by period_binding.py; False: the Python path, its oracle)."""
        self.desc = desc or load_description()
        self.scene_name = scene
        self.cfg = config or SimConfig()
        self.seed = int(seed)
        if self.desc.n_links > 8 or 4 * self.desc.n_links - 2 > 24:
            raise ValueError("the SITL link carries at most 16 ESCs and 24 servos (6 links)")
        self.profile = self.cfg.profile
        # DRAGON_SERVO_STATE.error 1 (stuck) is a flag of the ideal world only, for unit-like tests: a Dynamixel has
        # no such bit (its Hardware Error Status says overload, overheating, ...), so a frozen servo of the realistic
        # world shows as the real one does, in its position against its goal (the HIL bridge has no flag either)
        self.reports_stuck = self.profile is None
        model_opts = self.cfg.model
        if self.profile is not None:
            rng_draw = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(_DRAW_STREAM + 1)[_DRAW_STREAM])
            self.draws = draw_robot(self.profile, self.desc, rng_draw)
            self.servo_models = servo_models(self.profile, self.desc)
            model_opts = realistic_model_options(model_opts, self.profile, self.draws, self.servo_models)
        self.built = build_model(self.desc, scene, model_opts, self.cfg.scene)
        self.backend = make_backend(self.cfg.physics, self.built, self.desc)
        # thrust and drag at fixed duty / airspeed scale with the air density (sim_bridge/atmosphere.py)
        self.density_ratio = 1.0 if self.cfg.atmosphere is None else self.cfg.atmosphere.density_ratio
        b = self.backend
        self.n_fans, self.n_servos, self.n_joints = b.n_fans, len(b.servo_act), self.desc.n_joints
        self.fans_per_module = np.array([l.gimbal.fans.count for l in self.desc.links])
        self.fan_module = np.repeat(np.arange(self.desc.n_links), self.fans_per_module)
        js, gs = self.desc.joint_servo, self.desc.gimbal_servo
        nj, ng = self.n_joints, self.n_servos - self.n_joints
        self.scales = ServoScales(np.r_[np.full(nj, js.count_scale), np.full(ng, gs.count_scale)],
                                  np.r_[np.full(nj, js.count_zero), np.full(ng, gs.count_zero)].astype(float),
                                  np.r_[np.full(nj, js.torque_scale), np.full(ng, gs.torque_scale)])
        self.max_torque = np.r_[np.full(nj, js.max_torque), np.full(ng, gs.max_torque)]
        self._overload_torque = 0.999 * self.max_torque  # a servo at this load reports overload
        self.speed_limit = np.r_[np.full(nj, js.servo_speed_limit), np.full(ng, gs.max_speed)]
        self.servo_delay = np.r_[np.zeros(nj), np.full(ng, gs.delay)]
        self._mask_cache: dict = {}
        self._chunks_cache: dict = {}
        self.dt = b.physics_dt
        self.n_sub = int(round(self.cfg.model.physics_hz / self.cfg.rate_hz))
        self.period = self.n_sub * self.dt
        self.servos = ServoTrajectory(self.servo_delay, self.speed_limit, self.dt, self.n_sub)
        self.thrust_map = EscThrustMap(self.desc.esc, voltage_blend=self.cfg.esc_voltage_blend)
        if self.profile is not None:  # the servos' datasheet limits and bus latency, the ESC's real curve
            sm = self.servo_models
            self.max_torque = np.array([m.max_torque for m in sm])
            self._overload_torque = 0.999 * self.max_torque
            self.speed_limit = np.array([m.max_speed for m in sm])
            self.servo_delay = np.array([m.write_latency for m in sm])
            self.servos = ServoTrajectory(self.servo_delay, self.speed_limit, self.dt, self.n_sub)
            self.esc_curve = EscCurve(self.thrust_map, self.draws.thrust_factor,
                                      interpolate=self.profile["rotor"]["esc_curve"] >= 0.5)
            self.readout = ServoReadout(sm, self.scales.scale)
            self.robot_mass = float(self.built.model.body_subtreemass[b.root_body])
        self._wind_on = self.cfg.wind is not None and (self.cfg.wind.speed > 0 or self.cfg.wind.turbulence)
        self._drag_area = link_drag_areas(self.desc, 2.0 * min((e.radius for e in self.desc.end_effectors),
                                                               default=0.03)) * self.density_ratio
        self._rows = np.empty((self.n_sub, b.nu))  # actuator controls of one period, refilled every step
        self._row_views = list(self._rows)  # its rows, made once (the physics loop takes one per step)
        self._all_enabled = np.ones(self.n_servos, dtype=bool)
        self._no_thrust = np.zeros(self.n_fans)
        self._range_lo, self._range_hi = (np.ascontiguousarray(b.servo_range[:, k]) for k in (0, 1))
        # servo reports: positions and torques as one vector, divided by the count / load scales, plus zeros
        self._report_scale = np.r_[self.scales.scale, self.scales.torque_scale]
        self._report_zero = np.r_[self.scales.zero, np.zeros(self.n_servos)]
        self.imu_steps = int(round(self.cfg.model.physics_hz / self.cfg.sensors.imu_hz))
        self.mocap_steps = int(round(self.cfg.model.physics_hz / self.cfg.sensors.mocap_hz))
        self.battery_frames = max(1, int(round(self.cfg.rate_hz / self.cfg.sensors.battery_hz)))
        self.initial_q = np.array(self.desc.pose(self.cfg.initial_pose).q)
        self._kernel_wanted = bool(compiled) and self.profile is not None and self.cfg.physics == "mujoco"
        self._kernel = None  # built by prepare_kernel (lazily: numba's import and cache load take a second or two)
        # counts the changes of the fault state (events, reset): the kernel copies it when it changed
        self._world_rev = 0
        self._scheduled = sorted(events, key=lambda e: e.time)
        for e in self._scheduled:
            self.check_event(e.name, e.args, e.time)
        self.reset()

    # ------------------------------------------------------------------------------------------ setup
    def check_event(self, name: str, args=(), time: float | None = None) -> SimEvent:
        return check_event(name, args, self.desc.n_rotors, self.n_servos, self.scene_name,
                           self.time if time is None else time)

    def reset(self) -> WireSensorFrame:
        """Back to t = 0 with fresh noise streams from the seed; returns frame 0."""
        cfg = self.cfg
        streams = np.random.SeedSequence(self.seed).spawn(_WIND_STREAM + 1)
        self.rng_thrust, rng_imu, rng_mocap, self.rng_battery, _ = (np.random.default_rng(s)
                                                                     for s in streams[:_STREAMS])
        if self.profile is None:
            self.imu = ImuModel(cfg.sensors, rng_imu)
            self.mocap = MocapModel(cfg.sensors, rng_mocap)
        else:
            p = self.profile
            self.imu = BoardImu(dict(p["imu"], rate_hz=cfg.sensors.imu_hz), rng_imu, self.draws.imu_gyro_bias,
                                self.draws.imu_accel_bias, self.n_fans, self.robot_mass,
                                max(r.max_thrust for r in self.desc.esc.references), p["rotor"]["max_speed_hz"])
            self.mocap = MocapModel(cfg.sensors, rng_mocap, jitter_mean=p["mocap"]["jitter_mean_s"],
                                    stamp_on_arrival=True)
            self.readout.reset()
        self.wind = WindModel(cfg.wind, self._drag_area, self.period, np.random.default_rng(streams[_WIND_STREAM])) \
            if self._wind_on else None
        yaw = cfg.initial_yaw
        self.backend.reset(self.initial_q, cfg.initial_position, (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))
        self.battery = BatteryModel(self.desc.battery, cfg.initial_soc)
        self.fan_scale = np.ones(self.n_fans)
        for module, frac in cfg.rotor_loss:
            self._apply(check_event("rotor_loss", (module, frac), self.desc.n_rotors, self.n_servos, self.scene_name))
        if cfg.initial_thrust is not None:
            thrust = np.asarray(cfg.initial_thrust, dtype=float)
            if thrust.shape != (self.n_fans,):
                raise ValueError(f"initial_thrust needs {self.n_fans} values")
            self.backend.set_fan_thrust_state(thrust)
            self.battery.current = self.battery.current_for(thrust)
        self.step_count = 0
        self.frame_seq = 0
        self.initial_targets = self.backend.servo_angles()
        self.servos.reset(self.initial_targets)
        self.enabled = self._all_enabled
        self.stuck = np.zeros(self.n_servos, dtype=bool)
        self.stuck_angle = np.zeros(self.n_servos)
        self._any_stuck = False
        for s in cfg.stuck_servos:
            self._apply(check_event("servo_stuck", (s,), self.desc.n_rotors, self.n_servos, self.scene_name))
        self.noise_scale = cfg.noise_scale
        self.command: ActuatorCommand | None = None
        self.plate_push_until = -math.inf
        self.object_pull_until = -math.inf
        self.grip_release_force: float | None = None    # release_on_grip armed: the hand lets go at this grip
        self._due = list(self._scheduled)
        self._live: list[SimEvent] = []
        self.applied_events: list[SimEvent] = []
        self._pending_imu = []
        # what the period kernel made for the next frame: (sum of fan F^1.5, ground truth, servo report)
        self._kernel_frame = None
        self.imu_dropout_until = -math.inf
        self._world_rev += 1
        self._sample_sensors(imu=True, mocap=True)
        self.last_frame = self._frame(())
        return self.last_frame

    @property
    def time(self) -> float:
        return self.step_count * self.dt

    # ------------------------------------------------------------------------------------------ events
    def queue_event(self, name: str, args=(), at: float | None = None) -> SimEvent:
        """Validate a live event now (raises EventError) and apply it at the next step, or, with `at`, at that
        simulation time, as a scheduled event (after the ones already due then; EventError when it is past)."""
        if at is None:
            ev = self.check_event(name, args, self.time)
            self._state_check(ev)
            self._live.append(ev)
            return ev
        if not (math.isfinite(at) and at >= self.time - 1e-9):
            raise EventError(f"{name}: t={at:g} s is past (now {self.time:.2f})")    # fits a STATUSTEXT
        ev = self.check_event(name, args, at)
        bisect.insort_right(self._due, ev, key=_event_time)      # after the events already due at that time
        return ev

    def _state_check(self, ev: SimEvent) -> None:
        if ev.name == "release_object" and not self.backend.hand_holding():
            raise EventError("release_object: the hand holds no object")
        if ev.name == "grab_object" and self.backend.hand_holding():
            raise EventError("grab_object: the hand already holds the object")

    def _apply(self, ev: SimEvent) -> None:
        b = self.backend
        if ev.name == "release_object":
            b.release_object()
        elif ev.name == "grab_object":
            b.grab_object()
        elif ev.name == "release_on_grip":
            self.grip_release_force = ev.args[0]
        elif ev.name == "pull_object":
            b.set_object_force(ev.args[:3])
            self.object_pull_until = self.time + ev.args[3]
        elif ev.name == "push_plate" and ev.args:
            b.set_plate_force((ev.args[0], ev.args[1], 0.0))
            self.plate_push_until = self.time + ev.args[2]
        elif ev.name == "mocap_dropout":
            self.mocap.dropout_until = self.time + ev.args[0]
        elif ev.name == "mocap_latency":
            self.mocap.extra_latency = ev.args[0]
        elif ev.name == "rotor_loss":
            self.fan_scale[self.fan_module == int(ev.args[0])] = ev.args[1]
        elif ev.name == "servo_stuck":
            s = int(ev.args[0])
            stuck = len(ev.args) < 2 or ev.args[1] != 0
            self.stuck[s] = stuck
            self.stuck_angle[s] = b.servo_angles()[s]
            self._any_stuck = bool(self.stuck.any())
        elif ev.name == "noise_scale":
            self.noise_scale = ev.args[0]
        elif ev.name == "battery_soc":
            self.battery.soc = ev.args[0]
        elif ev.name == "imu_dropout":
            self.imu_dropout_until = self.time + ev.args[0]
        self._world_rev += 1

    def _apply_due_events(self) -> list[SimEvent] | tuple:
        now = self.step_count * self.dt + 1e-9  # self.time
        if not self._live and (not self._due or self._due[0].time > now):
            return ()  # nothing due (most periods)
        done = []
        while self._due and self._due[0].time <= now:
            ev = self._due.pop(0)
            try:
                self._state_check(ev)
            except EventError:
                continue  # e.g. a scheduled release when nothing is held: skipped, not applied
            done.append(ev)
        done += self._live
        self._live = []
        for ev in done:
            self._apply(ev)
        self.applied_events += done
        return done

    # ------------------------------------------------------------------------------------------ stepping
    def step(self, command: ActuatorCommand | None = None) -> WireSensorFrame:
        """Hold `command` (None: keep the previous one) over one period and return the next frame. A command
        that does not fit the robot raises ValueError and changes nothing."""
        if command is not None:
            command.validate(self.n_fans, self.n_servos)
        events = self._apply_due_events()
        if command is not None:
            self.command = command
        b, cmd, t0 = self.backend, self.command, self.time
        if t0 >= self.plate_push_until and math.isfinite(self.plate_push_until):
            b.set_plate_force((0.0, 0.0, 0.0))
            self.plate_push_until = -math.inf
        rows = self._rows
        if self._kernel_wanted:  # the kernel fills the fan and servo columns (same numbers)
            self._kernel_enabled = self._servo_mask(cmd)
        else:
            self._fan_rows(cmd, rows[:, :self.n_fans])
            enabled = self._servo_inputs(cmd, t0)
            if enabled is self._all_enabled:
                self.servos.setpoints(t0, None, None, rows[:, self.n_fans:])
            else:
                self.servos.setpoints(t0, enabled, b.servo_angles(), rows[:, self.n_fans:])
        if self.wind is not None:  # drag of this period's wind, held over its physics steps
            self.wind.advance()
            links = b.link_bodies()
            b.set_body_forces(links, self.wind.drag(b.body_com_velocity(links)))
        if t0 >= self.object_pull_until and math.isfinite(self.object_pull_until):
            b.set_object_force((0.0, 0.0, 0.0))
            self.object_pull_until = -math.inf
        self._run_physics()
        if self.grip_release_force is not None and b.hand_holding():
            grip = b.grip_forces()
            if grip and min(grip) >= self.grip_release_force:   # every end effector presses: the hand lets go
                b.release_object()
                self.grip_release_force = None
                ev = SimEvent(self.time, "release_object", ())
                self.applied_events.append(ev)
                events = tuple(events) + (ev,)
        if self._kernel_frame is not None:  # the kernel's sum of F^1.5 (BatteryModel.current_for's, same bits)
            self.battery.draw(self.battery.spec.current_per_thrust * self._kernel_frame[0], self.period)
        else:
            self.battery.update(b.fan_thrust(), self.period)
        self.frame_seq += 1
        self.last_frame = self._frame(tuple(events))
        return self.last_frame

    def _fan_rows(self, cmd: ActuatorCommand | None, out: np.ndarray) -> None:
        """Fan thrust targets per physics step: duty -> thrust at the present battery voltage, the rotor-loss
        fault, zero unless armed; plus the thrust noise of every step."""
        if cmd is not None and cmd.armed:
            duty = np.asarray(cmd.esc_duty, dtype=float).tolist()
            if self.profile is None:
                thrust = np.multiply(self.thrust_map.thrust(duty, self.battery.voltage), self.fan_scale)
            else:
                thrust = np.multiply(self.esc_curve.thrust(duty, self.battery.voltage), self.fan_scale)
            if self.density_ratio != 1.0:
                thrust = thrust * self.density_ratio
        else:
            thrust = self._no_thrust
        noise = self.rng_thrust.standard_normal(out.shape)
        np.add(thrust, np.multiply(noise, self.cfg.thrust_noise, out=noise), out=out)

    def _servo_mask(self, cmd: ActuatorCommand | None) -> np.ndarray:
        """The torque-enable mask of `_servo_inputs` (applied to the physics when it changes), for the period
        kernel (which converts the targets and runs the servo trajectory itself)."""
        enabled = self._all_enabled if cmd is None else self._enable_mask(int(cmd.servo_torque_enable))
        if self._any_stuck:
            enabled = enabled | self.stuck
        if enabled is not self.enabled and not np.array_equal(enabled, self.enabled):
            self.backend.set_servo_enabled(enabled)
        self.enabled = enabled
        return enabled

    def _servo_inputs(self, cmd: ActuatorCommand | None, t0: float) -> np.ndarray:
        """Servo targets (counts -> angle within the joint range) into the servos' history, and the torque-enable
        mask (applied to the physics when it changes); stuck servos hold their angle. Returns the mask."""
        b = self.backend
        if cmd is None:
            target, enabled = self.initial_targets, self._all_enabled
        else:
            target = np.subtract(cmd.servo_target, self.scales.zero)  # counts -> angle, clipped to the range
            target *= self.scales.scale
            np.minimum(np.maximum(target, self._range_lo, out=target), self._range_hi, out=target)
            enabled = self._enable_mask(int(cmd.servo_torque_enable))
        if self._any_stuck:
            target = np.where(self.stuck, self.stuck_angle, target)
            enabled = enabled | self.stuck
        if enabled is not self.enabled and not np.array_equal(enabled, self.enabled):
            b.set_servo_enabled(enabled)
        self.enabled = enabled
        self.servos.receive(t0, target)
        return enabled

    def prepare_kernel(self) -> None:
        """Build the compiled period kernel now (if this world uses it): the bridge server calls it once its ports
        are bound, so that numba's start-up is not in the first frame."""
        if self._kernel_wanted and self._kernel is None:
            from sim_bridge.period_binding import PeriodKernel
            self._kernel = PeriodKernel(self)

    def _run_physics(self) -> None:
        """Step the period's control rows in chunks between sensor sample instants, sampling at each."""
        b, s0, views = self.backend, self.step_count, self._row_views
        if self._kernel_wanted:  # the same, compiled (sim_bridge/period_kernel.py), fan rows included
            if self._kernel is None:
                self.prepare_kernel()
            self._kernel.run(self, s0, self._kernel_enabled)
            return
        for j0, j1, imu, mocap in self._chunks(s0):
            b.step((j1 - j0) * self.dt, views[j0:j1])
            self.step_count = s0 + j1
            self._sample_sensors(imu, mocap)

    def _enable_mask(self, bits: int) -> np.ndarray:
        """Torque-enable bits -> mask (cached; all enabled is always the one `_all_enabled` array)."""
        if bits not in self._mask_cache:
            mask = ((bits >> np.arange(self.n_servos)) & 1).astype(bool)
            self._mask_cache[bits] = self._all_enabled if mask.all() else mask
        return self._mask_cache[bits]

    def _chunks(self, s0: int) -> list[tuple[int, int, bool, bool]]:
        """The period starting at physics step s0 as (first row, end row, sample IMU, sample mocap) chunks: it
        stops at every sensor sample instant and at the period end (the same pattern recurs, so it is cached)."""
        key = s0 % (self.imu_steps * self.mocap_steps * self.n_sub)
        if key not in self._chunks_cache:
            s_end = s0 + self.n_sub
            marks = sorted({s for s in range(s0 + 1, s_end + 1) if s % self.imu_steps == 0
                            or s % self.mocap_steps == 0} | {s_end})
            starts = [s0, *marks[:-1]]
            self._chunks_cache[key] = [(a - s0, s - s0, s % self.imu_steps == 0, s % self.mocap_steps == 0)
                                      for a, s in zip(starts, marks)]
        return self._chunks_cache[key]

    # ------------------------------------------------------------------------------------------ sensors
    def _sample_sensors(self, imu: bool, mocap: bool) -> None:
        b, t = self.backend, self.time
        if imu and t >= self.imu_dropout_until:
            gyro, acc = b.imu_truth()
            if self.profile is None:
                self._pending_imu.append(self.imu.sample(t, gyro, acc, self.noise_scale))
            else:
                self._pending_imu.append(self.imu.sample(t, gyro, acc, b.fan_thrust(), self.noise_scale))
        if imu and self.profile is not None:
            # the servo bus capture at the IMU's instants, also while the IMU is silent (an IMU dropout froze the
            # servo states); the period kernel does the same
            self.readout.capture(t, b.servo_angles(), b.servo_torques())
        if mocap:
            self.mocap.sample(t, b.mocap_marker_pose(), b.object_poses(), self.noise_scale)

    def _frame(self, events) -> WireSensorFrame:
        t = self.step_count * self.dt  # self.time
        imu, self._pending_imu = tuple(self._pending_imu), []
        delivered = self.mocap.deliver(t)
        if delivered:
            mocap = tuple([r for _, r, _ in delivered])
            objects = tuple([_new_object_pose(k, name, p) for _, _, objs in delivered for k, name, p in objs])
        else:
            mocap = objects = ()
        battery = None
        if self.frame_seq % self.battery_frames == 0:
            v = self.battery.voltage + self.cfg.sensors.battery_voltage_noise * self.noise_scale \
                * self.rng_battery.standard_normal()
            battery = WireBatteryState(t, float(v), self.battery.current, self.battery.remaining_percent)
        if self._kernel_frame is not None:  # the period kernel's bus read and ground truth (the same numbers)
            _, truth, servo = self._kernel_frame
            self._kernel_frame = None
        else:
            servo, truth = self._servo_states(t), self._truth(t)
        return _new_frame(self.frame_seq, t, self.period, self.cfg.lockstep, imu, mocap, servo, battery, objects,
                          truth, events)

    def _servo_states(self, t: float) -> WireServoStates:
        """What the servos report: position and load in counts, velocity, error (1 stuck: `reports_stuck`, 2
        overloaded).

        Positions and torques are converted as one vector (ServoScales.to_counts / to_load in fewer numpy calls).
        """
        b, n = self.backend, self.n_servos
        if self.profile is None:
            angles, torques, velocity = b.servo_angles(), b.servo_torques(), b.servo_velocities()
        else:  # the bus read: latency, encoder counts, the servo's own velocity estimate
            angles, torques, velocity = self.readout.read(t)
        error = (np.abs(torques) >= self._overload_torque).astype(np.uint8)
        error += error  # 2 where the load is at the torque limit
        if self._any_stuck and self.reports_stuck:
            error[self.stuck] = 1
        v = np.concatenate((angles, torques))
        np.rint(np.divide(v, self._report_scale, out=v), out=v)
        v += self._report_zero  # zero for the loads (+0.0: only a -0 becomes +0, the same int)
        counts = np.minimum(np.maximum(v, -32768.0, out=v), 32767.0, out=v).astype(np.int16)
        return WireServoStates(t, counts[:n], velocity, counts[n:], error)

    def _truth(self, t: float) -> WireGroundTruth:
        """Ground truth in NED/FRD: root pose, CoG position and velocity, root body rates."""
        b = self.backend
        (x, y, z), q = (v.tolist() for v in b.root_pose())
        wx, wy, wz = b.root_velocity()[1].tolist()
        (cx, cy, cz), (vx, vy, vz) = b.cog()
        return WireGroundTruth(t, (y, x, -z), ned_frd_quat(q), (cy, cx, -cz), (vy, vx, -vz), (wx, -wy, -wz))

    # ------------------------------------------------------------------------------------------ helpers
    def world_summary(self) -> dict:
        """The simulated world for the run summary: the profile (name, origin) and this seed's draws."""
        out = {"profile": "ideal" if self.profile is None else self.profile.name, "seed": self.seed,
               "physics": self.cfg.physics}
        if self.cfg.physics != "mujoco":
            out["physics_ignores"] = self.backend.limitations()
        if self.cfg.atmosphere is not None:
            out["atmosphere"] = self.cfg.atmosphere.summary()
        if not self.cfg.esc_voltage_blend:   # non-default: the flight stack's ESC map inverted is the nearest table's
            out["esc_map"] = "nearest"
        if self.profile is not None:
            out["profile_origin"] = self.profile.origin
            out["draws"] = self.draws.summary()
            out["sim_mass_kg"] = round(self.robot_mass, 6)
        w = self.cfg.wind
        out["wind"] = None if not self._wind_on else {"speed_m_s": w.speed, "direction_deg": w.direction_deg,
                                                      "turbulence": w.turbulence, "turbulence_model": w.model}
        if self.wind is not None:
            out["wind_seen"] = self.wind.seen()
        return out

    # ------------------------------------------------------------------------------------------ helpers
    def command_from_physical(self, fan_duty, servo_angles, armed: bool = True,
                              torque_enable: int = 0xFFFFFFFF) -> ActuatorCommand:
        """An ActuatorCommand for the current frame from duties and servo angles [rad] (tests, benchmarks)."""
        return ActuatorCommand(self.frame_seq, self.last_frame.time_usec, armed, np.asarray(fan_duty, dtype=float),
                               self.scales.to_counts(servo_angles), torque_enable)
