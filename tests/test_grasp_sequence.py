"""The grasp sequence of runtime/grasp_sequence.py driven tick by tick through the commander (perfect servos: the
measured joints are last tick's command), with the contact torque, the slip and the observer's estimate injected."""
import math

import numpy as np
import pytest

from flightstack.control.controller import Controller
from flightstack.grasp.payload import GRASPED_OBJECT
from flightstack.grasp.statics import grasp_geometry, internal_wrench_constraint, plan_internal_wrench
from flightstack.link.api import MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED
from flightstack.link.modes import FlightMode
from flightstack.link.telemetry import VehicleTelemetry
from flightstack.parameters import ParameterRegistry
from flightstack.runtime.commander import Commander, TickInputs
from flightstack.runtime.grasp_sequence import (
    PHASE_APPROACH,
    PHASE_CONTACT,
    PHASE_HOLD,
    PHASE_IDLE,
    PHASE_RELEASE,
    GraspSequence,
    closing_and_sensing_joints,
)
from params.robot_description import load_description

DT = 0.01
G = 9.80665


class StubObserver:
    """Stands in for eq 104: the estimate is what the test sets; records the model re-basings."""

    def __init__(self):
        self.w_hat = np.zeros(6)
        self.rebased = []

    def update(self, dt, mass, inertia, v, omega, R, wrench):
        return self.w_hat.copy()

    def model_changed(self, mass, inertia):
        self.rebased.append(float(mass))


class Rig:
    def __init__(self, sets=()):
        self.desc = load_description(None)
        self.reg = ParameterRegistry()
        for k, v in sets:
            self.reg.set(k, v)
        self.ctl = Controller(self.desc, self.reg)
        self.texts = []
        say = lambda sev, text: self.texts.append(text)
        self.cmd = Commander(self.desc, self.reg, statustext=say)
        self.seq = GraspSequence(self.desc, self.reg, self.ctl, say)
        self.cmd.grasp_sequence = self.seq
        self.obs = self.seq.observer = StubObserver()
        self.now = 0.0
        self.torque = np.zeros(self.desc.n_joints)
        self.q_offset = np.zeros(self.desc.n_joints)
        self.q_fixed = None                          # the joints stopped by the object (measured angles)
        self.mass0 = None
        self.tick()                                  # joints initialised at the normal pose
        self.mass0 = self.ctl.model.mass

    def hover(self):
        c = self.cmd
        c.arm(True)
        c.mode, c.airborne = FlightMode.HOVER, True

    def tick(self):
        self.now += DT
        q = (self.cmd.q_cmd.copy() if self.q_fixed is None else self.q_fixed.copy()) + self.q_offset
        inp = TickInputs(now=self.now, dt=DT, cog_position=np.array([0.0, 0.0, 1.0]), estimator_initialized=True,
                         imu_healthy=True, mocap_healthy=True, last_mocap_t=self.now, q_meas=q, servo_t=self.now,
                         servo_torque=self.torque.copy(), imu_t=self.now)
        self.ctl.update_model(q, np.zeros(4), np.zeros(4), self.cmd.body_rpy)
        self.cmd.update(inp)
        self.seq.step(self.cmd, self.ctl.model, inp)
        return inp

    def observe(self):
        out = type("Out", (), {"thrust": np.full(4, 19.0)})()
        cog = type("Cog", (), {"velocity": np.zeros(3), "omega": np.zeros(3), "R": np.eye(3)})()
        self.seq.observe(self.ctl.model, cog, out, DT)

    def run_until(self, predicate, seconds, observe=False):
        for _ in range(int(round(seconds / DT))):
            if predicate():
                return True
            self.tick()
            if observe:
                self.observe()
        return predicate()

    def to_contact(self):
        self.hover()
        assert self.cmd.grasp(0.0).result == MAV_RESULT_ACCEPTED
        assert self.run_until(lambda: self.seq.step_name == "close", 10.0)
        self.run_until(lambda: False, 1.0)
        self.torque[3] = 2.0                               # q2_yaw: the servo feels the object
        self.q_fixed = self.cmd.q_cmd.copy()               # the object stops the joints here
        self.tick()
        assert self.seq.step_name == "contact"


