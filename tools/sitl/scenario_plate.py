"""Plate manipulation SITL scenarios (paper sec. 5.3, Table 3): `plate-side`, `plate-bottom`, and each with the
object-pose feedback off (`-prev`, MANIP_OBJ_FB 0: Table 3's "previous planning", Zhao et al. 2020).

World (sim_bridge/scenes.py `plate`): the 1 kg, 0.8 m hatch plate on its frame, the frame sunk PLATE_Z0 into the
floor so the plate lies flush with it (a manhole cover, sec. 5.3) and slides from the frame onto the floor with the
same friction (3.5 N). The robot takes off from the origin in the `normal` pose; its tail ball points along -y, so
the plate lies on that side and is moved along n_1 = -y. The paper's goals are given in its own frame (x across,
y along the travel; the plate starts at [x_des, 0]): side r = [0.07, 1.15] m, bottom [-0.04, 0.6] m, psi = 0. Here
the goal is the plate's start moved by the paper's travel along n_1, at the start's yaw (0).

plate-bottom flies the `hatch` scene instead (sec. 5.3.2, Fig. 19: "the robot was under the plate"): the same plate
resting at its two edges along the travel on two raised black frames (0.05 m rails on end posts), open underneath,
its bottom face at SceneOptions.hatch_height (1.2 m: the paper gives no height; ours lets the hovering quad pass
under the rails) and centred at PLATE_XY. The end effector presses the bottom face MANIP_EDGE_MRG (0.05 m) inside
the leading edge with f_eta = 5 N (MANIP_F_ETA), lifting that end MANIP_LIFT off the rails, and pulls the plate
("pull the bottom surface", sec. 5.3.2; flightstack/manipulation/approach.py says why the leading edge); the body
is planned MANIP_CEIL_GAP under the bottom face, clear of the rails. The plate's sideways motion (n_2) is not
controlled (Appendix E); the rails carry it only while it stays within their width (frame_rail_width) of its start.

Steps: take off, settle, a stop command while not manipulating must be DENIED; the manipulation status is asked at
10 Hz; MAV_CMD_DRAGON_MANIPULATE with the goal; wait until the sequence is done (phase 5) or aborted; hover
HOLD_AFTER_S; land. Figures (from DRAGON_MANIPULATION_STATUS: the object's mocap pose, the measured end effector):
plate_final_yaw_err_rad, plate_final_pos_err_m (along n_1), plate_final_lateral_err_m (along n_2, not controlled:
Appendix E), ee_height_dev_m (largest |z_ee - z_ee at contact| while moving), contact_lost_count, qp_us_p50/p99,
qp_failures, plate_max_yaw_err_rad, manipulation_time_s and plate_trajectory ([t, x, y, psi, z_ee, phase, x_ee,
y_ee] at 2 Hz). Criteria: the sequence done, final |psi - psi_des| <= 0.03 rad (feedback on only; Table 3), the plate at
its goal along n_1 within 0.05 m, no contact lost.
"""
from __future__ import annotations

import math

from flightstack.link.encode import heading_ned
from params.mavlink import dragon as mavlink

from .scenario_core import SETTLE_S, Criterion, Scenario, ScenarioContext, ScenarioFailed, _land, _ready_and_takeoff

