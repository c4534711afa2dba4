"""The grasp SITL scenarios (paper sec. 5.4.2): `grasp-box` (0.32 kg, 0.2 m) and `grasp-cylinder` (1.0 kg,
0.125 m diameter) handed over in the air by the simulator's hand, and `grasp-slip` (the box pulled out of the grasp).

Steps: take off in the normal form high above the object's height, transform to `grasp_open`, fly over the object
and descend so that it lies between the two end effectors where the closing first and last yaw joints will meet
it (the robot's yaw turned so the contact line is along world x, the box's face normal); the hand is told to let go
once both end effectors press the object (bridge event release_on_grip, a person handing it over); DRAGON grasp;
the vehicle closes, detects the contact on the inner yaw servo's torque, estimates the mass (Alg. 2) and holds;
transport (ascend, descend, move horizontally, turn the body) measured as "transport"; release; land.
`grasp-slip`: the same up to the hold, then the bridge pulls the box down and out (pull_object); the vehicle must
report the lost contact, reopen and keep flying, and the scenario lands.

Figures (from DRAGON_GRASP_STATUS at 10 Hz and the STATUSTEXTs): object_mass_est_kg, object_mass_true_kg,
mass_est_time_s (contact to Alg. 2's final maximum), recovery_time_s (from the hand's release, in the bridge's closing
summary, until the true {CoG} attitude error stays under 0.05 rad; recovery_from_contact_s the same from the
contact detection; hand_release_after_contact_s), object_dropped (the vehicle lost contact, or the object's motion-capture position left the grasp by more
than DROP_DIST_M), contact_force_n, joint_torque_planned_joint_only_nm / _assisted_nm (yaw joints, as sec. 5.4.2
quotes them), joint_torque_measured_nm (mean |servo torque| of the yaw joints during the transport), and the RMS
errors of the transport phase.
"""
from __future__ import annotations

import json
import math
import re

import numpy as np

from flightstack.model.robot_model import RobotModel
from flightstack.runtime import sync as S
from params.mavlink import dragon as mavlink

from .scenario_core import (
    SCENARIO_POSES,
    SCENARIOS,
    Criterion,
    Scenario,
    ScenarioContext,
    ScenarioFailed,
    _land,
    _ready_and_takeoff,
)

# the objects of sec. 5.4.2 (sim_bridge/scenes.py builds them with these figures); contact = surfaces this far apart
OBJECTS = {"box": {"mass_kg": 0.32, "width_m": 0.2}, "cylinder": {"mass_kg": 1.0, "width_m": 0.125}}
OBJECT_POSITION = (1.0, 0.0, 1.0)   # ENU, the held object's centre (sim_bridge/scenes.py's default)
APPROACH_HEIGHT_M = 0.5             # above the grasp height while flying over the object
FRICTION = 1.0                      # the scene's object friction (sim_bridge/scenes.py)
# a person's precision grip keeps its grip force 10-40 % above the slip force (Johansson and Westling 1984, Exp.
# Brain Res. 56: 550-564): the hand lets go once the robot's grip has the upper end of that margin
HAND_SAFETY_MARGIN = 1.4
ATT_RECOVERED_RAD = 0.05            # recovery: the true attitude error back under this (issue 13)
ATT_TRACE_S = 1.6                   # the report's attitude-error trace after the hand's release (s)
DROP_DIST_M = 0.1                   # the object's mocap position this far from where the grasp held it: dropped
MASS_TOL = 0.05
RECOVERY_MAX_S = 1.0
STATUS_HZ = 10.0


def grasp_geometry_for(desc, width: float):
    """(q at contact, EE midpoint in the level {CoG} frame at yaw 0, angle of the contact line in that frame): the
    first and last yaw joints closed symmetrically from `grasp_open` until the end-effector surfaces are `width`
    apart (bisection on the monotone gap)."""
    e0, e1 = desc.end_effectors[0], desc.end_effectors[-1]
    model = RobotModel(desc)
    q_open = np.asarray(desc.pose("grasp_open").q, dtype=float)
    zeros = np.zeros(desc.n_links)
    closing = [1, desc.n_joints - 1]
    target = width + e0.radius + e1.radius

    def at(a):
        q = q_open.copy()
        q[closing] = a
        model.update(q, zeros, zeros)
        p0, p1 = model.point_cog(e0.link, e0.position), model.point_cog(e1.link, e1.position)
        return q, p0, p1

    lo, hi = float(q_open[1]), float(desc.joints[0].yaw_limit[1])
    if np.linalg.norm(np.subtract(*at(lo)[1:])) < target:
        raise ScenarioFailed(f"the open form's end effectors are closer than the object ({width} m)")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        _, p0, p1 = at(mid)
        lo, hi = (mid, hi) if np.linalg.norm(p0 - p1) > target else (lo, mid)
    q, p0, p1 = at(lo)
    d = p0 - p1
    return q, 0.5 * (p0 + p1), math.atan2(d[1], d[0])