def test_closing_and_sensing_joints_of_every_robot():
    assert closing_and_sensing_joints(load_description(None)) == ([1, 5], [3])
    for name in ("hex", "tri"):
        d = load_description(f"params/robots/dragon_{name}.yaml")
        closing, sensing = closing_and_sensing_joints(d)
        yaw = list(range(1, d.n_joints, 2))
        assert closing == [yaw[0], yaw[-1]] and sensing == (yaw[1:-1] or closing)


def test_commands_in_the_wrong_state_are_refused_and_change_nothing():
    rig = Rig()
    q0 = rig.cmd.q_cmd.copy()
    r = rig.cmd.grasp(0.0)
    assert r.result == MAV_RESULT_DENIED and "only while hovering" in r.text
    r = rig.cmd.release()
    assert r.result == MAV_RESULT_DENIED and r.text == "Release: no object held"
    rig.hover()
    assert rig.cmd.grasp(-1.0).result == MAV_RESULT_DENIED
    assert rig.cmd.mode == FlightMode.HOVER and not rig.seq.active and np.array_equal(rig.cmd.q_cmd, q0)
    assert rig.cmd.grasp(0.0).result == MAV_RESULT_ACCEPTED and rig.cmd.mode == FlightMode.GRASP
    r = rig.cmd.grasp(0.0)
    assert r.result == MAV_RESULT_DENIED and "already grasping" in r.text
    for call in (lambda: rig.cmd.land(), lambda: rig.cmd.transform("normal", 0.0)):
        r = call()
        assert r.result == MAV_RESULT_DENIED
    assert rig.cmd.mode == FlightMode.GRASP