PLATE_XY = (0.0, -0.75)       # m, plate centre at start (its +y edge 0.35 m from the hovering tail ball)
PLATE_Z0 = -0.05              # m, frame base: frame top (0.05 m rails) flush with the floor
# plate-bottom flies the `hatch` scene (paper 5.3.2, Fig. 19: the robot under the plate, which rests at two edges
# on raised black frames; its height is the scene's assumption, sim_bridge/scenes.py SceneOptions.hatch_height)
SCENE = {"side": "plate", "bottom": "hatch"}
TRAVEL = {"side": 1.15, "bottom": 0.6}           # paper 5.3.1 / 5.3.2, along n_1
PAPER_X = {"side": 0.07, "bottom": -0.04}        # the paper's goal x (= the plate's initial x there)
F_ETA = {"side": 0.0, "bottom": 5.0}             # N (paper 5.3.1: 0; 5.3.2: half the plate weight)
YAW_LIMIT = 0.03              # rad: Table 3 / the bound on the final yaw error
POS_LIMIT = 0.05              # m: the plate at its goal along n_1
STATUS_HZ = 10.0
HOLD_AFTER_S = 2.0
PHASE_DONE, PHASE_IDLE, PHASE_MOVE = 5, 0, 3


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class StatusLog:
    """Every DRAGON_MANIPULATION_STATUS the driver receives, in ENU (the message is NED)."""

    def __init__(self, ctx: ScenarioContext) -> None:
        self.ctx = ctx
        self.rows: list[dict] = []
        ctx.gcs.observers.append(self._on_message)

    def _on_message(self, msg) -> None:
        if msg.get_type() != "DRAGON_MANIPULATION_STATUS":
            return
        n, e, _d = msg.object_position
        self.rows.append({"t": self.ctx.now, "phase": int(msg.phase), "x": float(e), "y": float(n),
                          "psi": _wrap(math.pi / 2 - float(msg.object_yaw)), "ee_z": -float(msg.ee_position[2]),
                          "ee_x": float(msg.ee_position[1]), "ee_y": float(msg.ee_position[0]),
                          "e_r": float(msg.e_r), "e_psi": float(msg.e_psi), "qp_p50": float(msg.qp_us_p50),
                          "qp_p99": float(msg.qp_us_p99), "qp_failures": int(msg.qp_failures),
                          "contact_lost": int(msg.contact_lost),
                          "model_force": [float(msg.model_force[1]), float(msg.model_force[0]),
                                          -float(msg.model_force[2])]})

    @property
    def last(self) -> dict | None:
        return self.rows[-1] if self.rows else None


def plate(style: str, feedback: bool):
    def run(ctx: ScenarioContext, opt: dict):
        yield from _ready_and_takeoff(ctx, opt["altitude"])
        yield from ctx.wait(SETTLE_S)
        # a stop while nothing is manipulated is refused and changes nothing
        yield from ctx.command("manipulate stop (idle)", mavlink.MAV_CMD_DRAGON_MANIPULATE, 0,
                               expect=mavlink.MAV_RESULT_DENIED)
        log = StatusLog(ctx)
        yield from ctx.command("status 10 Hz", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                               mavlink.MAVLINK_MSG_ID_DRAGON_MANIPULATION_STATUS, 1e6 / STATUS_HZ)
        yield from ctx.wait_until(lambda: log.last is not None, 5.0, "the manipulation status")
        x0, y0, psi0 = log.last["x"], log.last["y"], log.last["psi"]
        goal = (x0, y0 - TRAVEL[style])            # n_1 = -y (see the module docstring)
        psi_des = psi0
        ctx.figures.update(goal_enu_m=[round(goal[0], 4), round(goal[1], 4)], goal_yaw_rad=round(psi_des, 4),
                           paper_goal_m=[PAPER_X[style], TRAVEL[style]], object_feedback=feedback,
                           plate_start_enu_m=[round(x0, 4), round(y0, 4)], f_eta_n=F_ETA[style])
        t0 = ctx.now
        ctx.phase("manipulate")
        yield from ctx.command(f"manipulate {style}", mavlink.MAV_CMD_DRAGON_MANIPULATE, 1, goal[1], goal[0],
                               heading_ned(psi_des), 0 if style == "side" else 1)
        yield from ctx.wait(0.5)
        yield from ctx.wait_until(lambda: log.last["phase"] in (PHASE_DONE, PHASE_IDLE), opt["duration"],
                                  "the manipulation to end", disarm_ends=True)
        ctx.phase(None)
        ctx.figures["manipulation_time_s"] = round(ctx.now - t0, 2)
        aborted = log.last["phase"] == PHASE_IDLE
        yield from ctx.wait(HOLD_AFTER_S)
        ctx.figures.update(figures(log.rows, goal, psi_des, t0))
        ctx.figures["manipulation_done"] = not aborted
        yield from _land(ctx)
        if aborted:
            raise ScenarioFailed("the manipulation was aborted (see the events)")
    return run


