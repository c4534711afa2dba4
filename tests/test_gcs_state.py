"""The ground station's picture of the vehicle (tools/gcs/state.py): the vehicle's own encoders turn a known
VehicleTelemetry (ENU/FLU) into NED/FRD messages; the state must give back the same ENU/FLU values. Plus link
statistics from sequence numbers, chunked STATUSTEXT, pre-arm problems and allocation branches."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.link import VehicleTelemetry, encode as e
from flightstack.link.dialect import PacketEncoder, mavlink as d, parse_datagram
from tools.gcs.client import LinkStats, TextAssembler
from tools.gcs.state import VehicleState, branch_mode, joint_names


def wire(enc: PacketEncoder, msg):
    (out,) = parse_datagram(enc.pack(msg))
    return out


def feed_all(state: VehicleState, tel: VehicleTelemetry) -> None:
    enc = PacketEncoder(1, 1)
    state.feed(wire(enc, e.encode_heartbeat(enc.mav, tel, 43)))
    for encoder in e.TELEMETRY_ENCODERS.values():
        state.feed(wire(enc, encoder(enc.mav, tel)))


def axis_quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (math.cos(angle / 2), *(math.sin(angle / 2) * axis))


def test_snapshot_gives_back_the_vehicles_enu_values():
    q = axis_quat([0.2, -0.3, 1.0], 0.7)
    tel = VehicleTelemetry(
        time_boot_s=12.5, custom_mode=3, mode_name="HOVER", armed=True, system_status=4, landed_state=2,
        prearm_ok=True, cog_position_enu=(1.0, 2.0, 3.0), velocity_enu=(0.1, -0.2, 0.3), attitude_q=q,
        body_rates_flu=(0.01, 0.02, -0.03), cog_target_enu=(1.1, 2.2, 3.3), yaw_target=0.4,
        pos_error_enu=(-0.1, -0.2, -0.3), att_error_flu=(0.01, -0.02, 0.03), wrench_des=(1, 2, 70, 0.1, 0.2, 0.3),
        alloc_branch=d.DRAGON_ALLOC_BRANCH_TWO_STAGE | d.DRAGON_ALLOC_BRANCH_SINGULARITY, alloc_iterations=4,
        f_min=12.5, tau_min=3.25, f_min_fixed_roll=10.0, tau_min_fixed_roll=2.0, rotor_thrust=(18, 19, 20, 21),
        s2_withheld=0.75, s2_joint_load=0.125, sing_offset=-0.5, sing_rotor=1,
        gimbal_phi=(0.1, -0.1, 0.2, -0.2), gimbal_theta=(0.01, 0.02, 0.03, 0.04), pose_name="normal",
        joint_q=(0, 1.57, 0, 1.57, 0, 1.57), joint_q_target=(0, 1.5, 0, 1.5, 0, 1.5),
        joint_torque=(0.5, -0.5, 0.25, 0, 0, 0), joint_torque_static=(0.4, -0.4, 0.2, 0, 0, 0),
        loop_rate_hz=100, loop_ticks=100, loop_overruns=2, tick_us_p50=800, tick_us_p99=2000, ticks_total=1250,
        ext_force_enu=(0.5, -1.0, -9.0), ext_torque_flu=(0.1, 0.2, 0.3), object_mass_est=0.9)
    state = VehicleState()
    feed_all(state, tel)
    s = state.snapshot()
    assert (s["mode"], s["armed"], s["system_status"], s["landed_state"]) == ("HOVER", True, "ACTIVE", "IN_AIR")
    assert s["vehicle_time_s"] == pytest.approx(12.5)
    approx = lambda v: pytest.approx(v, abs=1e-5)  # float32 on the wire
    assert s["cog"]["position"] == approx([1, 2, 3]) and s["cog"]["velocity"] == approx([0.1, -0.2, 0.3])
    assert s["cog"]["target"] == approx([1.1, 2.2, 3.3]) and s["cog"]["error"] == approx([-0.1, -0.2, -0.3])
    assert s["attitude"]["q"] == approx(list(q))
    assert s["attitude"]["rates"] == approx([0.01, 0.02, -0.03])
    assert s["attitude"]["yaw_target"] == approx(0.4)
    assert s["attitude"]["error"] == approx([0.01, -0.02, 0.03])
    w, x, y, z = q   # independent check of the yaw: heading of the body x axis in ENU
    assert s["attitude"]["rpy"][2] == approx(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    assert s["rotors"] == {"thrust": approx([18, 19, 20, 21]), "phi": approx([0.1, -0.1, 0.2, -0.2]),
                           "theta": approx([0.01, 0.02, 0.03, 0.04])}
    a = s["allocation"]
    assert a["branch"] == "singularity_avoidance" and a["branch_flags"] == ["two_stage", "singularity_avoidance"]
    assert (a["f_min"], a["tau_min"], a["f_min_fixed_roll"], a["tau_min_fixed_roll"]) == (12.5, 3.25, 10.0, 2.0)
    assert a["wrench_des"] == approx([1, 2, 70, 0.1, 0.2, 0.3]) and a["iterations"] == 4
    assert (a["s2_withheld"], a["s2_joint_load"], a["sing_offset"], a["sing_rotor"]) == (0.75, 0.125, -0.5, 1)
    j = s["joints"]
    assert j["pose"] == "normal" and j["names"] == ["q1_pitch", "q1_yaw", "q2_pitch", "q2_yaw", "q3_pitch", "q3_yaw"]
    assert j["q"] == approx([0, 1.57, 0, 1.57, 0, 1.57]) and j["torque_static"] == approx([0.4, -0.4, 0.2, 0, 0, 0])
    assert j["torque_off"] == []
    assert s["loop"]["overruns"] == 2 and s["loop"]["ticks_total"] == 1250 and s["loop"]["tick_us_p99"] == 2000
    assert s["wrench_estimate"]["force"] == approx([0.5, -1.0, -9.0])
    assert s["wrench_estimate"]["torque"] == approx([0.1, 0.2, 0.3])
    assert s["prearm"] == {"ok": True, "problems": []}
    assert s["health"]["sensors"]["imu"] == "ok"


@pytest.mark.parametrize("bits, limp", [(0, []), (1, ["joints"]), (2, ["gimbals"]), (3, ["joints", "gimbals"])])
def test_the_joints_say_which_servos_have_their_torque_off(bits, limp):
    """DRAGON_JOINT_STATUS.torque_off (a MAVLink 2 extension) names the limp servos; 0 is truncated off the wire,
    as an older vehicle's packet without the field, and reads as every servo holding."""
    state = VehicleState()
    enc = PacketEncoder(1, 1)
    msg = e.encode_joint_status(enc.mav, VehicleTelemetry(joint_q=(0.0,) * 6, servo_torque_off=bits))
    state.feed(wire(enc, msg))
    assert state.snapshot()["joints"]["torque_off"] == limp


