r"""The commander: flight modes, arming checks, setpoint generation and the mocap failsafe.

Modes (flightstack.link.modes.FlightMode, the HEARTBEAT custom_mode):

    DISARMED --arm--> IDLE --takeoff--> TAKEOFF --(ramp done)--> HOVER --transform--> TRANSFORM --(done)--> HOVER
        ^               |                  |                       |  \\--land--> LAND --(touchdown)--> DISARMED
        +----disarm-----+                  +--------land-----------+

- IDLE: armed on the ground, fans at the ESC idle duty, integrators off; no takeoff within DISARM_DELAY
  disarms.
- TAKEOFF: the CoG altitude target climbs from the ground to home + the requested altitude along a trapezoidal
  profile (TKOFF_SPEED at most, CLIMB_RAMP_S to accelerate and to brake, its rate as velocity feed-forward); it
  never runs more than a leash ahead of the CoG (the profile waits, e.g. while the robot is still unsticking from the
  floor). The integrators run from the start of the climb: a robot heavier than its description lifts off only
  once they carry the missing thrust (the profile's acceleration is fed forward, so the climb's own tracking error
  is small and cancels between the ramps). While the profile waits the leash lengthens (LEASH up to LEASH_MAX at
  LEASH_GROW), so the P term helps the integrator; a climb that has waited TKOFF_STALL_S is announced once
  ("Takeoff: climb stalled ..."). They also run in HOVER and TRANSFORM, and while landing down to
  LAND_NO_INT_HEIGHT above home. The torque observer (control/torque_observer.py) runs once airborne, or earlier
  from the moment the robot pivots on the floor: a CoG offset lifts the light side first while the heavy side's
  contact holds, so the {CoG} frame tilts away from its resting attitude before the CoG has risen
  AIRBORNE_HEIGHT; beyond TKOFF_PIVOT_TILT the observer learns that tipping torque instead of leaving it to the
  attitude P term (a quad 3 cm off: 0.40 rad of tilt at lift-off, the six-link 0.39 rad and a false thrust-loss
  failsafe, docs/six_link.md).
- HOVER: holds the CoG at the target position with the {CoG} frame level at the target yaw (MAV_CMD_DO_REPOSITION
  and SET_POSITION_TARGET_LOCAL_NED move the target). A new target is never a step: the reference moves to it
  along a straight bounded-speed, bounded-acceleration profile (HOLD_SPEED, HOLD_ACC; flightstack.control.
  trajectory), its velocity and acceleration fed forward.
- TRANSFORM (paper section 5.2.1): the joints move to a named pose along a synchronised trapezoidal profile whose
  fastest joint never exceeds JOINT_SPEED_MAX, and the pose's desired body attitude R_des (its body_rpy, which
  defines {CoG} = {L_1} R_des^T, jsk_dragon.md 1.3) slews along the geodesic at no more than ATT_SLEW_RATE on the
  same profile; the controller keeps the {CoG} frame level meanwhile. Back to HOVER when both are done.
- GRASP (paper sections 4, 5.4.2): the grasp sequence of runtime/grasp_sequence.py drives the joints and the
  internal wrench while the CoG holds its target (hold commands move it: transport); back to HOVER once the form
  is open again (released, out of reach, or the object slipped out). Land is refused while grasping.
- LAND: the altitude target descends at LAND_SPEED (reached over CLIMB_RAMP_S), never more than LEASH_LAND below
  the CoG; touchdown (the target well below the CoG, which no longer descends) disarms.

- AUTO / RTL: the mission executor (runtime/mission.py) flies the uploaded mission, or the way back to the takeoff
  point, through these same modes (TAKEOFF, TRANSFORM and LAND items use them; AUTO and RTL move the CoG target
  between them); the failsafe acts in AUTO and RTL as in HOVER.

Arming checks ("PreArm: <reason>", stable texts so the link announces each once): estimator initialised, IMU and
mocap healthy, servo states fresh and without faults, battery at or above ARM_BATT_MIN_V, measured joints within
ARM_JOINT_TOL of the commanded pose, and the failsafes' preconditions. Failsafes: while flying, mocap silent for
longer than FS_MOCAP_TMO -> LAND; the others (runtime/failsafe.py, docs/failsafes.md) fire in `_run_failsafes` and
act by parameter: report, hold, land, force-land (LAND at FS_FLAND_SPEED without horizontal position feedback or
integrators), disarm.

The commander implements the GCS link's CommandHandler (its methods: runtime/commander_commands.py; its data types
and shared margins: runtime/commander_types.py): commands arrive between ticks and act from the next tick; a refused
command changes nothing. Per tick, `update(inputs)` advances the mode machine and returns the setpoints
(reused objects; nothing here does IO).
"""
from __future__ import annotations