def figures(rows: list[dict], goal, psi_des: float, t0: float) -> dict:
    if not rows:
        return {}
    end = rows[-1]
    n1 = (0.0, -1.0)
    dx, dy = goal[0] - end["x"], goal[1] - end["y"]
    move = [r for r in rows if r["phase"] == PHASE_MOVE]
    z_ref = move[0]["ee_z"] if move else None
    traj, next_t = [], -1.0
    for r in rows:
        if r["t"] >= t0 and r["t"] >= next_t:
            next_t = r["t"] + 0.5
            traj.append([round(r["t"] - t0, 2), round(r["x"], 4), round(r["y"], 4), round(r["psi"], 4),
                         round(r["ee_z"], 4), r["phase"], round(r["ee_x"], 4), round(r["ee_y"], 4)])
    return {"plate_final_yaw_err_rad": round(abs(_wrap(end["psi"] - psi_des)), 4),
            "plate_final_pos_err_m": round(abs(dx * n1[0] + dy * n1[1]), 4),
            "plate_final_lateral_err_m": round(abs(dx * n1[1] - dy * n1[0]), 4),
            "plate_max_yaw_err_rad": round(max(abs(_wrap(r["psi"] - psi_des)) for r in rows if r["t"] >= t0), 4),
            "ee_height_dev_m": round(max(abs(r["ee_z"] - z_ref) for r in move), 4) if move else None,
            "contact_lost_count": end["contact_lost"], "qp_us_p50": round(end["qp_p50"], 1),
            "qp_us_p99": round(end["qp_p99"], 1), "qp_failures": end["qp_failures"],
            "model_force_move_n": [round(v, 3) for v in move[len(move) // 2]["model_force"]] if move else None,
            "plate_trajectory": {"columns": ["t_s", "x_m", "y_m", "psi_rad", "ee_z_m", "phase", "ee_x_m", "ee_y_m"], "rows": traj,
                                 "source": "DRAGON_MANIPULATION_STATUS (object mocap pose, measured end effector), "
                                           "ENU"}}


def plate_criteria(feedback: bool):
    def crit(ctx: ScenarioContext) -> list[Criterion]:
        f = ctx.figures
        out = [Criterion("manipulation_done", 1.0 if f.get("manipulation_done") else 0.0, 1.0,
                         bool(f.get("manipulation_done")))]
        pos = f.get("plate_final_pos_err_m")
        out.append(Criterion("plate_final_pos_err_m", pos, POS_LIMIT, pos is not None and pos <= POS_LIMIT))
        lost = f.get("contact_lost_count")
        out.append(Criterion("contact_lost_count", lost, 0, lost == 0))
        if feedback:
            yaw = f.get("plate_final_yaw_err_rad")
            out.append(Criterion("plate_final_yaw_err_rad", yaw, YAW_LIMIT, yaw is not None and yaw <= YAW_LIMIT))
        return out
    return crit


def _scenario(style: str, feedback: bool) -> Scenario:
    name = f"plate-{style}" + ("" if feedback else "-prev")
    obj = f"{PLATE_XY[0]:g},{PLATE_XY[1]:g},{PLATE_Z0 if style == 'side' else 0.0:g}"
    sets = (f"MANIP_F_ETA={F_ETA[style]:g}", f"MANIP_OBJ_FB={1 if feedback else 0}")
    note = (f"paper 5.3.{1 if style == 'side' else 2}: move the hatch plate from the {style} by "
            f"{TRAVEL[style]:g} m along n_1 at constant yaw (f_eta {F_ETA[style]:g} N), object-pose feedback "
            f"{'on (Appendix E)' if feedback else 'off (previous planning, Table 3)'}; duration = the time limit "
            f"of the manipulation")
    return Scenario(name, plate(style, feedback), 150.0, ("manipulate",), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0), note,
                    bridge_args=("--scene", SCENE[style], "--object-pos", obj), sets=sets,
                    fault_criteria=plate_criteria(feedback))


PLATE_SCENARIOS = [_scenario(s, fb) for s in ("side", "bottom") for fb in (True, False)]