unit_quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=60, deadline=None)
@given(unit_quats, st.floats(-math.pi, math.pi))
def test_attitude_and_yaw_target_round_trip(q, yaw):
    q = np.asarray(q) / np.linalg.norm(q)
    state = VehicleState()
    feed_all(state, VehicleTelemetry(attitude_q=q, yaw_target=yaw))
    got = np.asarray(state.snapshot()["attitude"]["q"])
    assert abs(float(np.dot(got, q))) == pytest.approx(1.0, abs=1e-5)      # same rotation (q and -q)
    dyaw = (state.snapshot()["attitude"]["yaw_target"] - yaw + math.pi) % (2 * math.pi) - math.pi
    assert abs(dyaw) < 1e-5


def test_prearm_problems_follow_texts_and_the_health_bit():
    state = VehicleState()
    enc = PacketEncoder(1, 1)
    bad = VehicleTelemetry(prearm_ok=False, prearm_reasons=["mocap unhealthy"])
    state.feed(wire(enc, e.encode_sys_status(enc.mav, bad)))
    assert state.snapshot()["prearm"] == {"ok": False, "problems": []}
    state.feed(wire(enc, enc.mav.statustext_encode(4, b"PreArm: mocap unhealthy", 0, 0)))
    state.feed(wire(enc, enc.mav.statustext_encode(4, b"PreArm: battery low", 0, 0)))
    assert state.snapshot()["prearm"] == {"ok": False, "problems": ["battery low", "mocap unhealthy"]}
    # a fresh RUN_PREARM_CHECKS answer restarts the list
    state.feed(wire(enc, enc.mav.command_ack_encode(d.MAV_CMD_RUN_PREARM_CHECKS, 0, 0, 0, 255, 190)))
    state.feed(wire(enc, enc.mav.statustext_encode(4, b"PreArm: battery low", 0, 0)))
    assert state.snapshot()["prearm"]["problems"] == ["battery low"]
    state.feed(wire(enc, e.encode_sys_status(enc.mav, VehicleTelemetry(prearm_ok=True))))
    assert state.snapshot()["prearm"] == {"ok": True, "problems": []}
    texts = state.snapshot()["status_texts"]
    assert [(t["severity"], t["text"]) for t in texts][:1] == [("WARNING", "PreArm: mocap unhealthy")]