def test_open_close_contact_plan_mass_hold_release():
    rig = Rig(sets=(("GRASP_TQ_TRACK_T", 0.0),))      # the bare hold offsets (the torque tracking: its own test)
    rig.hover()
    assert rig.cmd.grasp(0.0).result == MAV_RESULT_ACCEPTED
    assert rig.seq.phase == PHASE_APPROACH
    open_q = np.asarray(rig.desc.pose("grasp_open").q)
    rig.obs.w_hat[2] = 0.4                        # the observer's standing offset of the free robot (model error)
    assert rig.run_until(lambda: rig.seq.step_name == "close", 10.0, observe=True)
    assert np.allclose(rig.cmd.q_cmd, open_q)
    # closing: only the first and last yaw joints move, at GRASP_CLOSE_RATE
    q_a = rig.cmd.q_cmd.copy()
    rig.run_until(lambda: False, 1.0)
    dq = rig.cmd.q_cmd - q_a
    assert dq[[1, 5]] == pytest.approx([0.1, 0.1], abs=2e-3) and np.allclose(dq[[0, 2, 3, 4]], 0.0)
    assert not rig.ctl.f_in.any()
    # contact on q2_yaw's servo torque: joints held, the internal wrench of eq 93 in this tick's allocation input
    rig.torque[3] = -1.9
    rig.obs.w_hat[2] = 0.4 - 0.1 * G              # the hand let go at first touch: part of the weight seen already
    rig.q_fixed = rig.cmd.q_cmd.copy()            # the object stops the joints here
    rig.tick()
    assert rig.seq.step_name == "contact" and rig.seq.phase == PHASE_CONTACT and rig.seq.contact
    # the yaw servos held at the contact angles plus the planned torques over their stiffness; pitch unchanged
    kp, lim = rig.desc.joint_servo.kp, rig.reg.get("GRASP_SERVO_FRAC") * rig.desc.joint_servo.max_torque
    tau = rig.seq.tau_planned[[1, 3, 5]]
    # eq 102's bound: the whole plan scaled so that its largest joint torque (q2 here) is the servo's bound
    assert np.abs(tau).max() == pytest.approx(lim, rel=1e-9)
    hi = np.array([rig.desc.joints[j // 2].yaw_limit[1] for j in (1, 3, 5)])
    # never beyond the joint limit (q2_yaw holds pi/2 of the open form, 0.01 rad inside its 1.58 limit)
    assert np.allclose(rig.cmd.q_cmd[[1, 3, 5]], np.minimum(rig.q_fixed[[1, 3, 5]] + tau / kp, hi))
    assert rig.cmd.q_cmd[3] == pytest.approx(hi[1])
    assert np.allclose(rig.cmd.q_cmd[[0, 2, 4]], rig.q_fixed[[0, 2, 4]])
    q_held = rig.cmd.q_cmd.copy()
    plan = plan_internal_wrench(grasp_geometry(rig.ctl.model), rig.reg.get("GRASP_FC_REF"),
                                rig.reg.get("GRASP_W1"), rig.reg.get("GRASP_W2"))
    k = lim / np.abs(plan.tau_planned[[1, 3, 5]]).max()
    assert k < 1.0 and rig.seq.f_c_plan == pytest.approx(k * rig.reg.get("GRASP_FC_REF"), rel=1e-9)
    assert np.allclose(rig.seq.tau_planned, k * plan.tau_planned, atol=1e-9)
    assert np.allclose(rig.seq.tau_joint_only, k * plan.tau_joint_only, atol=1e-9)
    assert np.allclose(rig.ctl.f_in, k * plan.f_in_link, atol=1e-9) and np.abs(plan.F_in).max() > 0.1
    F_root = np.einsum("nij,nj->ni", rig.ctl.model.link_R_root, rig.ctl.f_in).reshape(-1)
    assert np.abs(internal_wrench_constraint(rig.ctl.model.rotor_p_root - rig.ctl.model.cog_root) @ F_root).max() \
        < 1e-9                                    # eqs 70-71: no net wrench
    assert np.all(np.abs(rig.seq.tau_planned[[1, 3, 5]]) < np.abs(rig.seq.tau_joint_only[[1, 3, 5]]))
    # Alg. 2: the hand lets go, the observer sees the object's weight below its offset; every new maximum goes
    # into the model as the payload (eq 49), until t_max
    m_obj = 0.32
    t0 = rig.now
    for _ in range(150):
        seen = m_obj * (1.0 - math.exp(-(rig.now - t0) / 0.2))
        rig.obs.w_hat[2] = 0.4 - (seen - rig.seq.object_mass) * G
        rig.tick()
        rig.observe()
        assert np.array_equal(rig.cmd.q_cmd, q_held)
    assert rig.seq.step_name == "hold" and rig.seq.phase == PHASE_HOLD
    assert rig.seq.object_mass == pytest.approx(m_obj * (1 - math.exp(-1.0 / 0.2)), rel=0.02)
    assert rig.ctl.model.mass == pytest.approx(rig.mass0 + rig.seq.object_mass)
    assert any(p.name == GRASPED_OBJECT for p in rig.ctl.model.desc.payloads)
    assert rig.obs.rebased and rig.obs.rebased[-1] == pytest.approx(rig.ctl.model.mass)
    assert any(t.startswith("Grasp: object mass") for t in rig.texts)
    tel = VehicleTelemetry()
    rig.seq.fill_telemetry(tel)
    assert tel.grasp_phase == PHASE_HOLD and tel.grasp_contact and tel.grasp_object_mass == rig.seq.object_mass
    assert tel.grasp_contact_force == pytest.approx(10.0 * k) and max(tel.grasp_internal_force_norm) > 0.1
    # transport: the hold target moves in GRASP
    assert rig.cmd.hold(0.3, 0.0, 1.2, None).result == MAV_RESULT_ACCEPTED
    # release: no internal wrench, no payload, the form reopens, back to HOVER
    assert rig.cmd.release().result == MAV_RESULT_ACCEPTED
    assert not rig.ctl.f_in.any() and rig.ctl.model.mass == pytest.approx(rig.mass0)
    rig.q_fixed = None
    assert rig.seq.phase == PHASE_RELEASE
    assert rig.cmd.release().result == MAV_RESULT_DENIED
    assert rig.run_until(lambda: rig.cmd.mode == FlightMode.HOVER, 10.0)
    assert np.allclose(rig.cmd.q_cmd, open_q) and rig.seq.phase == PHASE_IDLE


def test_slip_removes_the_internal_wrench_in_the_same_tick_and_keeps_flying():
    rig = Rig()
    rig.to_contact()
    rig.obs.w_hat[2] = -0.3 * G
    rig.tick()
    rig.observe()
    assert rig.ctl.f_in.any() and rig.seq.object_mass > 0
    n_texts = len(rig.texts)
    rig.q_fixed = None                          # nothing holds the end effectors apart: they close in
    rig.q_offset[[1, 5]] = 0.05
    rig.tick()                                  # the tick that sees it: the allocation gets no internal wrench
    assert not rig.ctl.f_in.any()
    assert rig.ctl.model.mass == pytest.approx(rig.mass0) and not rig.seq.contact
    assert any(t.startswith("Grasp: contact lost") for t in rig.texts[n_texts:])
    assert rig.seq.step_name == "reopen" and rig.cmd.armed
    rig.q_offset[:] = 0.0
    assert rig.run_until(lambda: rig.cmd.mode == FlightMode.HOVER, 10.0)


def test_out_of_reach_times_out_and_reopens():
    rig = Rig([("GRASP_TIMEOUT", 3.0)])
    rig.hover()
    assert rig.cmd.grasp(0.0).result == MAV_RESULT_ACCEPTED
    assert rig.run_until(lambda: any(t.startswith("Grasp: no contact") for t in rig.texts), 15.0)
    assert "out of reach" in rig.texts[-1] and rig.seq.step_name == "reopen"
    assert rig.run_until(lambda: rig.cmd.mode == FlightMode.HOVER, 10.0)
    assert np.allclose(rig.cmd.q_cmd, rig.desc.pose("grasp_open").q) and not rig.ctl.f_in.any()


def test_joint_only_applies_no_internal_wrench_but_reports_the_plan():
    rig = Rig([("GRASP_METHOD", 1)])
    rig.to_contact()
    rig.tick()
    assert not rig.ctl.f_in.any() and np.abs(rig.seq.tau_joint_only).max() > 1.0
    assert np.abs(rig.seq.tau_planned - rig.seq.tau_joint_only).max() > 0.01   # the plan still computed


def test_disarm_ends_the_grasp():
    rig = Rig()
    rig.to_contact()
    rig.obs.w_hat[2] = -0.3 * G
    rig.tick()
    rig.observe()
    assert rig.cmd.disarm(True).result == MAV_RESULT_ACCEPTED
    rig.tick()
    assert not rig.seq.active and not rig.ctl.f_in.any() and rig.ctl.model.mass == pytest.approx(rig.mass0)


def test_contact_force_ramp_scales_the_plan_linearly():
    rig = Rig([("GRASP_FC_RAMP", 1.0)])
    rig.to_contact()
    assert not rig.ctl.f_in.any()                 # the contact tick: f_c^ref x 0
    rig.run_until(lambda: False, 0.5)
    half, f_half = rig.ctl.f_in.copy(), rig.seq.f_c_plan
    rig.run_until(lambda: False, 0.6)
    full, f_full = rig.ctl.f_in.copy(), rig.seq.f_c_plan
    # halfway f_c^ref / 2; at the end f_c^ref, scaled down to the joint torque bound (eq 102)
    assert f_half == pytest.approx(5.0, rel=0.03) and f_half < f_full <= 10.0
    assert np.abs(full).max() > 0.1 and np.allclose(half, f_half / f_full * full, rtol=0.03, atol=1e-3)


def test_hold_tracks_the_planned_torques_through_a_compliant_chain():
    """Once the grasp squeezes, the contacts and links give and the joints close further: a position servo held at
    the contact angle plus tau / kp then presses with only part of tau. Here the chain gives 1/(1.5 kp) rad per
    Nm, so the bare offsets would give 60 % of the plan; the tracking (GRASP_TQ_TRACK_T) brings every joint that
    is not at its limit to its planned torque, and the one at its limit (q2_yaw, pi/2 in the open form) is held at
    the limit without wind-up. This chain is soft, 4 cm of give at the end effectors: the slip detection's gap is
    widened to match.
    """
    rig = Rig(sets=(("GRASP_SLIP_GAP", 0.1),))
    rig.to_contact()
    kp, yaw = rig.desc.joint_servo.kp, [1, 3, 5]
    k_chain = 1.5 * kp
    hi = rig.desc.joints[1].yaw_limit[1]

    def servo_step():
        tau = kp * (rig.cmd.q_cmd - rig.q_fixed) / (1.0 + kp / k_chain)    # the servo spring against the chain
        rig.q_offset[yaw] = tau[yaw] / k_chain
        rig.torque[yaw] = tau[yaw]
        rig.tick()
    servo_step()
    bare = rig.torque.copy()
    for _ in range(300):
        servo_step()
    planned = rig.seq.tau_planned
    assert bare[1] == pytest.approx(0.6 * planned[1], rel=0.05)          # what the bare offsets gave
    for j in (1, 5):
        assert rig.torque[j] == pytest.approx(planned[j], rel=1e-3)
    assert rig.cmd.q_cmd[3] == pytest.approx(hi) and rig.torque[3] < planned[3]
    # the stuck-servo failsafe compares q_cmd with q_meas: the tracking keeps them within the torque bound's offset
    lim = rig.reg.get("GRASP_SERVO_FRAC") * rig.desc.joint_servo.max_torque
    q_meas = rig.q_fixed + rig.q_offset
    assert np.abs(rig.cmd.q_cmd - q_meas).max() <= 2 * lim / kp
    # switched off: the hold angles stop moving
    rig.reg.set("GRASP_TQ_TRACK_T", 0.0)
    q_before = rig.cmd.q_cmd.copy()
    rig.torque[yaw] = 0.0
    rig.tick()
    assert np.allclose(rig.cmd.q_cmd, q_before)


@pytest.mark.parametrize("rebase", [1, 0])
def test_alg2_updates_hand_the_torque_observer_the_share_the_model_still_lacks(rebase):
    """Each Alg. 2 update (once the updates span a quarter of 1 / K_w) tells the controller the object's CoG-free
    reference, the torque observer's estimate at the contact and the unmodelled share of the object, read from the
    update rate over that span through the wrench observer's first-order lag: for an estimate rising as m_obj (1 - exp(-K_w t)) (eq 104's response to
    a step) the share is (m_obj - m) / m. GRASP_OBS_REBASE=0: never."""
    rig = Rig(sets=(("GRASP_OBS_REBASE", rebase),))
    calls = []
    rig.ctl.model_mass_moved = lambda cog_free, learned, frac: calls.append((cog_free.copy(), learned.copy(), frac,
                                                                             rig.seq.mass_estimate))
    rig.ctl.torque_observer.tau_hat[:] = [0.1, -0.2, 0.0]
    rig.to_contact()
    cog_contact = rig.ctl.model.cog_root.copy()
    kw, m_obj, t0 = rig.reg.get("OBS_KW_F"), 1.0, rig.now
    masses = []
    for _ in range(60):
        seen = m_obj * (1.0 - math.exp(-kw * (rig.now - t0)))
        rig.obs.w_hat[2] = -(seen - rig.seq.object_mass) * G
        rig.tick()
        rig.observe()
        masses.append(rig.seq.object_mass)
    if not rebase:
        assert not calls
        return
    span = int(round(0.25 / kw / DT))                      # the rate is read over a quarter of 1 / K_w
    assert len(calls) == len(set(masses) - {0.0}) - span and len(calls) > 20   # every update from then on
    for cog_free, learned, frac, m in calls:
        assert np.array_equal(cog_free, cog_contact) and np.allclose(learned, [0.1, -0.2, 0.0])
    for _, _, frac, m in calls[5:40]:                       # the rise (its first updates: the discrete rate's lag)
        assert frac == pytest.approx((m_obj - m) / m, rel=0.15, abs=0.02)
