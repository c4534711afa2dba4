"""What the ground station knows about the vehicle, built from the messages it sends; `snapshot()` is the JSON the
monitor prints with `--once --json` and the model its dashboard renders.

Frames: the snapshot uses the flight stack's own frames (world ENU with z up, bodies FLU, yaw as the ENU heading
from east, counter-clockwise), the frames of scenario reports, `dragon gcs hold` and the log plots. MAVLink carries
NED/FRD; the conversion happens here, once, with params.frames. Angles in radians, SI units throughout.
"""
from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from flightstack.link.dialect import mavlink as dialect
from flightstack.link.encode import heading_enu
from flightstack.link.modes import mode_name
from params import frames

from .client import severity_name, statustext_text

MAV_STATE_NAMES = {0: "UNINIT", 1: "BOOT", 2: "CALIBRATING", 3: "STANDBY", 4: "ACTIVE", 5: "CRITICAL",
                   6: "EMERGENCY", 7: "POWEROFF", 8: "FLIGHT_TERMINATION"}
LANDED_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}
METHOD_NAMES = {0: "proposed", 1: "conventional"}
BRANCH_FLAGS = ((dialect.DRAGON_ALLOC_BRANCH_TWO_STAGE, "two_stage"),
                (dialect.DRAGON_ALLOC_BRANCH_CONVENTIONAL, "conventional"),
                (dialect.DRAGON_ALLOC_BRANCH_SR_INVERSE, "sr_inverse"),
                (dialect.DRAGON_ALLOC_BRANCH_SINGULARITY, "singularity_avoidance"),
                (dialect.DRAGON_ALLOC_BRANCH_SATURATED, "saturated"),
                (dialect.DRAGON_ALLOC_BRANCH_NOT_CONVERGED, "not_converged"))
SENSORS = (("imu", dialect.MAV_SYS_STATUS_SENSOR_3D_GYRO | dialect.MAV_SYS_STATUS_SENSOR_3D_ACCEL),
           ("mocap", dialect.MAV_SYS_STATUS_SENSOR_VISION_POSITION),
           ("estimator", dialect.MAV_SYS_STATUS_AHRS),
           ("servos", dialect.MAV_SYS_STATUS_SENSOR_PROPULSION),
           ("escs", dialect.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS),
           ("battery", dialect.MAV_SYS_STATUS_SENSOR_BATTERY),
           ("logging", dialect.MAV_SYS_STATUS_LOGGING),
           ("geofence", dialect.MAV_SYS_STATUS_GEOFENCE))
PREARM_BIT = dialect.MAV_SYS_STATUS_PREARM_CHECK
PREARM_PREFIX = "PreArm: "
PREARM_PASSED = "PreArm: checks passed"
MAX_TEXTS = 50
MAX_PARAM_CHANGES = 20


def joint_names(n: int) -> list[str]:
    """q1_pitch, q1_yaw, q2_pitch, ... (the DESIGN joint order)."""
    return [f"q{i // 2 + 1}_{'pitch' if i % 2 == 0 else 'yaw'}" for i in range(n)]


def enu(v_ned) -> list[float]:
    return [float(x) for x in frames.vec_ned_to_enu(list(v_ned)[:3])]


def flu(v_frd) -> list[float]:
    return [float(x) for x in frames.vec_frd_to_flu(list(v_frd)[:3])]