def test_chunked_statustext_is_joined_once_complete():
    asm = TextAssembler()
    enc = PacketEncoder(1, 1)
    text = "Param rejected: POS_KP_X = 400 is out of range [0, 50] 1/s^2 and then some more"
    chunks = [text[i:i + 50] for i in range(0, len(text), 50)]
    msgs = [wire(enc, enc.mav.statustext_encode(4, c.encode(), 7, k)) for k, c in enumerate(chunks)]
    assert asm.join(msgs[0]) is None
    assert asm.join(msgs[1]) == text
    single = wire(enc, enc.mav.statustext_encode(6, b"Armed", 0, 0))
    assert asm.join(single) == "Armed"


def test_link_stats_count_sequence_gaps_across_the_wrap():
    enc = PacketEncoder(1, 1)
    stats = LinkStats(clock=lambda: 100.0)
    msgs = [parse_datagram(enc.pack(enc.mav.heartbeat_encode(43, 0, 1, 0, 3)))[0] for _ in range(300)]
    kept = [m for i, m in enumerate(msgs) if i not in (10, 11, 255, 256)]   # 4 lost, two of them at the wrap
    for m in kept:
        stats.feed(m)
    s = stats.summary()
    assert (s["received"], s["lost"]) == (296, 4)
    assert s["loss_pct"] == pytest.approx(100 * 4 / 300, abs=1e-3)


def test_branch_names_and_joint_names():
    assert branch_mode(d.DRAGON_ALLOC_BRANCH_TWO_STAGE) == "normal"
    assert branch_mode(d.DRAGON_ALLOC_BRANCH_TWO_STAGE | d.DRAGON_ALLOC_BRANCH_SR_INVERSE) == "sr_inverse"
    assert branch_mode(d.DRAGON_ALLOC_BRANCH_SR_INVERSE | d.DRAGON_ALLOC_BRANCH_SINGULARITY) == \
        "singularity_avoidance"
    assert joint_names(4) == ["q1_pitch", "q1_yaw", "q2_pitch", "q2_yaw"]


def test_manipulation_status_round_trips_in_enu():
    """DRAGON_MANIPULATION_STATUS (issue 14): the vehicle's ENU values come back from the NED message, the
    modelled contact force of eq 177 beside the observer's estimate."""
    tel = VehicleTelemetry(manip_phase=3, manip_object_position_enu=(0.1, -0.9, 0.025), manip_object_yaw=0.05,
                           manip_ee_target_enu=(0.0, -0.55, 0.04), manip_model_force_enu=(0.2, 3.49, -5.0),
                           manip_e_r=0.8, manip_e_psi=-0.05, manip_goal_enu=(0.0, -1.9), manip_goal_yaw=0.0,
                           manip_qp_us_p50=2100.0, manip_qp_us_p99=9000.0, manip_qp_failures=2,
                           manip_contact_lost=1, manip_object_feedback=0, manip_ee_position_enu=(0.01, -0.5, 0.05),
                           ext_force_enu=(0.1, 3.0, -4.0))
    state = VehicleState()
    feed_all(state, tel)
    mp = state.snapshot()["manipulation"]
    assert mp["phase"] == "move" and mp["contact_lost"] == 1 and mp["qp_failures"] == 2
    assert mp["object_feedback"] is False
    assert mp["object_position"] == pytest.approx([0.1, -0.9, 0.025], abs=1e-6)
    assert mp["object_yaw"] == pytest.approx(0.05, abs=1e-6) and mp["goal_yaw"] == pytest.approx(0.0, abs=1e-6)
    assert mp["goal"] == pytest.approx([0.0, -1.9], abs=1e-6)
    assert mp["model_force"] == pytest.approx([0.2, 3.49, -5.0], abs=1e-5)
    assert mp["ee_position"] == pytest.approx([0.01, -0.5, 0.05], abs=1e-6)
    assert mp["e_r"] == pytest.approx(0.8) and mp["qp_us_p99"] == pytest.approx(9000.0)
    assert state.snapshot()["wrench_estimate"]["force"] == pytest.approx([0.1, 3.0, -4.0], abs=1e-5)