def _rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class GraspWatch:
    """DRAGON_GRASP_STATUS records (t, message) and the per-marker truth attitude error, for the figures."""

    def __init__(self, ctx: ScenarioContext):
        self.ctx = ctx
        self.status: list = []
        self.att: list[tuple[float, float]] = []     # (marker time, max true attitude error of its window)
        ctx.gcs.observers.append(self._on_message)

    def _on_message(self, msg) -> None:
        if msg.get_type() == "DRAGON_GRASP_STATUS":
            self.status.append((self.ctx.now, msg))

    def observe(self) -> None:
        d = self.ctx.marker.data
        if d[S.W_GT_TICKS] > 0:
            self.att.append((self.ctx.marker.t, float(d[S.W_GT_EATT_MAX])))

    @property
    def last(self):
        return self.status[-1][1] if self.status else None


def _wait(ctx, watch: GraspWatch, seconds: float):
    for _ in ctx.wait(seconds):
        watch.observe()
        yield


def _wait_until(ctx, watch: GraspWatch, predicate, timeout: float, what: str):
    # every wait of a grasp is in flight: a vehicle that disarmed (a failsafe landed it) ends it
    for _ in ctx.wait_until(predicate, timeout, what, disarm_ends=True):
        watch.observe()
        yield


def _hold(ctx, watch, p, yaw: float, what: str):
    """Reposition to ENU p with yaw (rad, ENU heading) and wait until the estimated CoG is within 3 cm of it."""
    x, y, z = (float(v) for v in p)
    heading_ned = math.pi / 2 - yaw
    pending = ctx.gcs.command_int(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_LOCAL_NED, -1, 0, 0,
                                  heading_ned, int(round(y * 1e4)), int(round(x * 1e4)), -z)
    yield from _wait_until(ctx, watch, lambda: pending.result is not None, 2.0, f"the ACK of {what}")
    if pending.result != mavlink.MAV_RESULT_ACCEPTED:
        raise ScenarioFailed(f"{what} was refused ({pending.result})")

    def there():
        c = ctx.marker.data[S.W_COG:S.W_COG + 3]
        return math.dist(c, (x, y, z)) < 0.03
    yield from _wait_until(ctx, watch, there, 30.0, what)
    yield from _wait(ctx, watch, 1.0)


def _text_time(ctx, pattern: str, since: float):
    for t, _sev, text in ctx.gcs.view.texts:
        if t >= since - 1e-9 and re.search(pattern, text):
            return t, text
    return None