def attitude_enu_flu(q_ned_frd) -> tuple[list[float], list[float]] | None:
    """(quaternion w,x,y,z FLU->ENU, roll/pitch/yaw ZYX) of a FRD->NED quaternion; None if not a rotation."""
    q = np.asarray(q_ned_frd, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-6:
        return None
    R = frames.rot_ned_frd_to_enu_flu(frames.quat_to_rot(q))
    return [float(x) for x in frames.rot_to_quat(R)], [float(x) for x in frames.rpy_from_rot(R)]


def rpy_enu_flu(roll: float, pitch: float, yaw: float) -> list[float] | None:
    """ENU/FLU roll, pitch, yaw of a NED/FRD attitude given as ATTITUDE's roll, pitch, yaw."""
    if not all(math.isfinite(v) for v in (roll, pitch, yaw)):
        return None
    R = frames.rot_ned_frd_to_enu_flu(frames.rot_from_rpy(roll, pitch, yaw))
    return [float(x) for x in frames.rpy_from_rot(R)]


def branch_flags(bits: int) -> list[str]:
    return [name for bit, name in BRANCH_FLAGS if int(bits) & bit]


def servo_torque_off(bits: int) -> list[str]:
    """The servo groups a DRAGON_JOINT_STATUS.torque_off bitmask names as limp: [], ["joints"], ["gimbals"] or both."""
    return [name for bit, name in ((dialect.DRAGON_SERVO_TORQUE_OFF_JOINTS, "joints"),
                                   (dialect.DRAGON_SERVO_TORQUE_OFF_GIMBALS, "gimbals")) if int(bits) & bit]


def branch_mode(bits: int) -> str:
    """The allocation branch an operator cares about: singularity avoidance, SR-inverse or normal."""
    if int(bits) & dialect.DRAGON_ALLOC_BRANCH_SINGULARITY:
        return "singularity_avoidance"
    if int(bits) & dialect.DRAGON_ALLOC_BRANCH_SR_INVERSE:
        return "sr_inverse"
    return "normal"


def _f(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _fl(values) -> list[float | None]:
    return [_f(v) for v in values]


def _sub(a, b):
    return [None if x is None or y is None else x - y for x, y in zip(a, b)]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class VehicleState:
    """Latest values from the vehicle's telemetry (feed every message with `feed`)."""

    def __init__(self, clock=time.monotonic, wall=time.time) -> None:
        self.clock = clock
        self.wall = wall
        self.last: dict[str, object] = {}          # message type -> latest message
        self.last_t: dict[str, float] = {}         # message type -> clock time received
        self.vehicle_time_s: float | None = None
        self.texts: deque[dict] = deque(maxlen=MAX_TEXTS)
        self.prearm_problems: dict[str, float] = {}
        self.params: dict[str, float] = {}
        self.param_changes: deque[dict] = deque(maxlen=MAX_PARAM_CHANGES)
        self.mode_changes: deque[dict] = deque(maxlen=MAX_TEXTS)
        self.acks: deque[dict] = deque(maxlen=10)

    # ------------------------------------------------------------------ input
    def feed(self, msg) -> None:
        mtype = msg.get_type()
        now = self.clock()
        if mtype == "HEARTBEAT" and (msg.type == dialect.MAV_TYPE_GCS
                                     or msg.autopilot == dialect.MAV_AUTOPILOT_INVALID):
            return  # another ground station's heartbeat relayed to us
        prev = self.last.get(mtype)
        self.last[mtype] = msg
        self.last_t[mtype] = now
        if hasattr(msg, "time_usec") and mtype not in ("TIMESYNC", "PING"):
            self.vehicle_time_s = msg.time_usec * 1e-6
        elif hasattr(msg, "time_boot_ms"):
            self.vehicle_time_s = msg.time_boot_ms * 1e-3
        handler = getattr(self, "_on_" + mtype.lower(), None)
        if handler is not None:
            handler(msg, prev)

    def _on_heartbeat(self, msg, prev) -> None:
        armed = bool(msg.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED)
        if prev is None or prev.custom_mode != msg.custom_mode or \
                bool(prev.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED) != armed:
            self.mode_changes.append({"wall_time": self.wall(), "vehicle_time_s": self.vehicle_time_s,
                                      "mode": mode_name(msg.custom_mode), "armed": armed})
        if armed:
            self.prearm_problems.clear()

    def _on_sys_status(self, msg, prev) -> None:
        if msg.onboard_control_sensors_health & PREARM_BIT:
            self.prearm_problems.clear()

    def _on_command_ack(self, msg, prev) -> None:
        self.acks.append({"command": int(msg.command), "result": int(msg.result), "wall_time": self.wall()})
        if msg.command == dialect.MAV_CMD_RUN_PREARM_CHECKS and msg.result == dialect.MAV_RESULT_ACCEPTED:
            self.prearm_problems.clear()   # the texts that follow list what fails now

    def _on_statustext(self, msg, prev) -> None:
        # chunked texts arrive joined (GcsClient's TextAssembler)
        self.add_text(int(msg.severity), statustext_text(msg))

    def add_text(self, severity: int, text: str) -> None:
        self.texts.append({"wall_time": self.wall(), "vehicle_time_s": self.vehicle_time_s,
                           "severity": severity_name(severity), "severity_level": severity, "text": text})
        if text == PREARM_PASSED:
            self.prearm_problems.clear()
        elif text.startswith(PREARM_PREFIX):
            self.prearm_problems[text[len(PREARM_PREFIX):]] = self.clock()

    def _on_param_value(self, msg, prev) -> None:
        from .params import param_id, param_value
        name = param_id(msg)
        value = param_value(msg)
        old = self.params.get(name)
        if old is not None and old != value:
            self.param_changes.append({"wall_time": self.wall(), "name": name, "old": old, "value": value})
        self.params[name] = value

    # ------------------------------------------------------------------ output
    def age(self, mtype: str) -> float | None:
        t = self.last_t.get(mtype)
        return None if t is None else self.clock() - t

    def has(self, *mtypes: str) -> bool:
        return all(m in self.last for m in mtypes)

    def snapshot(self, link: dict | None = None, watched: list[str] | None = None) -> dict:
        """JSON-ready view of everything known (None where nothing was received)."""
        out: dict = {"frame": "ENU/FLU", "wall_time": self.wall(), "vehicle_time_s": self.vehicle_time_s}
        if link is not None:
            out["link"] = link
        hb = self.last.get("HEARTBEAT")
        out["vehicle"] = None if hb is None else {
            "sysid": hb.get_srcSystem(), "compid": hb.get_srcComponent(), "type": int(hb.type),
            "autopilot": int(hb.autopilot)}
        out["mode"] = None if hb is None else mode_name(hb.custom_mode)
        out["custom_mode"] = None if hb is None else int(hb.custom_mode)
        out["armed"] = None if hb is None else bool(hb.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED)
        out["system_status"] = None if hb is None else MAV_STATE_NAMES.get(hb.system_status, str(hb.system_status))
        ess = self.last.get("EXTENDED_SYS_STATE")
        out["landed_state"] = None if ess is None else LANDED_NAMES.get(ess.landed_state, str(ess.landed_state))
        out["health"] = self._health()
        out["prearm"] = self._prearm()
        out["cog"] = self._cog()
        out["attitude"] = self._attitude()
        out["rotors"], out["allocation"] = self._allocation()
        out["joints"] = self._joints()
        out["loop"] = self._loop()
        out["wrench_estimate"] = self._wrench()
        out["manipulation"] = self._manipulation()
        out["grasp"] = self._grasp()
        names = sorted(self.params) if watched is None else list(watched)
        out["params"] = {n: self.params.get(n) for n in names}
        out["param_changes"] = list(self.param_changes)
        out["mode_changes"] = list(self.mode_changes)
        out["status_texts"] = list(self.texts)
        out["message_age_s"] = {k: round(self.clock() - t, 3) for k, t in sorted(self.last_t.items())}
        return out

    def _health(self) -> dict | None:
        st = self.last.get("SYS_STATUS")
        if st is None:
            return None
        present, enabled, health = (st.onboard_control_sensors_present, st.onboard_control_sensors_enabled,
                                    st.onboard_control_sensors_health)
        sensors = {}
        for name, bits in SENSORS:
            if present & bits:
                sensors[name] = "ok" if (health & bits) == bits else ("FAIL" if enabled & bits else "disabled")
        volt = None if st.voltage_battery in (65535, -1) else st.voltage_battery / 1000.0
        current = None if st.current_battery == -1 else st.current_battery / 100.0
        remaining = None if st.battery_remaining == -1 else int(st.battery_remaining)
        return {"sensors": sensors, "load_pct": st.load / 10.0, "battery_v": volt, "battery_a": current,
                "battery_pct": remaining, "comm_errors": int(st.errors_comm)}

    def _prearm(self) -> dict:
        st = self.last.get("SYS_STATUS")
        ok = None if st is None else bool(st.onboard_control_sensors_health & PREARM_BIT)
        problems = [] if ok else sorted(self.prearm_problems)
        return {"ok": ok, "problems": problems}

    def _cog(self) -> dict | None:
        lp = self.last.get("LOCAL_POSITION_NED")
        cs = self.last.get("DRAGON_CONTROL_STATUS")
        pt = self.last.get("POSITION_TARGET_LOCAL_NED")
        if lp is None and cs is None and pt is None:
            return None
        pos = None if lp is None else enu((lp.x, lp.y, lp.z))
        vel = None if lp is None else enu((lp.vx, lp.vy, lp.vz))
        if cs is not None:
            target = enu(cs.cog_target)
        elif pt is not None:
            target = enu((pt.x, pt.y, pt.z))
        else:
            target = None
        err = enu(cs.pos_error) if cs is not None else (
            _sub(pos, target) if pos is not None and target is not None else None)
        return {"position": pos, "velocity": vel, "target": target, "error": err}

    def _attitude(self) -> dict | None:
        aq = self.last.get("ATTITUDE_QUATERNION")
        at = self.last.get("ATTITUDE")
        cs = self.last.get("DRAGON_CONTROL_STATUS")
        pt = self.last.get("POSITION_TARGET_LOCAL_NED")
        if aq is None and at is None and cs is None:
            return None
        q = rpy = rates = None
        if aq is not None:
            conv = attitude_enu_flu((aq.q1, aq.q2, aq.q3, aq.q4))
            if conv is not None:
                q, rpy = conv
            rates = flu((aq.rollspeed, aq.pitchspeed, aq.yawspeed))
        elif at is not None:
            rpy = rpy_enu_flu(at.roll, at.pitch, at.yaw)
        if at is not None:
            rates = flu((at.rollspeed, at.pitchspeed, at.yawspeed))
        yaw_target = None
        if cs is not None:
            yaw_target = heading_enu(cs.yaw_target)
        elif pt is not None:
            yaw_target = heading_enu(pt.yaw)
        err = flu(cs.att_error) if cs is not None else None
        yaw_err = None if rpy is None or yaw_target is None else _wrap(rpy[2] - yaw_target)
        return {"q": q, "rpy": rpy, "rates": rates, "yaw_target": yaw_target, "yaw_error": yaw_err,
                "error": err}

    def _allocation(self):
        cs = self.last.get("DRAGON_CONTROL_STATUS")
        if cs is None:
            return None, None
        n = int(cs.n_rotors)
        rotors = {"thrust": _fl(cs.thrust[:n]), "phi": _fl(cs.phi[:n]), "theta": _fl(cs.theta[:n])}
        w = list(cs.wrench_des)
        alloc = {"method": METHOD_NAMES.get(cs.method, str(cs.method)), "branch": branch_mode(cs.branch),
                 "branch_flags": branch_flags(cs.branch), "f_min": _f(cs.f_min), "tau_min": _f(cs.tau_min),
                 "f_min_fixed_roll": _f(cs.f_min_fixed_roll), "tau_min_fixed_roll": _f(cs.tau_min_fixed_roll),
                 "iterations": int(cs.iterations), "iterations_refined": int(cs.iterations_refined),
                 "residual": _f(cs.residual), "wrench_des": flu(w[:3]) + flu(w[3:6]),
                 # MAVLink 2 extensions: a vehicle that predates them sends 0 for each
                 "s2_withheld": _f(cs.s2_withheld), "s2_joint_load": _f(cs.s2_joint_load),
                 "sing_offset": _f(cs.sing_offset), "sing_rotor": int(cs.sing_rotor)}
        return rotors, alloc

    def _joints(self) -> dict | None:
        js = self.last.get("DRAGON_JOINT_STATUS")
        if js is None:
            return None
        n = int(js.n_joints)
        pose = js.pose
        if isinstance(pose, (bytes, bytearray)):
            pose = bytes(pose).split(b"\0", 1)[0].decode("ascii", "replace")
        return {"pose": str(pose), "names": joint_names(n), "q": _fl(js.q[:n]), "q_target": _fl(js.q_target[:n]),
                "torque": _fl(js.torque[:n]), "torque_static": _fl(js.torque_static[:n]),
                # a MAVLink 2 extension: a vehicle that predates it sends 0 (every servo holds)
                "torque_off": servo_torque_off(int(getattr(js, "torque_off", 0)))}

    def _loop(self) -> dict | None:
        ls = self.last.get("DRAGON_LOOP_STATUS")
        if ls is None:
            return None
        return {"rate_hz": _f(ls.rate_hz), "ticks": int(ls.ticks), "long_loops": int(ls.long_loops),
                "overruns": int(ls.overruns), "tick_us_p50": _f(ls.tick_us_p50), "tick_us_p99": _f(ls.tick_us_p99),
                "tick_us_max": _f(ls.tick_us_max), "ticks_total": int(ls.ticks_total),
                "overruns_total": int(ls.overruns_total)}

    def _manipulation(self) -> dict | None:
        """DRAGON_MANIPULATION_STATUS in ENU; `model_force` (eq 177, what the allocation compensates) sits beside
        the observer's estimate in `wrench_estimate` when the vehicle sends one."""
        ms = self.last.get("DRAGON_MANIPULATION_STATUS")
        if ms is None:
            return None
        phases = ("idle", "approach", "contact", "move", "reset", "done")
        goal = list(getattr(ms, "goal", [math.nan, math.nan]))
        return {"phase": phases[ms.phase] if ms.phase < len(phases) else str(ms.phase),
                "object_position": enu(ms.object_position), "object_yaw": _f(heading_enu(ms.object_yaw)),
                "ee_target": enu(ms.ee_target), "ee_position": enu(getattr(ms, "ee_position", [math.nan] * 3)),
                "model_force": enu(getattr(ms, "model_force", [math.nan] * 3)), "e_r": _f(getattr(ms, "e_r", None)),
                "e_psi": _f(getattr(ms, "e_psi", None)), "goal": [_f(goal[1]), _f(goal[0])],
                "goal_yaw": _f(heading_enu(getattr(ms, "goal_yaw", math.nan))),
                "qp_us_p50": _f(getattr(ms, "qp_us_p50", None)), "qp_us_p99": _f(getattr(ms, "qp_us_p99", None)),
                "qp_failures": int(getattr(ms, "qp_failures", 0)), "contact_lost": int(getattr(ms, "contact_lost", 0)),
                "object_feedback": bool(getattr(ms, "object_feedback", 1))}
    def _grasp(self) -> dict | None:
        gs = self.last.get("DRAGON_GRASP_STATUS")
        if gs is None:
            return None
        names = ("idle", "approach", "contact", "hold", "release")
        js = self.last.get("DRAGON_JOINT_STATUS")
        nj = int(js.n_joints) if js is not None else 8        # the joint count, else every slot
        return {"phase": names[gs.phase] if gs.phase < len(names) else str(gs.phase),
                "contact": bool(getattr(gs, "contact", 0)), "contact_force": _f(gs.contact_force),
                "object_mass": _f(gs.object_mass),
                "internal_force_norm": [_f(v) for v in gs.internal_force_norm],
                "tau_planned": [_f(v) for v in getattr(gs, "joint_torque_planned", ())][:nj],
                "tau_joint_only": [_f(v) for v in getattr(gs, "joint_torque_joint_only", ())][:nj],
                "tau_measured": [_f(v) for v in getattr(gs, "joint_torque_measured", ())][:nj]}

    def _wrench(self) -> dict | None:
        we = self.last.get("DRAGON_WRENCH_ESTIMATE")
        if we is None:
            return None
        return {"force": enu(we.force), "torque": flu(we.torque), "object_mass": _f(we.object_mass)}