import math

import numpy as np

from flightstack.control.controller import Targets
from flightstack.control.trajectory import LinearMove
from flightstack.link.modes import FlightMode
from flightstack.link.statustext import SEVERITY_INFO, SEVERITY_WARNING
from flightstack.link.telemetry import (
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    SERVO_TORQUE_OFF_GIMBALS,
    SERVO_TORQUE_OFF_JOINTS,
)
from params.frames import rot_from_rpy, rpy_from_rot
from params.robot_description import RobotDescription
from params.rotation import so3_exp, yaw_of

from .commander_commands import CommandHandlerMixin
from .commander_types import (
    AIRBORNE_HEIGHT,
    CLIMB_RAMP_S,
    FLYING,
    LAND_BELOW_S,
    LAND_NO_INT_HEIGHT,
    LAND_STILL_S,
    LAND_STILL_VZ,
    LEASH,
    LEASH_GROW,
    LEASH_LAND,
    LEASH_MAX,
    NAV_MODES,
    SERVO_STALE_S,
    TKOFF_STALL_S,
    Profile,
    Setpoints,
    TickInputs,
)
from .failsafe import (
    ACT_DISARM,
    ACT_FORCE_LAND,
    ACT_HOLD,
    ACT_LAND,
    ACT_REPORT,
    SEVERITY_CRITICAL,
    SEVERITY_EMERGENCY,
    Failsafes,
)
from .manipulate_sequence import ManipulateSequence
from .mission import MissionExecutor

# the modes of the per-tick tests (update, _outputs) as module constants: each FlightMode.X is a class attribute look-up
# (~0.13 us) and each tuple below was rebuilt per tick (~1 us)
_DISARMED, _IDLE, _TAKEOFF, _TRANSFORM, _LAND = (FlightMode.DISARMED, FlightMode.IDLE, FlightMode.TAKEOFF,
                                                 FlightMode.TRANSFORM, FlightMode.LAND)
_MOCAP_WATCHED = (FlightMode.TAKEOFF, FlightMode.HOVER, FlightMode.TRANSFORM, FlightMode.GRASP) + NAV_MODES
_INTEGRATING = (FlightMode.HOVER, FlightMode.TRANSFORM, FlightMode.GRASP) + NAV_MODES   # once airborne
_ON_GROUND = (FlightMode.DISARMED, FlightMode.IDLE)
_LANDED_STATE = {FlightMode.TAKEOFF: LANDED_TAKEOFF, FlightMode.HOVER: LANDED_IN_AIR,
                 FlightMode.TRANSFORM: LANDED_IN_AIR, FlightMode.LAND: LANDED_LANDING,
                 FlightMode.AUTO: LANDED_IN_AIR, FlightMode.RTL: LANDED_IN_AIR, FlightMode.GRASP: LANDED_IN_AIR}