def grasp_flight(ctx: ScenarioContext, opt: dict, obj: str, slip: bool = False):
    desc = opt["desc"]
    spec = OBJECTS[obj]
    watch = GraspWatch(ctx)
    fig = ctx.figures
    fig.update(object=obj, object_mass_true_kg=spec["mass_kg"], object_width_m=spec["width_m"],
               method=opt.get("method", "proposed"), slip_scenario=slip)
    q_c, mid, angle = grasp_geometry_for(desc, spec["width_m"])
    yaw = -angle                                   # the contact line along world x
    R = _rot_z(yaw)
    p_obj = np.array(OBJECT_POSITION)
    cog_grasp = p_obj - R @ mid
    above = cog_grasp + np.array([0.0, 0.0, APPROACH_HEIGHT_M])
    fig["grasp_q_expected_rad"] = [round(float(v), 3) for v in q_c]
    # wait for the first marker to know where the CoG rests, then take off high enough to fly over the object
    yield from ctx.wait_until(lambda: ctx.marker is not None, 5.0, "the first marker")
    z_home = ctx.marker.data[S.W_COG + 2]
    yield from _ready_and_takeoff(ctx, float(above[2] - z_home))
    for msg_id in (mavlink.MAVLINK_MSG_ID_DRAGON_GRASP_STATUS, mavlink.MAVLINK_MSG_ID_DRAGON_WRENCH_ESTIMATE):
        yield from ctx.command("status rate", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / STATUS_HZ)
    yield from _wait(ctx, watch, 3.0)
    yield from ctx.transform("grasp_open")
    yield from _wait_until(ctx, watch, lambda: ctx.mode == "HOVER", 60.0, "the transformation to 'grasp_open'")
    home_xy = ctx.marker.data[S.W_COG:S.W_COG + 2]
    yield from _hold(ctx, watch, (home_xy[0], home_xy[1], above[2]), yaw, "turning to the approach yaw")
    yield from _hold(ctx, watch, above, yaw, "flying over the object")
    yield from _hold(ctx, watch, cog_grasp, yaw, "descending around the object")
    # wrong state first: a release with nothing held is refused and changes nothing
    yield from ctx.command("release (nothing held)", mavlink.MAV_CMD_DRAGON_RELEASE, expect=mavlink.MAV_RESULT_DENIED)
    t_cmd = ctx.now
    ctx.phase("grasp")
    yield from ctx.command("grasp", mavlink.MAV_CMD_DRAGON_GRASP, 0)
    yield from _wait_until(ctx, watch, lambda: _text_time(ctx, r"^Grasp: (contact|no contact)", t_cmd) is not None,
                           60.0, "the contact")
    t_contact, text = _text_time(ctx, r"^Grasp: (contact|no contact)", t_cmd)
    if "no contact" in text:
        raise ScenarioFailed(f"no contact: {text}")
    fig["contact_time_s"] = round(t_contact - t_cmd, 2)
    yield from _wait_until(ctx, watch, lambda: _text_time(ctx, r"^Grasp: (object mass|contact lost)", t_contact),
                           10.0, "Alg. 2's mass estimate")
    t_mass, text = _text_time(ctx, r"^Grasp: (object mass|contact lost)", t_contact)
    if "contact lost" in text:
        raise ScenarioFailed(f"the object was lost during the mass estimation: {text}")
    m = re.search(r"object mass ([0-9.]+) kg \(Alg\. 2, ([0-9.]+) s", text)
    fig["object_mass_est_kg"] = float(m.group(1)) if m else None
    fig["mass_est_time_s"] = float(m.group(2)) if m else None
    yield from _wait(ctx, watch, 2.0)
    st = watch.last
    yaw_j = list(range(1, desc.n_joints, 2))
    fig["contact_force_n"] = round(float(st.contact_force), 3)
    fig["joint_torque_planned_joint_only_nm"] = [round(abs(float(st.joint_torque_joint_only[j])), 3) for j in yaw_j]
    fig["joint_torque_planned_assisted_nm"] = [round(abs(float(st.joint_torque_planned[j])), 3) for j in yaw_j]
    fig["joint_q_at_grasp_rad"] = [round(float(v), 3) for v in ctx.q_measured(desc.n_joints)]
    grip = _object_offset(ctx, st)
    ctx.phase(None)
    # recovery: from the contact until the true attitude error stays under the bound (an upper bound of the time
    # from the hand's release, which follows the contact; the release time itself is the bridge's, known only once
    # it has ended: _criteria measures from it then)
    fig["recovery_from_contact_s"] = fig["recovery_time_s"] = _recovery(watch.att, t_contact)
    fig["max_att_err_after_contact_rad"] = round(max((e for t, e in watch.att if t >= t_contact), default=0.0), 4)
    ctx.grasp_attitude = (t_contact, list(watch.att))    # up to here: the transport turns the body on purpose
    if slip:
        yield from _slip(ctx, watch, fig, grip)
        return
    ctx.phase("transport")
    t_tr = ctx.now
    p = cog_grasp
    for dp, dyaw, what in (((0, 0, 0.3), 0.0, "ascending"), ((0, 0, 0), 0.0, "descending"),
                           ((0.4, 0.3, 0), 0.0, "moving horizontally"), ((0, 0, 0), 0.0, "moving back"),
                           ((0, 0, 0), 0.5, "turning the body"), ((0, 0, 0), 0.0, "turning back")):
        yield from _hold(ctx, watch, p + np.array(dp, dtype=float), yaw + dyaw, what)
    ctx.phase(None)
    tau = [[abs(float(s.joint_torque_measured[j])) for j in yaw_j] for t, s in watch.status if t >= t_tr]
    fig["joint_torque_measured_nm"] = [round(float(v), 3) for v in np.mean(tau, axis=0)] if tau else None
    st = watch.last
    offset = _object_offset(ctx, st)
    dropped = not bool(st.contact) or grip is None or offset is None or math.dist(grip, offset) > DROP_DIST_M
    fig["object_dropped"] = dropped
    fig["object_offset_change_m"] = round(math.dist(grip, offset), 4) if grip is not None and offset is not None \
        else None
    t_rel = ctx.now
    yield from ctx.command("release", mavlink.MAV_CMD_DRAGON_RELEASE)
    yield from _wait_until(ctx, watch, lambda: ctx.mode == "HOVER", 30.0, "the form to reopen")
    fig["release_time_s"] = round(ctx.now - t_rel, 2)
    yield from _wait(ctx, watch, 2.0)
    yield from _land(ctx)


