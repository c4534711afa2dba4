"""The onboard program: HAL -> estimator -> commander -> controller -> HAL, with the GCS link between ticks.

One tick (`Vehicle.tick`, DESIGN.md "One control tick"):

1. the sensor frame(s) of the tick (from the HAL) go through the root-state estimator (mocap + IMU);
2. the robot model is updated from the *measured* joint and gimbal angles and the commander's current body
   attitude setpoint (the pose's R_des, which defines {CoG} = {L_1} R_des^T), and the CoG state follows by forward
   kinematics;
3. the commander advances its mode machine and gives the targets (CoG position/velocity, level {CoG} at the target
   yaw), the joint targets of its trajectory, and whether to integrate;
4. the controller runs pose control and the allocation (thrust, gimbal roll/pitch per rotor);
5. the actuator set goes to the HAL in SI units (thrust per rotor, gimbal angles, joint targets, armed); its
   drivers turn it into ESC duties (battery-voltage compensated; zero disarmed, idle armed on the ground) and servo
   counts (hal/interface.py: the one boundary, SITL or hardware backend);
6. then the work that only later ticks use: the wrench observer and Alg. 2 on this tick's output (grasp.observe)
   and the SITL instrumentation; in lockstep the bridge steps its physics meanwhile (the command is already out).

Between ticks (`between`): telemetry snapshot, GCS link service (commands reach the commander here), loop
statistics window, instrumentation (ground-truth errors in SITL). `idle` does the scenario driver's sync, if any.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from flightstack.control.controller import Controller
from flightstack.control.pose_feasibility import path_shortfall
from flightstack.control.two_stage import (
    INFO_BOUND_UNMET,
    INFO_S2_JOINT_LOAD,
    INFO_S2_WITHHELD,
    INFO_SING_OFFSET,
    INFO_SING_ROTOR,
    controllability_bound_text,
)
from flightstack.estimation import RootStateEstimator
from flightstack.link import GcsLink, VehicleTelemetry
from flightstack.link.statustext import SEVERITY_INFO, SEVERITY_WARNING
from flightstack.link.tlog import TlogWriter
from flightstack.link.transport import open_transport
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from hal.esc import EscDriver
from hal.interface import ActuatorSetpoint, Hal
from hal.types import SensorFrame
from params.robot_description import RobotDescription
from params.rotation import rot_to_quat_floats

from .commander import FLYING, Commander, TickInputs
from .failsafe import SEVERITY_CRITICAL, Failsafes
from .grasp_sequence import GraspSequence
from .loop import LockstepPacer, RealtimePacer, lockstep_spin_s, reduce_timer_slack, run_loop, set_realtime_priority
from .stats import LoopStats
from .sync import (
    N_Q_MAX,
    W_ARMED,
    W_COG,
    W_GT_COG,
    W_MODE,
    W_Q,
    W_Q_ERR_MAX,
    W_TARGET,
    SyncPoint,
    SyncTransport,
)
from .sync_kernel import truth_rotation_kernel, window_tick

PERF_TEXT_INTERVAL_S = 10.0     # at most one "PERF:" warning per this much loop time
POLL_TIMEOUT_S = 2e-4           # real-time pacer: how long one non-blocking frame poll may wait
XFORM_SHORT_FRACTION = 0.02    # of the weight: a hover shortfall beyond it refuses a transform (XFORM_CHECK)
LINK_SERVICE_HZ = 100.0         # the GCS link is serviced every tick up to this rate, every k-th tick above it
HAL_HEALTH_HZ = 10.0            # how often the HAL's device health is read (a new fault: one STATUSTEXT)
LIFT_SHORT_SAY = 0.98           # the allocation gave up lift (Controller.collective_fraction): said below this share
LIFT_SHORT_CLEAR = 0.995        # and again ("full lift") once the share has stayed above this one
LIFT_CLEAR_S = 2.0              # for this long (a saturating takeoff gives and takes lift from tick to tick)
_ZERO3, _EYE3 = np.zeros(3), np.eye(3)   # window_tick's arguments when a tick has none


@dataclass
class VehicleConfig:
    gcs_urls: list[str] = field(default_factory=lambda: ["udpout:127.0.0.1:14550"])
    sync_url: str | None = None       # scenario driver link (joins the lockstep, see runtime.sync)
    sync_period: float = 0.1
    sync_timeout: float = 60.0
    tlog_path: str | None = None
    duration: float | None = None     # stop after this much loop time (s)
    frame_timeout: float = 30.0       # lockstep: give up when the bridge sends nothing for this long (s)
    rt_priority: int = 0              # real time: SCHED_FIFO priority of the loop (0 = normal scheduling)
    signing_key: bytes | None = None  # MAVLink 2 signing key of the GCS links (flightstack/link/signing.py)


class Vehicle:
    """The flight stack on one HAL backend (hal.interface.Hal: SitlTransport, HardwareHal)."""

    def __init__(self, desc: RobotDescription, registry: ParameterRegistry, hal: Hal, config: VehicleConfig,
                 log=None):
        self.desc, self.registry, self.hal, self.cfg = desc, registry, hal, config
        self.log = log or (lambda text: None)
        registry.mark_booted()
        esc = getattr(hal, "esc", None)
        if isinstance(esc, EscDriver):   # the HAL's ESC driver (SITL, hardware) follows ESC_V_BLEND, read at start
            esc.voltage_blend = bool(registry.get("ESC_V_BLEND"))
        self.rate_hz = float(registry.get("LOOP_RATE_HZ"))
        self.period = 1.0 / self.rate_hz
        self.estimator = RootStateEstimator(desc, mocap_latency=float(registry.get("EST_MOCAP_DELAY")),
                                            accel_lpf_hz=float(registry.get("EST_ACC_LPF_HZ")),
                                            rp_lpf_hz=float(registry.get("EST_RP_LPF_HZ")),
                                            yaw_lpf_hz=float(registry.get("EST_YAW_LPF_HZ")))
        self.controller = Controller(desc, registry)
        self.stats = LoopStats(self.rate_hz)
        self.telemetry = VehicleTelemetry()
        self.telemetry.loop_rate_hz = self.rate_hz
        self.telemetry.method = int(registry.get("CTRL_METHOD"))
        self.telemetry.imu_healthy = self.telemetry.mocap_healthy = self.telemetry.estimator_healthy = False
        urls: list = list(config.gcs_urls)
        self.sync: SyncPoint | None = None
        if config.sync_url:
            sync_transport = SyncTransport(open_transport(config.sync_url))
            urls.insert(0, sync_transport)
            self.sync = SyncPoint(sync_transport, config.sync_period, config.sync_timeout)
        m = self.controller.model
        self.failsafes = Failsafes(desc, registry, m.mass, m.inertia)
        self.commander = Commander(desc, registry, statustext=self._statustext, failsafes=self.failsafes)
        # the grasp sequence and the wrench observer (runtime/grasp_sequence.py): joints, internal wrench, payload
        self.grasp = GraspSequence(desc, registry, self.controller, self._statustext, self.failsafes)
        self.commander.grasp_sequence = self.grasp
        self.commander.pose_check = self._transform_shortfall
        self._effectiveness = [1.0] * desc.n_links   # the module effectiveness last given to the controller
        self._manip_external: list = []      # the manipulate sequence's contact wrench last given to the controller
        self.link = GcsLink(urls, registry, self.commander, signing_key=config.signing_key)
        self.inputs = TickInputs(dt=self.period)
        self.frame: SensorFrame | None = None
        self.state = None
        self.cog = None
        self.out = None
        self._thrust_total = 0.0     # sum of self.out.thrust (0 before the first command)
        self.setpoint: ActuatorSetpoint | None = None   # the last actuator set the HAL accepted
        self.output_errors = 0
        self.hal_faults: dict[str, str] = {}            # device -> fault text already announced
        self._health_countdown = 0
        self.loop_clock0: float | None = None
        self._stop = False
        self.exit_reason = ""
        self.sensor_link_lost_armed = False
        self._perf_said = -math.inf
        self._next_status = 0.0
        self._bound_unmet = False      # eqs 82-83 unmet after singularity avoidance (announced by STATUSTEXT)
        self._lift_short = False       # the allocation is giving up lift (announced by STATUSTEXT)
        self._weak_pose = False        # disarmed: the pose below the controllability bounds (a pre-arm reason)
        self._lift_full_since = None   # loop time since which the full lift has been given again
        self._link_every = max(1, int(round(self.rate_hz / LINK_SERVICE_HZ)))
        self._link_countdown = 0
        self._health_every = max(1, int(round(self.rate_hz / HAL_HEALTH_HZ)))
        if config.tlog_path:
            # stamped with the loop clock (simulation time in SITL) from the wall time at start, so a lockstep
            # log replays at simulation speed
            wall0 = time.time()
            self.link.tlog = TlogWriter(config.tlog_path, clock=lambda: wall0 + self._loop_now())
        self._now = 0.0

    # ------------------------------------------------------------------ helpers
    def _statustext(self, severity: int, text: str) -> None:
        self.link.statustext(severity, text)
        self.log(text)

    @property
    def transport(self) -> Hal:
        """The HAL backend (its name before the HAL interface; tests and tools read its `stats`)."""
        return self.hal

    @property
    def duty(self):
        """ESC duties of the last write (the HAL's drivers computed them)."""
        return self.hal.esc_duty

    def _loop_now(self) -> float:
        return self._now - (self.loop_clock0 or 0.0)

    def stop(self) -> None:
        self._stop = True

    def warm_up(self) -> None:
        """Compile (or load from the cache) every compiled kernel of the tick before the bridge is waiting for us:
        a throwaway controller and estimator run one tick on the description's first pose."""
        from flightstack.control.controller import Targets
        from hal.types import ImuSample, MocapSample
        n = self.desc.n_links
        q = np.asarray(next(iter(self.desc.poses.values())).q if self.desc.poses else np.zeros(self.desc.n_joints))
        ctl = Controller(self.desc, self.registry)
        ctl.update_model(q, np.zeros(n), np.zeros(n), (0.0, 0.0, 0.0))
        cs = ctl.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
        ctl.step(cs, Targets.hold(cs.position), self.period, integrate=True)
        ctl.controllability()
        window_tick(np.zeros(len(self.sync.window.acc)) if self.sync else np.zeros(64), np.zeros(6), False,
                    0.0, 0, True, truth_rotation_kernel(np.array([1.0, 0, 0, 0])) @ np.eye(3), np.zeros(3),
                    np.eye(3), np.zeros(3), np.zeros(3))
        est = RootStateEstimator(self.desc)
        g = np.array([0.0, 0.0, self.desc.gravity])
        imu = [ImuSample(0.005 * k, np.zeros(3), g) for k in range(1, 4)]
        est.step(SensorFrame(0.01, 0, 0.01, True, imu, [MocapSample(0.01, np.zeros(3), np.array([1.0, 0, 0, 0]))]))
        est.step(SensorFrame(0.02, 1, 0.01, True, [ImuSample(0.02, np.zeros(3), g)],
                             [MocapSample(0.02, np.zeros(3), np.array([1.0, 0, 0, 0]))]))

    # ------------------------------------------------------------------ the tick
    def tick(self, frames: list, now: float) -> None:
        self._now = now
        est = self.estimator
        for f in frames:
            self.state = est.step(f)
            self.frame = f
        frame, st = self.frame, self.state
        if frame is None:
            return
        if not frames:                 # real time, no new data this tick: health judged at the loop time
            st = self.state = est.state(now)
        ctl = self.controller
        inp = self.inputs
        servos = frame.servos
        if servos is not None:
            q, phi, theta = self.hal.split_servo_angles(servos.angle)
        else:
            q, phi, theta = self.commander.q_cmd.copy(), np.zeros(self.desc.n_links), np.zeros(self.desc.n_links)
        ctl.update_model(q, phi, theta, self.commander.body_rpy)
        rates = self.hal.split_servo_angles(servos.velocity) if servos is not None else None
        cog = self.cog = ctl.cog_state(st.position, st.velocity, st.rotation, st.angular_velocity, rates)
        inp.now = now
        inp.cog_position, inp.cog_velocity, inp.cog_R = cog.position, cog.velocity, cog.R
        inp.estimator_initialized = st.initialized
        inp.imu_healthy, inp.mocap_healthy = st.imu_healthy, st.mocap_healthy
        inp.last_mocap_t = est.last_mocap_time
        inp.q_meas = q if servos is not None else None
        inp.servo_t = servos.t if servos is not None else None
        inp.servo_fault = servos is not None and any(servos.error.tolist())
        battery = frame.battery
        inp.battery_v = battery.voltage if battery is not None else None
        inp.cog_omega = cog.omega
        t_imu = est.last_imu_time
        inp.imu_t = t_imu if math.isfinite(t_imu) else None
        inp.servo_torque = servos.torque[:self.desc.n_joints] if servos is not None else None
        prev = self.setpoint
        inp.gimbal_roll, inp.gimbal_pitch = (phi, theta) if servos is not None else (None, None)
        inp.gimbal_roll_cmd, inp.gimbal_pitch_cmd = ((prev.gimbal_roll, prev.gimbal_pitch) if prev is not None
                                                     else (None, None))
        inp.gimbal_roll_rate, inp.gimbal_pitch_rate = (rates[1], rates[2]) if rates is not None else (None, None)
        hb = self.link.last_gcs_heartbeat_s
        inp.gcs_heartbeat_t = hb + (self.loop_clock0 or 0.0) if hb is not None else None
        self._observe_thrust(cog)
        inp.thrust_total = self._thrust_total        # the last command's (summed at the end of its tick)
        inp.objects = frame.objects
        inp.weak_pose = self._weak_pose
        sp = self.commander.update(inp)
        if self.commander.manip.external is not self._manip_external:   # eq 177 -> eqs 25, 29 (sec. 3.5.1)
            self._manip_external = self.commander.manip.external
            ctl.set_external_wrenches(self._manip_external)
        self.grasp.step(self.commander, ctl.model, inp)      # this tick's joint targets and internal wrench
        if sp.reset_integrators:
            ctl.reset_integrators()
        saturated = self.out.saturated if self.out is not None else False
        z_integral = float(ctl.int_pos[2])
        out = self.out = ctl.step(cog, sp.targets, inp.dt, sp.integrate and not saturated)
        if self.commander.manip.hold_z_integral:     # pressing from below (ManipulateSequence.hold_z_integral)
            ctl.int_pos[2] = z_integral
        setpoint = ActuatorSetpoint(out.thrust, out.phi, out.theta, sp.q_cmd, sp.armed, sp.on_ground,
                                    sp.torque_joints, sp.torque_gimbals)
        try:
            self.hal.write(setpoint)
            self.setpoint = setpoint
        except ValueError:             # non-finite allocation: the previous set again
            self.output_errors += 1
            if self.setpoint is None:  # nothing sent yet: joints held, gimbals level, no thrust
                n = self.desc.n_links
                self.setpoint = ActuatorSetpoint(np.zeros(self.desc.n_rotors), np.zeros(n), np.zeros(n),
                                                 np.asarray(sp.q_cmd, dtype=float), sp.armed, sp.on_ground)
            self.setpoint.armed = sp.armed
            self.setpoint.torque_joints, self.setpoint.torque_gimbals = sp.torque_joints, sp.torque_gimbals
            try:
                self.hal.write(self.setpoint)
            except ValueError:         # refused again: nothing goes out this tick (counted), the loop goes on
                self.output_errors += 1
        # after the command is out (in lockstep the bridge steps meanwhile): the observer reads this tick's output
        # and changes only what later ticks use
        self.grasp.observe(ctl.model, cog, out, inp.dt)      # eq 104 on the commanded wrench, Alg. 2
        if self.sync is not None:
            self._sync_window(frame, bool(frames), out, rates, sp.targets)
        self._thrust_total = float(out.thrust.sum())   # the next tick's inputs.thrust_total, off the critical path

    def _observe_thrust(self, cog) -> None:
        """The failsafe's thrust-loss monitor gets the last command and the measured motion; a module it found
        degraded goes to the allocation as its estimated thrust fraction."""
        cmd, fs = self.commander, self.failsafes
        if self.out is not None and cmd.home is not None:
            fs.observe_thrust(self.controller.model.Q, self.out.thrust, cog.R, cog.velocity, cog.omega,
                              self.inputs.dt, float(cog.position[2] - cmd.home[2]), cmd.mode in FLYING)
        effectiveness = fs.effectiveness.tolist()     # a list compare: np.array_equal cost ~3 us every tick
        if effectiveness != self._effectiveness:
            self._effectiveness = effectiveness
            self.controller.set_module_effectiveness(fs.effectiveness)

    def _sync_window(self, frame, new_frame: bool, out, rates, targets) -> None:
        """The scenario driver's window (SITL instrumentation): this tick's control errors, gimbal roll rates,
        gyro samples and, on a new frame with ground truth, the errors against the truth; one kernel
        (runtime/sync_kernel.py) but for R_true = R(q_truth) R_body^T, numpy's product (see there)."""
        window = self.sync.window
        for sample in frame.imu:
            window.add_gyro(sample.gyro)
        phi_dot, n_phi = (float(np.dot(rates[1], rates[1])), len(rates[1])) if rates is not None else (0.0, 0)
        gt = frame.ground_truth
        if gt is not None and new_frame:
            R_true = truth_rotation_kernel(gt.root_quaternion) @ self.commander.body_R.T
            window_tick(window.acc, out.errors, out.saturated, phi_dot, n_phi, True, R_true, targets.position,
                        targets.R, gt.cog_position, gt.cog_velocity)
        else:
            window_tick(window.acc, out.errors, out.saturated, phi_dot, n_phi, False, _EYE3, _ZERO3, _EYE3, _ZERO3,
                        _ZERO3)

    # ------------------------------------------------------------------ between ticks
    def fill_telemetry(self) -> None:
        """The whole telemetry snapshot."""
        self.telemetry.time_boot_s = max(0.0, self._loop_now())
        self.commander.fill_telemetry(self.telemetry)
        self._fill_vehicle_telemetry()

    def _fill_vehicle_telemetry(self) -> None:
        """The snapshot's fields beyond the commander's (mode, arming, pre-arm, targets, mission: the ones the link
        reads on every service call); the link asks for them when it needs them (GcsLink.service's refresh)."""
        tel, st, cog, out = self.telemetry, self.state, self.cog, self.out
        if st is not None:
            tel.imu_healthy = st.imu_healthy
            tel.mocap_healthy = st.mocap_healthy
            tel.estimator_healthy = st.initialized
            tel.root_position_enu = st.position
        if cog is not None:                  # the controlled body frame is {CoG}: its attitude and rates
            tel.cog_position_enu = cog.position
            tel.velocity_enu = cog.velocity
            tel.attitude_q = rot_to_quat_floats(cog.R)
            tel.body_rates_flu = cog.omega
        if out is not None:
            tel.pos_error_enu = out.errors[:3]
            tel.att_error_flu = out.errors[3:]
            tel.wrench_des = out.w_des
            tel.alloc_iterations = out.iterations
            tel.alloc_iterations_refined = out.iterations_refined
            tel.alloc_residual = out.residual
            tel.alloc_branch = out.branch        # DRAGON_ALLOC_BRANCH bits, incl. SATURATED / NOT_CONVERGED
            info = out.info
            tel.s2_withheld = info.item(INFO_S2_WITHHELD)
            tel.s2_joint_load = info.item(INFO_S2_JOINT_LOAD)
            tel.sing_offset = info.item(INFO_SING_OFFSET)
            tel.sing_rotor = int(info.item(INFO_SING_ROTOR))
            tel.rotor_thrust = out.thrust
            tel.gimbal_phi = out.phi
            tel.gimbal_theta = out.theta
        tel.esc_duty = self.duty
        frame = self.frame
        if frame is not None:
            if frame.servos is not None:
                tel.joint_q = frame.servos.angle[:self.desc.n_joints]
                tel.joint_torque = frame.servos.torque[:self.desc.n_joints]
                tel.servos_healthy = not frame.servos.error.any()
            if frame.battery is not None:
                b = frame.battery
                tel.battery_voltage_v, tel.battery_current_a, tel.battery_remaining = b.voltage, b.current, b.remaining
                vmin = self.registry.get("FS_BATT_MIN_V")
                tel.battery_healthy = not (vmin > 0 and b.voltage < vmin)
        self.grasp.fill_telemetry(tel, self.frame)
        tel.escs_healthy = True
        tel.geofence_ok = None
        if self.commander.armed:
            self.failsafes.fill_telemetry(tel)

    def _controller_status(self, loop_now: float) -> None:
        """Controllability figures of the current configuration (eqs 77-81) at TELEM_STAT_HZ."""
        hz = self.registry.get("TELEM_STAT_HZ")
        if hz <= 0 or loop_now < self._next_status or self.out is None:
            return
        self._next_status = loop_now + 1.0 / hz
        reg = self.registry
        self._bound_unmet, text = controllability_bound_text(self.out.info, reg.get("SING_F_MIN"),
                                                             reg.get("SING_TAU_MIN"), self._bound_unmet)
        if text:
            self._statustext(SEVERITY_WARNING if self._bound_unmet else SEVERITY_INFO, text)
        tel = self.telemetry
        tel.f_min, tel.tau_min, tel.f_min_fixed_roll, tel.tau_min_fixed_roll = self.controller.controllability()

    def _transform_shortfall(self, q0, R0, q1, R1) -> str | None:
        """Why the rotors cannot hold the way from (q0, R0) to (q1, R1) at hover (the commander's transform check,
        XFORM_CHECK), or None: the hover allocation within the limits, on the model with its payloads, leaves more
        than XFORM_SHORT_FRACTION of the weight unmet at a quarter, half, three quarters of the way or at the end."""
        desc = self.controller.model.desc
        model = RobotModel(desc)
        short, where = path_shortfall(model, q0, R0, q1, R1, self.controller.cfg)
        if short <= XFORM_SHORT_FRACTION * model.mass * desc.gravity:
            return None
        at = "there" if where >= 1.0 else f"{where * 100:.0f} % of the way there"
        return f"at hover {at}: {short:.1f} (N, Nm) of the hover wrench unmet within the gimbal and thrust limits"

    def _judge_pose_for_arming(self) -> None:
        """Disarmed: is the pose on the ground below the controllability bounds of eqs 82-83 (SING_F_MIN,
        SING_TAU_MIN), with the gimbal rolls free (eqs 77-81, the best any allocation has) or as the allocation
        commands them after singularity avoidance? Then the rotors cannot hold the robot's attitude against a CoG
        error of a few millimetres (a two-link chain: every rotor force passes near the line through both gimbals,
        tau_min 0.085 Nm; it crashed in every SITL flight), and arming is refused (ARM_CTRL_CHECK)."""
        if self.commander.armed or self.out is None:
            return
        reg = self.registry
        f_free, tau_free = self.controller.free_minima()
        self._weak_pose = (f_free < reg.get("SING_F_MIN") or tau_free < reg.get("SING_TAU_MIN")
                           or self.out.info[INFO_BOUND_UNMET] > 0.5)

    def _announce_lift(self) -> None:
        """The rotors cannot give the wrench asked (a lost module, a robot too heavy for them): the allocation keeps
        the torque and gives up collective thrust (Controller._attitude_first), so the robot sinks whatever the
        position loop asks; or not even without lift does the torque fit (Controller.torque_short: the unsolved
        command goes out, the attitude is not held). Said once when it begins, and once when the full wrench has
        been back for LIFT_CLEAR_S in the air (a disarm ends it silently)."""
        if not self.commander.armed:
            self._lift_short, self._lift_full_since = False, None
            return
        ctl = self.controller
        frac, torque_short = ctl.collective_fraction, ctl.torque_short
        if not self._lift_short:
            if torque_short:
                self._lift_short, self._lift_full_since = True, None
                self._statustext(SEVERITY_CRITICAL, "Thrust: the rotors cannot give the torque asked even without "
                                                    "lift, the robot cannot hold its attitude")
            elif frac < LIFT_SHORT_SAY:
                self._lift_short, self._lift_full_since = True, None
                self._statustext(SEVERITY_CRITICAL, f"Thrust: the rotors give {frac * 100:.0f} % of the lift "
                                                    "asked, the robot cannot hold its height")
        elif frac < LIFT_SHORT_CLEAR or torque_short:
            self._lift_full_since = None
        elif self._lift_full_since is None:
            self._lift_full_since = self._loop_now()
        elif self._loop_now() - self._lift_full_since >= LIFT_CLEAR_S:
            self._lift_short, self._lift_full_since = False, None
            self._statustext(SEVERITY_INFO, "Thrust: the full lift asked again")

    def between(self, now: float) -> None:
        """The GCS link (and its telemetry snapshot) at no more than LINK_SERVICE_HZ, the loop statistics window,
        the controllability status; every tick."""
        self._link_countdown -= 1
        if self._link_countdown <= 0:
            self._link_countdown = self._link_every
            tel = self.telemetry
            tel.time_boot_s = max(0.0, self._loop_now())
            self.commander.fill_telemetry(tel)
            self._controller_status(self._loop_now())       # its fields are not the snapshot's refresh
            self.link.service(self._loop_now(), tel, refresh=self._fill_vehicle_telemetry)
        self._health_countdown -= 1
        if self._health_countdown <= 0:
            self._health_countdown = self._health_every
            self._announce_hal_health()
            self._announce_lift()
            self._judge_pose_for_arming()
        w = self.stats.roll(now)
        if w is not None:
            tel = self.telemetry
            tel.loop_ticks, tel.loop_long_loops, tel.loop_overruns = w.ticks, w.long_loops, w.overruns
            tel.tick_us_p50, tel.tick_us_p99, tel.tick_us_max = w.tick_us_p50, w.tick_us_p99, w.tick_us_max
            tel.ticks_total, tel.overruns_total = self.stats.ticks_total, self.stats.overruns_total
            tel.load = w.load
            if w.overruns and now - self._perf_said >= PERF_TEXT_INTERVAL_S:
                self._perf_said = now
                self._statustext(SEVERITY_WARNING, f"PERF: {w.overruns}/{w.ticks} overruns, max {w.tick_us_max:.0f} us")
        if self.cfg.duration is not None and self._loop_now() >= self.cfg.duration - 1e-9:
            self._stop = True

    def _announce_hal_health(self) -> None:
        """A device of the HAL that turns faulty is announced once (STATUSTEXT CRITICAL naming the device and the
        fault), and again when it recovers. The failsafes act on what the fault does to the sensor data (stale
        IMU, mocap or servo states, servo error flags), judged by the commander like any other sensor loss."""
        for name, h in self.hal.health().items():
            said = self.hal_faults.get(name)
            if not h.ok and h.fault != said:
                self.hal_faults[name] = h.fault
                self._statustext(SEVERITY_CRITICAL, f"HAL {name}: {h.fault}")
            elif h.ok and said is not None:
                del self.hal_faults[name]
                self._statustext(SEVERITY_INFO, f"HAL {name}: ok again")

    def idle(self, now: float) -> None:
        sync = self.sync
        if sync is None or not sync.due(self._loop_now()):
            return
        self.fill_telemetry()            # the driver's commands see this tick's state
        sync.take_answer(self._loop_now(), self.link, self.telemetry)   # the previous marker's, handled now
        if sync.transport.stop_requested:
            self._stop = True
            self.exit_reason = "driver done"
            return
        d = sync.window.data
        cmd = self.commander
        d[W_MODE] = int(cmd.mode)
        d[W_ARMED] = 1.0 if cmd.armed else 0.0
        if self.cog is not None:
            d[W_COG:W_COG + 3] = self.cog.position
        d[W_TARGET:W_TARGET + 3] = cmd.targets.position
        gt = self.frame.ground_truth if self.frame is not None else None
        d[W_GT_COG:W_GT_COG + 3] = gt.cog_position if gt is not None else math.nan
        q = cmd.inputs.q_meas
        if q is not None:
            n = min(len(q), N_Q_MAX)
            d[W_Q:W_Q + n] = q[:n]
            d[W_Q_ERR_MAX] = float(np.max(np.abs(q - cmd.q_cmd))) if len(q) else 0.0
        sync.sync(self._loop_now(), self.link, self.telemetry)

    # ------------------------------------------------------------------ running
    def running(self) -> bool:
        return not self._stop

    def run(self, first_frame: SensorFrame) -> None:
        """Fly until stopped (duration, signal, bridge gone). The first frame says which pacer: a lockstep bridge
        drives the loop with its frames; otherwise the loop keeps its own real-time deadlines."""
        self.loop_clock0 = first_frame.t
        timeout = self.cfg.frame_timeout
        if first_frame.lockstep:
            if abs(first_frame.period - self.period) > 1e-9:
                self.log(f"the bridge's frame period {first_frame.period * 1e3:g} ms differs from LOOP_RATE_HZ "
                         f"{self.rate_hz:g}; the loop follows the bridge")
                self.period = first_frame.period
                self.inputs.dt = first_frame.period
                self.stats = LoopStats(1.0 / first_frame.period)
                self.telemetry.loop_rate_hz = 1.0 / first_frame.period
            self.hal.use_lockstep(lockstep_spin_s())
            pacer = LockstepPacer(lambda: self.hal.next_frame(timeout=timeout), first_frame)
        else:
            if self.sync is not None:
                self.sync.blocking = False
            reduce_timer_slack()
            if self.cfg.rt_priority > 0:
                self.log(f"real-time scheduling: {set_realtime_priority(self.cfg.rt_priority)}")
            pending = [first_frame]
            # the frame poll below (POLL_TIMEOUT_S) is itself a busy poll: the SITL transport polls short waits
            spin_ns = int(self.registry.get("LOOP_SPIN_US")) * 1000

            def poll() -> list:
                frames, pending[:] = list(pending), []
                while True:
                    try:
                        frames.append(self.hal.next_frame(timeout=POLL_TIMEOUT_S))
                    except TimeoutError:
                        return frames
            pacer = RealtimePacer(self.period, poll, lambda frames: frames[-1].t if frames else self._now,
                                  spin_ns=spin_ns)
        self._statustext(SEVERITY_INFO, f"DRAGON flight stack up, {self.rate_hz:g} Hz "
                                        f"({'lockstep' if first_frame.lockstep else 'real time'})")
        try:
            run_loop(pacer, self.tick, self.between, self.stats, self.running, self.idle)
        except TimeoutError:
            self._sensor_link_lost(f"no sensor frame for {timeout:g} s")
            self.exit_reason = "bridge silent"
        except ConnectionError as e:
            self._sensor_link_lost(str(e))
            self.exit_reason = "bridge disconnected"
        else:
            if not self.exit_reason:
                self.exit_reason = "duration" if self.cfg.duration is not None and \
                    self._loop_now() >= self.cfg.duration - 1e-9 else "stopped"

    def _sensor_link_lost(self, why: str) -> None:
        """The robot's sensors and actuators (the bridge) are gone: the loop cannot go on. Say so on the GCS link
        (flushed now: the process is about to end) and stop; `dragon fly` exits non-zero when this happened while
        armed (sensor_link_lost_armed)."""
        armed = self.commander.armed
        self.sensor_link_lost_armed = armed
        sev = 0 if armed else SEVERITY_WARNING
        self._statustext(sev, f"Failsafe: sensor link lost ({why}), {'stopping armed' if armed else 'stopping'}")
        try:
            self.fill_telemetry()
            self.link.service(self._loop_now(), self.telemetry)
            if self.sync is not None:
                self.sync.transport.flush()
        except (OSError, AttributeError):
            pass

    def close(self) -> None:
        self.link.close()
        self.hal.close()

    def summary(self) -> dict:
        est = self.estimator
        return {"loop": self.stats.summary(), "sim_time_s": round(self._loop_now(), 6), "reason": self.exit_reason,
                "mode": self.commander.mode.name, "output_errors": self.output_errors,
                "sync_wait_s": round(self.sync.wait_s, 3) if self.sync is not None else None,
                "estimator": {"imu": est.imu_counts.tolist(), "mocap": est.mocap_counts.tolist()},
                "transport": {k: v for k, v in vars(self.hal.stats).items() if isinstance(v, int)},
                "hal": {name: {"ok": h.ok, "fault": h.fault, "errors": h.errors, "timeouts": h.timeouts,
                               **h.counters} for name, h in self.hal.health().items()},
                "hal_figures": self.hal.figures(),
                "events": [[round(t, 3), m] for t, m in self.commander.events]}
