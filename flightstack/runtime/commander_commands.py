"""The commander's half that answers the GCS link (flightstack.link.api.CommandHandler): arm, disarm, takeoff,
land, hold, transform, servo torque, mode changes, missions, grasp and manipulation. Commands arrive between ticks
and act from the next tick; a refused one changes nothing. Mixed into runtime/commander.Commander, whose state and
helpers (_p, _set_mode, _hold_here, _start_land, ...) these methods use."""
from __future__ import annotations

import numpy as np

from flightstack.control.trajectory import LinearMove
from flightstack.link.api import MAV_RESULT_UNSUPPORTED, CommandResult
from flightstack.link.modes import FlightMode
from flightstack.link.statustext import SEVERITY_INFO, SEVERITY_WARNING
from params.frames import rot_from_rpy
from params.rotation import so3_log

from .commander_types import AIRBORNE_HEIGHT, CLIMB_RAMP_S, LEASH, NAV_MODES, Profile


class CommandHandlerMixin:
    def pose_names(self) -> list[str]:
        return list(self.desc.poses)

    def arm(self, force: bool) -> CommandResult:
        if self.mode != FlightMode.DISARMED:
            return CommandResult.denied("Arm: already armed")
        if not force and self._reasons:
            return CommandResult.denied(f"PreArm: {self._reasons[0]}")
        if not self.inputs.estimator_initialized:
            return CommandResult.denied("Arm: no state estimate")   # even forced: nothing to control with
        if self.servos_limp:                                        # even forced: limp links cannot fly
            return CommandResult.denied("Arm: servo torque off (turn it on first)")
        self._hold_here()
        self.home = self.targets.position.copy()
        self.airborne = False
        self._reset_pending = True
        self.failsafe = None
        self.force_landing = False
        if self.failsafes is not None:
            self.failsafes.reset()
        self._armed_at = self.inputs.now        # DISARM_DELAY counts from here
        self._set_mode(FlightMode.IDLE, "Armed" + (" (forced)" if force else ""))
        return CommandResult.accepted()

    def disarm(self, force: bool) -> CommandResult:
        if self.mode == FlightMode.DISARMED:
            return CommandResult.denied("Disarm: already disarmed")
        if self.mode != FlightMode.IDLE and not force:
            return CommandResult.denied(f"Disarm: flying ({self.mode.name}); land first or force")
        self._disarm("Disarmed" + (" (forced)" if force else ""),
                     SEVERITY_WARNING if force and self.mode != FlightMode.IDLE else SEVERITY_INFO)
        return CommandResult.accepted()

    def _disarm(self, text: str, severity: int) -> None:
        self.airborne = False
        self._transform = None
        self._reset_pending = True
        self.force_landing = False
        self._set_mode(FlightMode.DISARMED, text, severity)

    def takeoff(self, altitude_m: float) -> CommandResult:
        if self.mode == FlightMode.DISARMED:
            return CommandResult.denied("Takeoff: not armed")
        if self.mode != FlightMode.IDLE:
            return CommandResult.denied(f"Takeoff: already flying ({self.mode.name})")
        if not self.inputs.mocap_healthy:
            return CommandResult.denied("Takeoff: mocap unhealthy")
        self._hold_here()
        self.targets.position[:2] = self.home[:2]
        z0 = float(self.targets.position[2])
        self._alt_final = self.home[2] + float(altitude_m)
        height = max(self._alt_final - z0, 0.0)
        self._climb = (z0, height, Profile(0.0, Profile.duration_for(height, self._p("TKOFF_SPEED"), CLIMB_RAMP_S),
                                           CLIMB_RAMP_S))
        self._climb_t = 0.0
        self._leash = LEASH
        self._climb_wait_s = 0.0
        self._stall_said = False
        self.airborne = False
        self.pivoting = False
        self._pivot_arrested = False
        self._rest_z = np.array(self.inputs.cog_R[:, 2], dtype=float)
        self._set_mode(FlightMode.TAKEOFF, f"Takeoff to {altitude_m:.2f} m")
        return CommandResult.accepted()

    def land(self) -> CommandResult:
        if self.mode == FlightMode.GRASP:
            return CommandResult.denied("Land: grasping; release the object first")
        if self.mode not in (FlightMode.TAKEOFF, FlightMode.HOVER, FlightMode.TRANSFORM) + NAV_MODES:
            return CommandResult.denied("Land: not flying" if self.mode != FlightMode.LAND else
                                        "Land: already landing")
        self._start_land("Landing")
        return CommandResult.accepted()

    def hold(self, x: float, y: float, z: float, yaw: float | None) -> CommandResult:
        if self.manip.active:
            return CommandResult.denied("Hold: manipulating (stop it first)")
        if self.mode not in (FlightMode.HOVER, FlightMode.TRANSFORM, FlightMode.GRASP):
            return CommandResult.denied(f"Hold: only while hovering (mode {self.mode.name})")
        if self.home is not None and z < self.home[2] + AIRBORNE_HEIGHT:
            return CommandResult.denied("Hold: target below the takeoff height; use land")
        # from where the reference is now, at rest (a hold during a move restarts the move from its current point)
        self._move = LinearMove(self.targets.position, (x, y, z), self.inputs.now, self._p("HOLD_SPEED"),
                                self._p("HOLD_ACC"))
        self._step_move()
        if yaw is not None:
            self.yaw_target = float(yaw)
            self.targets.R[:] = rot_from_rpy(0.0, 0.0, self.yaw_target)
        return CommandResult.accepted()

    def transform(self, pose: str, duration_s: float) -> CommandResult:
        if self.mode == FlightMode.TRANSFORM:
            return CommandResult.rejected("Transform: already transforming")
        if self.manip.active:
            return CommandResult.denied("Transform: manipulating (stop it first)")
        if self.mode not in (FlightMode.HOVER, FlightMode.AUTO):
            return CommandResult.denied(f"Transform: only while hovering (mode {self.mode.name})")
        target = self.desc.pose(pose)
        q0, q1 = self.q_cmd.copy(), np.asarray(target.q, dtype=float)
        R0, R1 = self.body_R.copy(), rot_from_rpy(*target.body_rpy)
        if self.pose_check is not None and self._p("XFORM_CHECK"):
            why = self.pose_check(q0, R0, q1, R1)      # the vehicle's: the hover allocation along the way
            if why:
                return CommandResult.denied(f"Transform: the rotors cannot hold '{pose}' {why} (XFORM_CHECK)")
        w = so3_log(R0.T @ R1)
        angle = float(np.linalg.norm(w))
        dq = float(np.max(np.abs(q1 - q0))) if self.n_joints else 0.0
        T = max(Profile.duration_for(dq, self._p("JOINT_SPEED_MAX")),
                Profile.duration_for(angle, self._p("ATT_SLEW_RATE")), float(duration_s))
        if T <= 0.0:
            self.pose_name = pose
            return CommandResult.accepted(f"Transform: already at '{pose}'")
        self._transform = (Profile(self.inputs.now, T), q0, q1, R0, w if angle > 1e-9 else None, pose)
        self.pose_name = ""
        self._set_mode(FlightMode.TRANSFORM, f"Transform to '{pose}' ({T:.1f} s)")
        return CommandResult.accepted()

    def servo_torque(self, enable: bool, joints: bool, gimbals: bool) -> CommandResult:
        """Disarmed only: the joint and/or gimbal servos' torque off (limp: the links can be placed by hand, e.g.
        a robot powered up lying straight, a pose ARM_CTRL_CHECK refuses and the joints cannot leave on the
        floor: a transform there stalled the quad's middle yaw joint, docs/failsafes.md) or on again, the joints
        then held where they are (the named pose within ARM_JOINT_TOL, else the measured angles: no jump)."""
        if self.mode != FlightMode.DISARMED:
            return CommandResult.denied(f"Servo torque: only while disarmed (mode {self.mode.name})")
        which = "all servos" if joints and gimbals else "the joints" if joints else "the gimbals"
        sp = self.setpoints
        if not enable:
            if joints:
                sp.torque_joints = False
                self.pose_name = ""
            if gimbals:
                sp.torque_gimbals = False
            self._say(SEVERITY_INFO, f"Servo torque off ({which}): limp, arming refused until it is on")
            return CommandResult.accepted()
        if joints and not sp.torque_joints:
            q = self.inputs.q_meas if self.inputs is not None else None
            if q is None:
                return CommandResult.denied("Servo torque: the joint angles are not known (servo states missing)")
            self._init_joints(q)
            sp.torque_joints = True
        if gimbals:
            sp.torque_gimbals = True
        held = f" at '{self.pose_name}'" if joints and self.pose_name else " where they are" if joints else ""
        self._say(SEVERITY_INFO, f"Servo torque on ({which})" + (f": the joints held{held}" if joints else ""))
        return CommandResult.accepted()

    def set_mode(self, base_mode: int, custom_mode: int) -> CommandResult:
        target = FlightMode(custom_mode)
        if target == self.mode:
            return CommandResult.accepted()
        if target == FlightMode.DISARMED:
            return self.disarm(False)
        if target == FlightMode.IDLE:
            return self.arm(False) if self.mode == FlightMode.DISARMED else CommandResult.denied(
                f"Mode: IDLE only from DISARMED (mode {self.mode.name})")
        if target == FlightMode.TAKEOFF:
            return self.takeoff(self._p("TKOFF_ALT"))
        if target == FlightMode.LAND:
            return self.land()
        if target == FlightMode.HOVER:
            if self.mode == FlightMode.TAKEOFF:
                self._hold_here()
                self.targets.position[:2] = self.home[:2]
                self._set_mode(FlightMode.HOVER, "Takeoff stopped, hovering")
                return CommandResult.accepted()
            if self.mode in NAV_MODES:          # the mission (or RTL) stops where it is; MISSION_START resumes
                self._hold_here()
                self._set_mode(FlightMode.HOVER, f"{self.mode.name} stopped, hovering")
                return CommandResult.accepted()
            return CommandResult.denied(f"Mode: HOVER only from TAKEOFF, AUTO or RTL (mode {self.mode.name})")
        if target == FlightMode.TRANSFORM:
            return CommandResult.denied("Mode: use MAV_CMD_DRAGON_TRANSFORM to transform")
        if target == FlightMode.AUTO:
            return self.mission.start()
        if target == FlightMode.RTL:
            return self.mission.return_to_launch()
        return CommandResult(MAV_RESULT_UNSUPPORTED, f"Mode: {target.name} is not available yet")

    # missions and RTL (runtime/mission.py)
    def mission_replace(self, items) -> CommandResult:
        return self.mission.replace(items)

    def mission_clear(self) -> CommandResult:
        return self.mission.clear()

    def mission_set_current(self, seq: int) -> CommandResult:
        return self.mission.set_current(seq)

    def mission_start(self, first: int) -> CommandResult:
        return self.mission.start(first)

    def mission_pause(self, pause: bool) -> CommandResult:
        return self.mission.pause(pause)

    def return_to_launch(self) -> CommandResult:
        return self.mission.return_to_launch()

    def grasp(self, contact_force: float) -> CommandResult:
        if self.grasp_sequence is None:
            return CommandResult(MAV_RESULT_UNSUPPORTED, "Grasp: not available in this build")
        if self.manip.active:
            return CommandResult.denied("Grasp: manipulating (stop it first)")
        return self.grasp_sequence.request_grasp(self, contact_force)

    def release(self) -> CommandResult:
        if self.grasp_sequence is None:
            return CommandResult(MAV_RESULT_UNSUPPORTED, "Release: not available in this build")
        return self.grasp_sequence.request_release(self)

    def manipulate(self, start: bool, goal_xy=None, goal_yaw: float | None = None, contact: int = 0) -> CommandResult:
        if not start:
            return self.manip.stop()
        if goal_xy is None:
            return CommandResult.denied("Manipulate: a goal position is needed")
        return self.manip.start(goal_xy, goal_yaw, contact)