def _recovery(att, t0: float) -> float:
    """Seconds from t0 until the true attitude error (per sync window) stays under ATT_RECOVERED_RAD."""
    late = [t for t, e in att if t >= t0 and e >= ATT_RECOVERED_RAD]
    return round(max(late) - t0, 2) if late else 0.0


def hand_release_time(bridge_log: str):
    """The simulation time at which the hand let go of the object, from the bridge's closing JSON summary (its
    applied events), or None."""
    for line in reversed(bridge_log.splitlines()):
        if line.startswith("{"):
            try:
                summary = json.loads(line)
            except ValueError:
                continue
            for ev in summary.get("events", []):
                if ev.get("name") == "release_object":
                    return float(ev["time"])
            return None
    return None


def _object_offset(ctx, st):
    """The object's motion-capture position relative to the estimated CoG (world ENU), or None untracked."""
    if st is None:
        return None
    n, e, d = (float(v) for v in st.object_position)
    if not all(math.isfinite(v) for v in (n, e, d)):
        return None
    c = ctx.marker.data[S.W_COG:S.W_COG + 3]
    return [e - c[0], n - c[1], -d - c[2]]


def _slip(ctx, watch, fig, grip):
    """grasp-slip: the bridge pulls the object (scheduled at SLIP_T); the vehicle must report the lost contact, drop
    the payload and the internal wrench at once, reopen and go on hovering."""
    yield from _wait_until(ctx, watch, lambda: ctx.now >= SLIP_T - 1e-9, 120.0, "the pull on the object")
    ctx.phase("slip")
    t_pull = SLIP_T
    yield from _wait_until(ctx, watch, lambda: _text_time(ctx, r"^Grasp: contact lost", t_pull) is not None, 5.0,
                           "the lost contact to be reported")
    t_lost, _ = _text_time(ctx, r"^Grasp: contact lost", t_pull)
    fig["slip_detect_s"] = round(t_lost - t_pull, 3)
    yield from _wait_until(ctx, watch, lambda: ctx.mode == "HOVER", 30.0, "the form to reopen after the slip")
    yield from _wait(ctx, watch, 3.0)
    st = watch.last
    fig["slip_internal_force_after_n"] = round(max(float(v) for v in st.internal_force_norm), 4)
    fig["slip_mass_in_model_after_kg"] = round(float(st.object_mass), 4)
    fig["slip_kept_flying"] = ctx.armed and ctx.mode == "HOVER" and not ctx.crashed
    ctx.phase(None)
    yield from _land(ctx)


SLIP_T = 36.0        # s of simulation: the box is held by then (contact ~27 s, Alg. 2 done ~28 s; SITL seed 0)


def _criteria(ctx: ScenarioContext) -> list[Criterion]:
    f = ctx.figures
    out = []
    if f.get("slip_scenario"):         # grasp-slip judges item 5 only (the grasp itself is grasp-box's)
        ok = bool(f.get("slip_kept_flying")) and f.get("slip_internal_force_after_n", 1.0) == 0.0 and \
            f.get("slip_mass_in_model_after_kg", 1.0) == 0.0 and f.get("slip_detect_s") is not None
        return [Criterion("slip_handled", 1.0 if ok else 0.0, 1.0, ok)]
    grasp_att = getattr(ctx, "grasp_attitude", None)
    t_hand = hand_release_time(ctx.bridge_log)
    if grasp_att is not None and t_hand is not None:    # the recovery: from the hand's release
        t_contact, att = grasp_att
        f["hand_release_after_contact_s"] = round(t_hand - t_contact, 3)
        f["recovery_time_s"] = _recovery(att, t_hand)
        # the true attitude error per sync window from the hand's release (what the recovery is read from)
        f["att_err_after_hand_release"] = [[round(t - t_hand, 2), round(e, 4)] for t, e in att
                                           if 0.0 <= t - t_hand <= ATT_TRACE_S]
    m, mt = f.get("object_mass_est_kg"), f.get("object_mass_true_kg")
    err = abs(m - mt) / mt if m is not None and mt else None
    out.append(Criterion("object_mass_rel_err", err, MASS_TOL, err is not None and err <= MASS_TOL))
    r = f.get("recovery_time_s")
    out.append(Criterion("recovery_time_s", r, RECOVERY_MAX_S, r is not None and r < RECOVERY_MAX_S))
    d = f.get("object_dropped")
    out.append(Criterion("object_dropped", None if d is None else float(d), 0.0, d is False))
    jo, pa = f.get("joint_torque_planned_joint_only_nm"), f.get("joint_torque_planned_assisted_nm")
    if f.get("method") != "joint-only" and jo and pa:
        worst = max(a - b for a, b in zip(pa, jo))
        out.append(Criterion("planned_assisted_minus_joint_only_nm", round(worst, 4), 0.0, worst < 0.0))
    return out