class Commander(CommandHandlerMixin):
    """Mode machine and setpoints (see the module docstring). `statustext(severity, text)` reports to the GCS."""

    def __init__(self, desc: RobotDescription, registry, statustext=None, failsafes: Failsafes | None = None):
        self.desc = desc
        self.failsafes = failsafes            # runtime/failsafe.py (None: only the mocap timeout below)
        self.force_landing = False
        self.registry = registry
        self._say = statustext or (lambda severity, text: None)
        self.mode = FlightMode.DISARMED
        self.failsafe: str | None = None
        self.n_joints = desc.n_joints
        self.q_cmd = np.zeros(self.n_joints)
        self.q_initialized = False
        self.pose_name = ""
        self.body_R = np.eye(3)                   # the model's R_des (current body attitude setpoint)
        self.body_rpy = (0.0, 0.0, 0.0)
        self.home: np.ndarray | None = None
        self.yaw_target = 0.0
        self.targets = Targets()
        self.setpoints = Setpoints(self.targets, self.q_cmd)
        self.inputs = TickInputs()
        self.airborne = False
        self._rest_z = None           # {CoG} z axis (world) when the takeoff began: its tilt from there is a pivot
        self.pivoting = False         # TAKEOFF, not yet airborne, tilted beyond TKOFF_PIVOT_TILT from rest
        self._pivot_arrested = False  # that tilt has come back within TKOFF_PIVOT_TILT since (the pivot is over)
        self._reasons: list[str] = ["estimator not initialised"]
        self._reset_pending = False
        self._alt_final = 0.0
        self._climb = None                        # (z0, height, Profile) of the takeoff
        self._climb_t = 0.0
        self._leash = LEASH
        self._climb_wait_s = 0.0
        self._stall_said = False
        self._move: LinearMove | None = None     # the reference's move to a hold target
        self._land_t0 = 0.0
        self._land_still_since: float | None = None
        self._armed_at = 0.0                      # inputs.now of the last arming (DISARM_DELAY)
        # (q0, R0, q1, R1) -> None or why the rotors cannot hold the way (set by the vehicle: XFORM_CHECK)
        self.pose_check = None
        self._transform = None                    # (Profile, q0, q1, R0, log(R0^T R1), pose name)
        self.events: list[tuple[float, str]] = []  # (time, text) of mode changes, for logs and tests
        self.mission = MissionExecutor(self)
        self.manip = ManipulateSequence(self)     # runtime/manipulate_sequence.py (runs in HOVER)
        self.grasp_sequence = None                # runtime/grasp_sequence.py, attached by the vehicle

    # ------------------------------------------------------------------ helpers
    def _p(self, name: str) -> float:
        return self.registry.get(name)

    def _set_mode(self, mode: FlightMode, text: str | None = None, severity: int = SEVERITY_INFO) -> None:
        if mode != self.mode:
            self.mode = mode
            self.events.append((self.inputs.now, mode.name))
        if text:
            self._say(severity, text)

    def enter_sequence_mode(self, mode: FlightMode, text: str) -> None:
        """A sequence (grasp) takes the vehicle from HOVER into its mode; the position target stays."""
        self._set_mode(mode, text)

    def leave_sequence_mode(self, text: str) -> None:
        self._set_mode(FlightMode.HOVER, text)

    @property
    def armed(self) -> bool:
        return self.mode != FlightMode.DISARMED

    @property
    def servos_limp(self) -> bool:
        """Some servo's torque is off (servo_torque, disarmed only)."""
        return not (self.setpoints.torque_joints and self.setpoints.torque_gimbals)

    def _hold_here(self) -> None:
        """Target = the current CoG position, level at the current yaw, no velocity."""
        inp = self.inputs
        self.targets.position[:] = inp.cog_position
        self.targets.velocity[:] = 0.0
        self.targets.acceleration[:] = 0.0
        self._move = None
        self.yaw_target = yaw_of(inp.cog_R)
        self.targets.R[:] = rot_from_rpy(0.0, 0.0, self.yaw_target)

    def _set_body(self, R) -> None:
        self.body_R = np.array(R, dtype=float)
        r, p, y = rpy_from_rot(self.body_R)
        self.body_rpy = (float(r), float(p), float(y))

    def _nearest_pose(self, q) -> tuple[str, float]:
        best, best_err = "", math.inf
        for name, pose in self.desc.poses.items():
            err = float(np.max(np.abs(np.asarray(pose.q) - q))) if self.n_joints else 0.0
            if err < best_err:
                best, best_err = name, err
        return best, best_err

    def _init_joints(self, q_meas) -> None:
        """First servo reading: command the named pose the joints are at (within ARM_JOINT_TOL, which also sets
        the pose's body attitude), else hold the joints where they are (no named pose)."""
        name, err = self._nearest_pose(q_meas)
        if name and err <= self._p("ARM_JOINT_TOL"):
            pose = self.desc.pose(name)
            self.q_cmd[:] = pose.q
            self.pose_name = name
            self._set_body(rot_from_rpy(*pose.body_rpy))
        else:
            self.q_cmd[:] = q_meas
            self.pose_name = ""
        self.q_initialized = True

    # ------------------------------------------------------------------ arming checks
    def prearm_reasons(self) -> list[str]:
        """Why arming would be refused now (empty: ready). Texts are stable (no live numbers)."""
        inp = self.inputs
        reasons = []
        if not inp.estimator_initialized:
            reasons.append("estimator not initialised")
        if not inp.imu_healthy:
            reasons.append("IMU unhealthy")
        if not inp.mocap_healthy:
            reasons.append("mocap unhealthy")
        if inp.servo_t is None or inp.now - inp.servo_t > SERVO_STALE_S:
            reasons.append("servo states stale")
        elif inp.servo_fault:
            reasons.append("servo fault")
        vmin = self._p("ARM_BATT_MIN_V")
        if vmin > 0:
            if inp.battery_v is None or not math.isfinite(inp.battery_v):
                reasons.append("battery voltage unknown")
            elif inp.battery_v < vmin:
                reasons.append("battery below ARM_BATT_MIN_V")
        if inp.q_meas is not None and self.q_initialized:
            if self.n_joints and float(np.max(np.abs(inp.q_meas - self.q_cmd))) > self._p("ARM_JOINT_TOL"):
                reasons.append("joints not at the commanded pose")
        if self.servos_limp:
            reasons.append("servo torque off")
        if inp.weak_pose and self._p("ARM_CTRL_CHECK"):
            reasons.append("pose below the controllability bounds (SING_TAU_MIN, SING_F_MIN)")
        if self.failsafes is not None:
            reasons += self.failsafes.prearm_reasons(inp)
        return reasons

    # ------------------------------------------------------------------ per tick
    def update(self, inp: TickInputs) -> Setpoints:
        """Advance the mode machine by one tick and return the setpoints."""
        self.inputs = inp
        now = inp.now
        if not self.q_initialized and inp.q_meas is not None:
            self._init_joints(inp.q_meas)
        if self.mode == _DISARMED:       # only a disarmed vehicle reports (and arms on) pre-arm checks
            self._reasons = self.prearm_reasons()
        mode = self.mode
        if mode == _DISARMED:
            self._hold_here()
            if not self.setpoints.torque_joints and inp.q_meas is not None:   # limp: wherever a hand puts them
                self.q_cmd[:] = inp.q_meas
        elif mode == _IDLE:
            self._hold_here()
            delay = self._p("DISARM_DELAY")
            if delay > 0 and now - self._armed_at >= delay:
                self._disarm(f"Disarmed: no takeoff within {delay:g} s of arming (DISARM_DELAY)", SEVERITY_WARNING)
        else:
            if mode in _MOCAP_WATCHED and now - inp.last_mocap_t > self._p("FS_MOCAP_TMO"):
                self.failsafe = "mocap lost"
                self._start_land(f"Failsafe: mocap lost for > {self._p('FS_MOCAP_TMO'):g} s, landing",
                                 SEVERITY_CRITICAL)
            height = inp.cog_position[2] - self.home[2]
            if self.failsafes is not None:
                self._run_failsafes()
                if self.mode == _DISARMED:
                    return self._outputs()
            if not self.airborne and height > AIRBORNE_HEIGHT:
                self.airborne = True
            mode = self.mode
            if mode == _TAKEOFF and not self.airborne and not self.pivoting:
                self.pivoting = self._pivoted(inp.cog_R)
            if mode == _TAKEOFF and ((self.pivoting and not self._pivot_arrested)
                                     or height < self._p("TKOFF_TIP_ALT")):
                self._check_tipping(inp.cog_R, height)
                mode = self.mode
            if mode == _TAKEOFF:
                self._step_takeoff()
            elif mode == _TRANSFORM:
                self._step_transform()
            elif mode == _LAND:
                self._step_land()
            if self._move is not None:
                self._step_move()
        if self.manip.active:        # also when a failsafe disarmed: the sequence ends and drops its wrench
            self.manip.step()
        self.mission.step()
        if self.mode == _IDLE and self.failsafes is not None:
            self._run_failsafes()
        return self._outputs()

    def _outputs(self) -> Setpoints:
        inp = self.inputs
        sp = self.setpoints
        self.targets.in_air = (self.airborne and self.mode in FLYING) or (self.mode == _TAKEOFF and self.pivoting)
        self.targets.joints_still = self._transform is None and not self.manip.active
        tr = self._transform          # the planned joint rates and accelerations (joint reaction feed-forward)
        if tr is None:
            self.targets.joint_rate = self.targets.joint_acc = None
        else:
            self.targets.joint_rate = tr[0].rate(inp.now) * (tr[2] - tr[1])
            self.targets.joint_acc = tr[0].accel(inp.now) * (tr[2] - tr[1])
        mode = self.mode
        sp.armed = mode != _DISARMED        # (the armed property's test)
        sp.on_ground = mode in _ON_GROUND
        # integrators: from the start of the climb (they lift a robot heavier than its model), in the air, and not
        # near the ground when landing (the floor would wind them up), nor while force-landing
        sp.integrate = mode == _TAKEOFF or (self.airborne and mode in _INTEGRATING) or (
            mode == _LAND and self.airborne and inp.cog_position[2] - self.home[2] >= LAND_NO_INT_HEIGHT
            and not self.force_landing)
        sp.reset_integrators = self._reset_pending
        self._reset_pending = False
        return sp

    def _dt(self) -> float:
        return self.inputs.dt

    def _step_takeoff(self) -> None:
        """Climb along the profile, its rate and acceleration fed forward. When the CoG lags by more than the
        leash the profile waits; until the robot is airborne the leash grows while it waits (the P term pushes
        harder while the integrators build up the thrust a heavier robot needs), and TKOFF_STALL_S on the ground
        with the target a LEASH or more ahead is announced once; airborne, the leash is back to LEASH."""
        tg = self.targets
        z0, height, prof = self._climb
        dt = self._dt()
        tau = self._climb_t + dt
        z = z0 + height * prof.s(tau)
        cog_z = self.inputs.cog_position[2]
        if not self.airborne and tg.position[2] - cog_z >= LEASH - 1e-9:   # on the ground, a leash behind
            self._climb_wait_s += dt
        if z > cog_z + self._leash:   # the CoG lags: the profile waits for it
            tg.velocity[2] = 0.0
            tg.acceleration[2] = 0.0
            self._leash = min(LEASH_MAX, self._leash + LEASH_GROW * dt)
            if self._climb_wait_s >= TKOFF_STALL_S and not self._stall_said:
                self._stall_said = True
                self._say(SEVERITY_WARNING, f"Takeoff: climb stalled at {max(cog_z - self.home[2], 0.0):.2f} m "
                                            f"(target {tg.position[2] - self.home[2]:.2f} m): heavier than its "
                                            f"model? integrating thrust")
            return
        if self.airborne:             # lifted off: the integrators carry the weight now
            self._leash = LEASH
            self._climb_wait_s = 0.0
        self._climb_t = tau
        tg.position[2] = z
        tg.velocity[2] = height * prof.rate(tau)
        tg.acceleration[2] = height * prof.accel(tau)
        if prof.done(tau):
            tg.velocity[2] = 0.0
            tg.acceleration[2] = 0.0
            self._set_mode(FlightMode.HOVER, f"Takeoff complete, hovering at {self._alt_final - self.home[2]:.2f} m")

    def _tilt_from_rest(self, R) -> float:
        """The angle between the {CoG} z axis now (R: its attitude, world) and where it rested when the takeoff
        began."""
        c = float(self._rest_z[0] * R[0, 2] + self._rest_z[1] * R[1, 2] + self._rest_z[2] * R[2, 2])
        return math.acos(max(-1.0, min(1.0, c)))

    def _pivoted(self, R) -> bool:
        """The {CoG} frame has tilted more than TKOFF_PIVOT_TILT from where it rested when the takeoff began;
        TKOFF_PIVOT_TILT 0 = never."""
        limit = self._p("TKOFF_PIVOT_TILT")
        if limit <= 0.0 or self._rest_z is None:
            return False
        return self._tilt_from_rest(R) > limit

    def _check_tipping(self, R, height: float) -> None:
        """A takeoff that tips the robot over is aborted by disarming beyond TKOFF_TIP_TILT from rest: the robot
        falls back onto the floor, where with its rotors on it would go over.
        - A pivot that began on the floor and has not come back within TKOFF_PIVOT_TILT is the robot rolling over
          the edge it stands on (a six-link zig-zag whose CoG is 2-3 cm off its description, docs/six_link.md
          sec. 6): part of it is still on the floor and the tilt grows faster than the loss-of-control failsafe's
          debounce.
        - Below TKOFF_TIP_ALT above home the robot is low enough for the disarm to be a drop (a climb that stalls
          near the floor while an attitude the rotors cannot hold grows: a five-link robot 20 % heavier with its
          CoG 3 cm off). Higher up the tilt is the loss-of-control failsafe's (FS_TILT_MAX): it force-lands."""
        tilt = self._tilt_from_rest(R)
        on_floor = self.pivoting and not self._pivot_arrested
        if on_floor and tilt <= self._p("TKOFF_PIVOT_TILT"):
            self._pivot_arrested = True
            on_floor = False
        if not on_floor and height >= self._p("TKOFF_TIP_ALT"):
            return
        limit = self._p("TKOFF_TIP_TILT")
        if limit > 0.0 and tilt > limit:
            where = "pivoting on the floor" if on_floor else f"{max(height, 0.0):.2f} m up"
            self.failsafe = "takeoff tipping"
            self.events.append((self.inputs.now, "FAILSAFE takeoff tipping"))
            self._failsafe_action(ACT_DISARM, f"Failsafe: takeoff tipping over ({tilt:.2f} rad from rest, "
                                              f"{where}), disarming", SEVERITY_EMERGENCY)

    def _step_move(self) -> None:
        """The reference along its move to the hold target (position, velocity, acceleration feed-forward)."""
        tg, now = self.targets, self.inputs.now
        p, v, a = self._move.sample(now)
        tg.position[:], tg.velocity[:], tg.acceleration[:] = p, v, a
        if self._move.done(now):
            self._move = None

    def _stop_move(self) -> None:
        self._move = None
        self.targets.velocity[:] = 0.0
        self.targets.acceleration[:] = 0.0

    def _step_transform(self) -> None:
        prof, q0, q1, R0, w, name = self._transform
        now = self.inputs.now
        s = prof.s(now)
        self.q_cmd[:] = q0 + s * (q1 - q0)
        if w is not None:
            self._set_body(R0 @ so3_exp(s * w))
        if prof.done(now):
            self.q_cmd[:] = q1
            if w is not None:
                self._set_body(R0 @ so3_exp(w))
            self.pose_name = name
            self._transform = None
            self._set_mode(FlightMode.HOVER, f"Transform to '{name}' complete")

    def _start_land(self, text: str, severity: int = SEVERITY_INFO) -> None:
        if self._transform is not None:   # stop the joints where they are
            self._transform = None
            self.pose_name = ""
        self._stop_move()
        tg = self.targets
        tg.position[2] = min(tg.position[2], self.inputs.cog_position[2])
        tg.velocity[:] = 0.0
        self._land_still_since = None
        self._land_t0 = self.inputs.now
        self._set_mode(FlightMode.LAND, text, severity)

    def _step_land(self) -> None:
        inp, tg = self.inputs, self.targets
        speed = self._p("FS_FLAND_SPEED") if self.force_landing else self._p("LAND_SPEED")
        if self.force_landing:   # no horizontal position feedback: only the velocity is damped
            tg.position[:2] = inp.cog_position[:2]
            tg.velocity[:2] = 0.0
        v = speed * min(1.0, (inp.now - self._land_t0) / CLIMB_RAMP_S)
        z = tg.position[2] - v * self._dt()
        floor = inp.cog_position[2] - LEASH_LAND
        if z <= floor:                  # the CoG lags (or rests on the ground): the target waits LEASH_LAND below
            tg.position[2] = floor
            tg.velocity[2] = 0.0
        else:
            tg.position[2] = z
            tg.velocity[2] = -v
        resting = tg.position[2] < inp.cog_position[2] - LAND_BELOW_S and abs(inp.cog_velocity[2]) < LAND_STILL_VZ
        if not resting:
            self._land_still_since = None
            return
        if self._land_still_since is None:
            self._land_still_since = inp.now
        elif inp.now - self._land_still_since >= LAND_STILL_S:
            self._touchdown()

    # ------------------------------------------------------------------ failsafe actions
    def _run_failsafes(self) -> None:
        """Act on the failsafes that fired this tick (runtime/failsafe.py); the most severe action wins."""
        for trig in self.failsafes.check(self.inputs, self.mode.name, self.home, self.airborne, self.q_cmd):
            self.failsafe = trig.name
            self.events.append((self.inputs.now, f"FAILSAFE {trig.name}"))
            self._failsafe_action(trig.action, trig.text, trig.severity)

    def _failsafe_action(self, action: int, text: str, severity: int) -> None:
        """A failsafe lands (or holds) where the robot is: a target it was flying to (a fence breach) is dropped."""
        mode = self.mode
        if action in (ACT_HOLD, ACT_LAND, ACT_FORCE_LAND) and mode != FlightMode.LAND:
            self.targets.position[:2] = self.inputs.cog_position[:2]
            self.targets.velocity[:2] = 0.0
        if action == ACT_REPORT:
            self._say(severity, text)
        elif action == ACT_DISARM or mode == FlightMode.IDLE:
            self.airborne = False
            self._transform = None
            self._reset_pending = True
            self.force_landing = False
            self._set_mode(FlightMode.DISARMED, text, severity)
        elif action == ACT_HOLD and mode == FlightMode.GRASP:   # hold here, the grasp goes on
            self._hold_here()
            self._say(severity, text)
        elif action == ACT_HOLD and mode in (FlightMode.TAKEOFF, FlightMode.TRANSFORM, FlightMode.HOVER):
            if self._transform is not None:
                self._transform = None
                self.pose_name = ""
            self._hold_here()
            self._set_mode(FlightMode.HOVER, text, severity)
        elif action == ACT_FORCE_LAND and not (mode == FlightMode.LAND and self.force_landing):
            self.force_landing = True
            if mode == FlightMode.LAND:
                self._say(severity, text)
            else:
                self._start_land(text, severity)
        elif action in (ACT_LAND, ACT_HOLD) and mode != FlightMode.LAND:
            self._start_land(text, severity)
        else:                       # already landing as asked (or more forcefully)
            self._say(severity, text)

    def _touchdown(self) -> None:
        self.force_landing = False
        self.airborne = False
        self._reset_pending = True
        self.failsafe = None
        self._set_mode(FlightMode.DISARMED, "Landed, disarmed")

    # ------------------------------------------------------------------ telemetry
    def fill_telemetry(self, tel) -> None:
        """Mode, arming state and targets into a VehicleTelemetry."""
        mode = self.mode
        tel.mode_name = mode.name
        tel.custom_mode = int(mode)
        tel.armed = self.armed
        tel.landed_state = _LANDED_STATE.get(mode, LANDED_ON_GROUND)
        tel.system_status = MAV_STATE_CRITICAL if self.failsafe and self.armed else (
            MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY)
        tel.prearm_reasons = self._reasons
        tel.prearm_ok = not self._reasons
        # the operator's target: the goal of a hold move under way (the reference moves to it)
        tel.cog_target_enu = self._move.p1 if self._move is not None else self.targets.position
        tel.yaw_target = self.yaw_target
        tel.pose_name = self.pose_name
        tel.joint_q_target = self.q_cmd
        sp = self.setpoints
        tel.servo_torque_off = (0 if sp.torque_joints else SERVO_TORQUE_OFF_JOINTS) | (
            0 if sp.torque_gimbals else SERVO_TORQUE_OFF_GIMBALS)
        if self.home is not None:
            tel.home_position_enu = self.home
        self.mission.fill_telemetry(tel)
        self.manip.fill_telemetry(tel)

__all__ = ["Commander", "Setpoints", "TickInputs", "Profile", "FLYING"]