def grasp_box(ctx, opt):
    return (yield from grasp_flight(ctx, opt, "box"))


def grasp_cylinder(ctx, opt):
    return (yield from grasp_flight(ctx, opt, "cylinder"))


def grasp_slip(ctx, opt):
    return (yield from grasp_flight(ctx, opt, "box", slip=True))


def _bridge_args(obj: str, extra=()) -> tuple[str, ...]:
    spec = OBJECTS[obj]
    # a hand lets go once the robot's grip carries the weight by friction with the margin a person keeps over the
    # slip force (each end effector pressing with HAND_SAFETY_MARGIN x half the weight / friction). Without a margin
    # (1.0) the 0.32 kg box was let go 0.24 s before the robot's contact detection and slid ~4 cm at up to 0.22
    # m/s, and stopping it loaded the robot with 3.9 N for its 3.1 N weight (SITL seed 2, issue 13)
    grip = HAND_SAFETY_MARGIN * spec["mass_kg"] * 9.80665 / (2.0 * FRICTION)
    # --json: the bridge's summary (with the time the hand let go) ends its log, kept with --keep-logs
    return ("--json", "--object-pos", ",".join(f"{v:g}" for v in OBJECT_POSITION),
            "--event", f"0:release_on_grip:{grip:.3f}") + tuple(extra)


_NOTE = ("paper 5.4.2: the object handed over in the air (the hand lets go once each end effector presses it with "
         f"{HAND_SAFETY_MARGIN:g} x half its weight / friction), grasped with vectored thrust (Table 2's W1 = 4E, W2 = E), mass estimated by "
         "Alg. 2, transported, released; the transport's RMS errors are reported, not judged; criteria: mass within "
         "5 %, recovery < 1 s, never dropped, planned thrust-assisted joint torques below the joint-only ones")
SCENARIOS_GRASP = {
    "grasp-box": Scenario("grasp-box", grasp_box, 120.0, ("transport",), (0.07, 0.05, 0.03), (0.04, 0.03, 0.04),
                          _NOTE + " (box 0.32 kg, 0.2 m)", bridge_args=_bridge_args("box"),
                          fault_criteria=_criteria, scene="box"),
    "grasp-cylinder": Scenario("grasp-cylinder", grasp_cylinder, 120.0, ("transport",), (0.07, 0.05, 0.03),
                               (0.04, 0.03, 0.04), _NOTE + " (cylinder 1.0 kg, 0.125 m)",
                               bridge_args=_bridge_args("cylinder"), fault_criteria=_criteria, scene="cylinder"),
    "grasp-slip": Scenario("grasp-slip", grasp_slip, 120.0, ("slip",), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0),
                           "the box grasped as in grasp-box, then pulled down and out of the grasp by the simulator "
                           f"(pull_object at {SLIP_T:g} s): the vehicle must report the lost contact, remove the "
                           "internal wrench and the payload at once, reopen and keep flying",
                           bridge_args=_bridge_args("box", ("--event", f"{SLIP_T:g}:pull_object:0:0:-60:0.5")),
                           fault_criteria=_criteria, scene="box"),
}


SCENARIOS.update(SCENARIOS_GRASP)
SCENARIO_POSES.update({name: ("normal", "grasp_open") for name in SCENARIOS_GRASP})

__all__ = ["SCENARIOS_GRASP", "grasp_geometry_for", "OBJECTS"]
