"""Failsafe detectors (thresholds, debouncing, hysteresis, latching), the degraded-module allocation against
plain least-squares oracles, the module-loss hover analysis against a closed-form square, and the commander's
reactions (actions by parameter, STATUSTEXT, system_status, health bits, pre-arm texts) on a kinematic plant."""
import math

import numpy as np
import pytest

from flightstack.control.degraded import capped_allocation, identify_thrust_loss, module_loss_hover
from flightstack.link.api import MAV_RESULT_ACCEPTED
from flightstack.link.modes import FlightMode
from flightstack.link.telemetry import MAV_STATE_CRITICAL, VehicleTelemetry
from flightstack.model import kinematics as kin
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from flightstack.runtime.commander import Commander, TickInputs
from flightstack.runtime.failsafe import (
    ACT_DISARM,
    ACT_FORCE_LAND,
    ACT_LAND,
    MAV_STATE_EMERGENCY,
    Debounce,
    Failsafes,
    Threshold,
)
from params.frames import rot_from_rpy
from params.robot_description import load_description

DT = 0.01


# ---------------------------------------------------------------------------------------------- primitives
def test_debounce_needs_the_condition_for_on_s_and_its_absence_for_off_s():
    d = Debounce(0.3, 0.5)
    t = 0.0
    assert not d.update(True, t)
    t = 0.29
    assert not d.update(True, t)
    assert d.update(True, 0.30)
    # a short dropout of the condition does not clear it (hysteresis in time)
    assert d.update(False, 0.4) and d.update(False, 0.89)
    assert d.update(True, 0.9)               # back: the clearing timer restarts
    assert d.update(False, 1.0) and not d.update(False, 1.5)
    # an interrupted onset restarts the timer
    assert not d.update(True, 2.0) and not d.update(False, 2.2) and not d.update(True, 2.25)
    assert not d.update(True, 2.5) and d.update(True, 2.55)


def test_threshold_trips_below_the_bound_after_the_hold_and_clears_only_past_the_hysteresis():
    th = Threshold(20.0, 1.0, hysteresis=0.5)
    assert not th.update(19.9, 0.0) and not th.update(19.9, 0.99)
    assert th.update(19.9, 1.0)
    assert th.update(20.3, 2.0) and th.update(20.3, 3.5)      # above the bound, inside the hysteresis band
    assert th.update(20.6, 4.0) and not th.update(20.6, 5.0)  # past bound + hysteresis for the hold: clears
    assert not th.update(math.nan, 6.0)                       # a missing reading changes nothing


def test_latched_threshold_never_clears():
    th = Threshold(20.0, 0.5, latch=True)
    th.update(19.0, 0.0)
    assert th.update(19.0, 0.5)
    assert th.update(25.0, 1.0) and th.update(25.0, 10.0)


# ---------------------------------------------------------------------------------------------- degraded modules
@pytest.fixture(scope="module")
def model():
    desc = load_description()
    m = RobotModel(desc)
    m.update(np.array(desc.pose("normal").q), np.zeros(desc.n_links), np.zeros(desc.n_links))
    return m


def _Qt(m):
    Qt = np.zeros((6, 3 * m.n))
    kin.vectored_force_matrix(m.R_des, m.link_R_root, m.rotor_p_root, m.cog_root, Qt)
    return Qt


def test_identify_thrust_loss_finds_the_module_and_its_deficit(model):
    from flightstack.control.degraded import acceleration_weights
    W = acceleration_weights(model.mass, model.inertia)
    rng = np.random.default_rng(1)
    for k in range(model.n):
        dw = model.Q[:, k] * 7.5 + rng.normal(0.0, 0.05, 6)
        kk, d, explained = identify_thrust_loss(model.Q, dw, W)
        assert kk == k and d == pytest.approx(7.5, abs=0.3) and explained > 0.95
    # more thrust than commanded at one module (the ground pushing up there) is no loss: its torque looks like a
    # deficit at the opposite module, but there is no vertical deficit
    for k in range(model.n):
        assert identify_thrust_loss(model.Q, -model.Q[:, k] * 5.0, W) == (-1, 0.0, 0.0)
    assert identify_thrust_loss(model.Q, np.zeros(6), W) == (-1, 0.0, 0.0)


def test_capped_allocation_without_bounds_is_the_min_norm_solution(model):
    Qt = _Qt(model)
    w = np.array([0.5, -0.3, model.mass * 9.80665, 0.1, -0.2, 0.05])
    n = model.n
    lam, phi, theta = np.zeros(n), np.zeros(n), np.zeros(n)
    assert capped_allocation(Qt, w, np.full(n, 1e9), lam, phi, theta)
    F = np.linalg.lstsq(Qt, w, rcond=None)[0]          # minimum-norm least squares (oracle)
    assert lam == pytest.approx([np.linalg.norm(F[3 * i:3 * i + 3]) for i in range(n)], rel=1e-9)


def test_capped_allocation_respects_the_bound_and_still_meets_the_wrench(model):
    Qt = _Qt(model)
    n = model.n
    w = np.array([0.0, 0.0, model.mass * 9.80665, 0.0, 0.0, 0.0])
    cap = np.full(n, 1e9)
    cap[1] = 10.0
    lam, phi, theta = np.zeros(n), np.zeros(n), np.zeros(n)
    assert capped_allocation(Qt, w, cap, lam, phi, theta)
    assert lam[1] == pytest.approx(10.0)
    # the wrench of the re-solved forces (eqs 51-53 inverted: f = lam R_x(phi) R_y(theta) e_z) equals w
    F = np.concatenate([lam[i] * (kin.rot_x(phi[i]) @ kin.rot_y(theta[i]))[:, 2] for i in range(n)])
    assert Qt @ F == pytest.approx(w, abs=1e-6)
    # a lost module (bound 0) gets nothing
    cap[1] = 0.0
    assert not capped_allocation(Qt, w, cap, lam, phi, theta) or lam[1] == 0.0
    assert lam[1] == 0.0


def test_module_loss_hover_square_closed_form():
    a, f_max, weight = 0.25, 30.0, 50.0
    p = np.array([[a, 0, 0.03], [0, a, 0.03], [-a, 0, 0.03], [0, -a, 0.03]])
    r = module_loss_hover(p, 0, weight, f_max)
    # remaining (0, a), (-a, 0), (0, -a): no pitch torque -> the rotor at (-a, 0) carries nothing; the other two
    # share equally: at most 2 f_max, the weight split in two halves
    assert r["max_vertical_thrust_n"] == pytest.approx(2 * f_max)
    assert r["hover_max_module_thrust_n"] == pytest.approx(weight / 2)
    assert r["can_hover"]
    assert not module_loss_hover(p, 0, 70.0, f_max)["can_hover"]


def test_module_loss_of_a_robot_left_with_one_module_reports_no_lift_and_no_distribution():
    """Two modules, one lost: the one left cannot hover without a torque about the CoG, so nothing lifts (0 N,
    not -0 N), no weight-carrying distribution exists (None), 'no hover'."""
    p = np.array([[0.2, 0.0, 0.03], [-0.2, 0.0, 0.03]])
    r = module_loss_hover(p, 0, 35.0, 30.0)
    assert r["hover_max_module_thrust_n"] is None and r["verdict"] == "no hover" and not r["can_hover"]
    for key in ("max_vertical_thrust_n", "vectored_lift_inner_n", "vectored_lift_outer_n"):
        assert r[key] == 0.0 and math.copysign(1.0, r[key]) == 1.0, key


def test_module_loss_analysis_of_the_quad():
    """The analysis the failsafe docs quote: in the normal pose no module can be lost (the two neighbours of the
    lost one would need ~37 N each of their 30 N); in the straight line an inner module can."""
    desc = load_description()
    m = RobotModel(desc)
    weight = m.mass * desc.gravity
    for pose, expect in (("normal", [False] * 4), ("straight", [False, True, True, False])):
        m.update(np.array(desc.pose(pose).q), np.zeros(desc.n_links), np.zeros(desc.n_links))
        p = (m.rotor_p_root - m.cog_root) @ m.R_des.T
        got = [module_loss_hover(p, k, weight, desc.rotor.thrust_max)["can_hover"] for k in range(4)]
        assert got == expect, (pose, got)


# ---------------------------------------------------------------------------------------------- the commander
class Plant:
    """A commander with failsafes on a kinematic plant (the CoG goes where the target is)."""

    def __init__(self, **sets):
        self.desc = load_description()
        self.registry = ParameterRegistry()
        for k, v in sets.items():
            self.registry.set(k, v)
        m = RobotModel(self.desc)
        m.update(np.array(self.desc.pose("normal").q), np.zeros(4), np.zeros(4))
        self.fs = Failsafes(self.desc, self.registry, m.mass, m.inertia)
        self.texts = []
        self.c = Commander(self.desc, self.registry, statustext=lambda s, t: self.texts.append((s, t)),
                           failsafes=self.fs)
        self.t, self.pos, self.vel = 0.0, np.array([0.0, 0.0, 0.04]), np.zeros(3)
        self.R = np.eye(3)
        self.omega = np.zeros(3)
        self.q = np.array(self.desc.pose("normal").q)
        self.battery, self.gcs_t, self.imu_ok, self.servo_fault, self.follow = 25.0, None, True, False, True
        self.imu_t = 0.0
        self.thrust_total = 0.0            # the commanded total thrust the vehicle would report (N)

    def inputs(self):
        if self.imu_ok:
            self.imu_t = self.t
        return TickInputs(now=self.t, dt=DT, cog_position=self.pos.copy(), cog_velocity=self.vel.copy(),
                          cog_R=self.R.copy(), estimator_initialized=True, imu_healthy=True, mocap_healthy=True,
                          last_mocap_t=self.t, q_meas=self.q.copy(), servo_t=self.t, servo_fault=self.servo_fault,
                          battery_v=self.battery, cog_omega=self.omega.copy(), imu_t=self.imu_t,
                          servo_torque=np.zeros(self.desc.n_joints), gcs_heartbeat_t=self.gcs_t,
                          thrust_total=self.thrust_total)

    def tick(self, n=1):
        for _ in range(n):
            sp = self.c.update(self.inputs())
            if self.follow and self.c.armed and not sp.on_ground:
                new = np.maximum(sp.targets.position, [-1e9, -1e9, 0.04])
                self.vel = (new - self.pos) / DT
                self.pos = new
            else:
                self.vel = np.zeros(3)
            self.t += DT

    def hover(self):
        self.tick(5)
        assert self.c.arm(False).result == MAV_RESULT_ACCEPTED, self.c.prearm_reasons()
        self.tick()
        assert self.c.takeoff(1.0).result == MAV_RESULT_ACCEPTED
        for _ in range(3000):
            self.tick()
            if self.c.mode == FlightMode.HOVER:
                return
        raise AssertionError("no hover")

    def failsafe_texts(self):
        return [t for _, t in self.texts if t.startswith("Failsafe")]


def test_tilt_beyond_fs_tilt_max_for_fs_loc_t_force_lands_and_reports_emergency():
    p = Plant()
    p.hover()
    p.R = rot_from_rpy(0.9, 0.0, 0.0)          # below FS_TILT_MAX 1.0: nothing
    p.tick(50)
    assert p.c.mode == FlightMode.HOVER and not p.failsafe_texts()
    p.R = rot_from_rpy(1.1, 0.0, 0.0)
    p.tick(9)                                   # FS_LOC_T 0.1 s: not yet
    assert p.c.mode == FlightMode.HOVER
    p.tick(2)
    assert p.c.mode == FlightMode.LAND and p.c.force_landing
    assert "loss of control" in p.failsafe_texts()[0] and "force-landing" in p.failsafe_texts()[0]
    tel = VehicleTelemetry()
    p.c.fill_telemetry(tel)
    p.fs.fill_telemetry(tel)
    assert tel.system_status == MAV_STATE_EMERGENCY
    # still flipped while force-landing for FS_CRASH_T: disarm (never thrust on while flipped)
    p.tick(int(p.registry.get("FS_CRASH_T") / DT) + 2)
    assert p.c.mode == FlightMode.DISARMED
    assert any("crash check" in t for t in p.failsafe_texts())


def test_body_rate_bound_triggers_loss_of_control_with_the_parameter_action():
    p = Plant(FS_LOC_ACT=ACT_LAND)
    p.hover()
    p.omega = np.array([0.0, 0.0, 7.0])
    p.tick(12)
    assert p.c.mode == FlightMode.LAND and not p.c.force_landing


def test_force_landing_has_no_horizontal_position_feedback_and_no_integrators():
    p = Plant()
    p.hover()
    p.R = rot_from_rpy(1.2, 0.0, 0.0)
    p.tick(12)
    p.R = np.eye(3)
    p.pos = p.pos + np.array([5.0, -3.0, 0.0])   # the estimate jumps (runs away)
    sp = p.c.update(p.inputs())
    assert sp.targets.position[:2] == pytest.approx(p.pos[:2])   # nothing pulls the robot back
    assert not sp.integrate


def test_gcs_loss_only_after_a_heartbeat_and_after_the_timeout():
    p = Plant(FS_GCS_ENABLE=1)
    p.hover()
    p.tick(int(6.0 / DT))                 # no GCS heard ever: nothing
    assert p.c.mode == FlightMode.HOVER
    p.gcs_t = p.t
    p.tick(int(p.registry.get("FS_GCS_TIMEOUT") / DT) - 2)
    assert p.c.mode == FlightMode.HOVER
    p.tick(4)
    assert p.c.mode == FlightMode.LAND and "GCS lost" in p.failsafe_texts()[0]
    tel = VehicleTelemetry()
    p.c.fill_telemetry(tel)
    assert tel.system_status == MAV_STATE_CRITICAL


def test_gcs_failsafe_disabled_by_fs_gcs_enable():
    p = Plant(FS_GCS_ENABLE=0)
    p.hover()
    p.gcs_t = p.t
    p.tick(int(7.0 / DT))
    assert p.c.mode == FlightMode.HOVER


def test_battery_low_lands_after_the_timer_and_critical_force_lands_latched():
    p = Plant()
    p.hover()
    p.battery = 20.2                       # below FS_BATT_MIN_V 20.4
    p.tick(int(p.registry.get("FS_BATT_T") / DT) - 5)
    assert p.c.mode == FlightMode.HOVER
    p.tick(10)
    assert p.c.mode == FlightMode.LAND and not p.c.force_landing and "battery low" in p.failsafe_texts()[0]
    tel = VehicleTelemetry()
    p.fs.fill_telemetry(tel)
    assert tel.battery_healthy is False
    p.battery = 25.0                       # latched: a recovered reading does not clear it
    p.tick(200)
    assert "battery low" in p.fs.active
    p2 = Plant()
    p2.hover()
    p2.battery = 19.5
    p2.tick(int(p2.registry.get("FS_BATT_T") / DT) + 5)
    assert p2.c.mode == FlightMode.LAND and p2.c.force_landing


def test_imu_silence_and_servo_fault_are_announced_and_acted_on():
    p = Plant()
    p.hover()
    p.imu_ok = False
    p.tick(int(p.registry.get("FS_IMU_TMO") / DT) + 2)
    assert p.c.mode == FlightMode.LAND and p.c.force_landing and "IMU" in p.failsafe_texts()[0]
    p2 = Plant(FS_SERVO_ACT=ACT_DISARM)
    p2.hover()
    p2.servo_fault = True
    p2.tick(int(p2.registry.get("FS_SERVO_T") / DT) - 5)
    assert p2.c.mode == FlightMode.HOVER
    p2.tick(10)
    assert p2.c.mode == FlightMode.DISARMED and "servo" in p2.failsafe_texts()[0]


def test_stuck_joint_is_a_tracking_error_beyond_fs_servo_err():
    p = Plant()
    p.hover()
    p.q = p.q + np.array([0.25] + [0.0] * (len(p.q) - 1))   # measured joint 1 off its command
    p.tick(int(p.registry.get("FS_SERVO_T") / DT) + 2)
    assert p.c.mode == FlightMode.LAND and "servo of joint 1 stuck" in p.failsafe_texts()[0]


def test_takeoff_without_progress_aborts_after_the_timeout():
    p = Plant()
    p.follow = False                       # the robot does not rise
    p.tick(5)
    assert p.c.arm(False).result == MAV_RESULT_ACCEPTED
    assert p.c.takeoff(1.0).result == MAV_RESULT_ACCEPTED
    p.tick(int(p.registry.get("FS_TKOFF_TMO") / DT) - 5)
    assert p.c.mode == FlightMode.TAKEOFF
    p.tick(10)
    assert p.c.mode in (FlightMode.LAND, FlightMode.DISARMED)
    assert "takeoff without progress" in p.failsafe_texts()[0]
    p.tick(200)                            # still on the floor: touchdown disarms
    assert p.c.mode == FlightMode.DISARMED


def test_takeoff_whose_thrust_command_still_rises_is_progress_until_it_stops_rising():
    """A robot heavier than its model sits on the floor while the climb's integrators raise the thrust: that is
    progress (no abort however long it takes); once the command stops rising (saturated) the timeout runs."""
    p = Plant()
    p.follow = False
    p.tick(5)
    assert p.c.arm(False).result == MAV_RESULT_ACCEPTED
    assert p.c.takeoff(1.0).result == MAV_RESULT_ACCEPTED
    tmo = p.registry.get("FS_TKOFF_TMO")
    weight = p.fs.weight
    p.thrust_total = 0.7 * weight
    for _ in range(int(3 * tmo / DT)):           # rising by 3 % of the weight per second for 3 timeouts
        p.thrust_total += 0.03 * weight * DT
        p.tick()
    assert p.c.mode == FlightMode.TAKEOFF and not p.failsafe_texts()
    # saturated: the command no longer rises; the timeout runs from its last rise of a progress step (2 % of the
    # weight, at most 0.02 / 0.03 s before the stop)
    p.tick(int((tmo - 0.02 / 0.03) / DT) - 5)
    assert p.c.mode == FlightMode.TAKEOFF
    p.tick(int(0.02 / 0.03 / DT) + 10)
    assert p.c.mode in (FlightMode.LAND, FlightMode.DISARMED)
    assert "takeoff without progress" in p.failsafe_texts()[0]


def test_fence_box_breach_acts_and_the_health_bit_says_so():
    p = Plant(FENCE_ENABLE=1, FENCE_XY_MAX=0.5)
    p.hover()
    assert p.c.hold(0.4, 0.0, p.pos[2], None).result == MAV_RESULT_ACCEPTED
    p.tick(int(3.0 / DT))                        # the hold moves along a bounded-speed profile: there by now
    assert p.c.mode == FlightMode.HOVER and abs(p.pos[0] - 0.4) < 1e-6
    tel = VehicleTelemetry()
    p.fs.fill_telemetry(tel)
    assert tel.geofence_ok is True
    assert p.c.hold(0.8, 0.0, p.pos[2], None).result == MAV_RESULT_ACCEPTED
    for _ in range(int(3.0 / DT)):
        p.tick()
        if p.c.mode != FlightMode.HOVER:
            break
    # acted on the tick the CoG crossed the fence (the move steps at most HOLD_SPEED * DT per tick)
    assert p.c.mode == FlightMode.LAND and "fence breached" in p.failsafe_texts()[0]
    assert 0.5 < p.pos[0] <= 0.5 + 2 * p.registry.get("HOLD_SPEED") * DT + 1e-9
    p.fs.fill_telemetry(tel)
    assert tel.geofence_ok is False


def test_report_only_action_changes_no_mode_and_on_the_ground_actions_disarm():
    p = Plant(FS_BATT_LOW_ACT=0, FS_BATT_CRT_V=0)
    p.hover()
    p.battery = 20.0
    p.tick(150)
    assert p.c.mode == FlightMode.HOVER and "reporting only" in p.failsafe_texts()[0]
    p2 = Plant(FS_GCS_ENABLE=1)
    p2.tick(5)
    assert p2.c.arm(False).result == MAV_RESULT_ACCEPTED
    p2.gcs_t = p2.t
    p2.tick(int(p2.registry.get("FS_GCS_TIMEOUT") / DT) + 5)   # armed on the ground: GCS loss disarms
    assert p2.c.mode == FlightMode.DISARMED


def test_prearm_reports_failsafe_preconditions():
    p = Plant(FS_BATT_CRT_V=21.0)
    p.tick(3)
    assert "FS_BATT_CRT_V must be below FS_BATT_MIN_V" in p.c.prearm_reasons()
    assert not p.c.arm(False).result == MAV_RESULT_ACCEPTED
    p = Plant()
    p.battery = 20.0
    p.registry.set("ARM_BATT_MIN_V", 0)
    p.tick(3)
    assert "battery below FS_BATT_MIN_V" in p.c.prearm_reasons()
    p = Plant()
    p.tick(3)
    p.imu_ok = False
    p.tick(20)
    assert "IMU data stale" in p.c.prearm_reasons()
    p = Plant()
    p.tick(3)
    assert p.c.prearm_reasons() == []


def test_each_failsafe_fires_once_until_it_clears():
    p = Plant(FS_TILT_MAX=0.5, FS_LOC_ACT=ACT_FORCE_LAND, FS_CRASH_T=5.0)
    p.hover()
    p.R = rot_from_rpy(0.7, 0.0, 0.0)
    p.tick(100)
    assert sum("loss of control" in t for t in p.failsafe_texts()) == 1


def test_degraded_allocation_gives_up_lift_not_attitude_when_a_lost_module_leaves_too_little():
    """Module 1 lost in the normal pose: the degraded allocation's lift (bisection on the collective) reaches the
    LP's largest torque-free level lift (an independent oracle), within the 30 N bound, the lost module at 0 N."""
    from flightstack.control.controller import Controller, Targets
    desc = load_description()
    c = Controller(desc, ParameterRegistry())
    c.update_model(np.array(desc.pose("normal").q), np.zeros(4), np.zeros(4))
    cs = c.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    healthy = c.step(cs, Targets.hold(cs.position), DT, integrate=False)
    assert healthy.residual < 1e-6 and c.collective_fraction == 1.0
    c.set_module_effectiveness([0.0, 1.0, 1.0, 1.0])
    out = c.step(cs, Targets.hold(cs.position), DT, integrate=False)
    m = c.model
    p = (m.rotor_p_root - m.cog_root) @ m.R_des.T
    lp = module_loss_hover(p, 0, m.mass * desc.gravity, desc.rotor.thrust_max)
    assert c.collective_fraction == pytest.approx(lp["max_vertical_thrust_n"] / lp["weight_n"], abs=0.01)
    assert out.thrust[0] == 0.0 and np.all(out.thrust <= desc.rotor.thrust_max + 1e-9)
    # what is missing is lift only: the residual is the lift given up (up to an idle rotor's clip to thrust_min)
    given_up = (1.0 - c.collective_fraction) * m.mass * desc.gravity
    assert abs(out.residual - given_up) <= desc.rotor.thrust_min
    # 50 % on module 2: feasible, the wrench is met with module 2 commanded at most thrust_max (the re-solve is on
    # the snapshot's Q~; the residual on the full model, with the CoG shift of the new gimbal angles, is mN)
    c.set_module_effectiveness([1.0, 0.5, 1.0, 1.0])
    out = c.step(cs, Targets.hold(cs.position), DT, integrate=False)
    assert out.residual < 0.01 and out.thrust[1] <= desc.rotor.thrust_max + 1e-9


def test_degraded_allocation_never_flips_a_gimbal_to_push_backwards():
    """Rolling after a total loss, the unconstrained re-solve would swing module 3's gimbal by ~2.9 rad to push
    down; with the rule, every rotor's thrust stays within 90 degrees of its present direction."""
    from flightstack.control.controller import Controller, Targets
    from flightstack.control.degraded import kin_rot
    desc = load_description()
    c = Controller(desc, ParameterRegistry())
    c.update_model(np.array(desc.pose("normal").q), np.zeros(4), np.zeros(4))
    c.set_module_effectiveness([0.0, 1.0, 1.0, 1.0])
    for roll, rate in ((0.1, 1.7), (0.34, 3.1)):
        cs = c.cog_state(np.zeros(3), np.zeros(3), rot_from_rpy(roll, 0.0, 0.0), np.array([rate, 0.0, 0.0]))
        out = c.step(cs, Targets.hold(cs.position), DT, integrate=False)
        for i in range(1, 4):
            u_now, u_new = kin_rot(0.0, 0.0)[:, 2], kin_rot(out.phi[i], out.theta[i])[:, 2]
            assert float(u_now @ u_new) > 0.0, (roll, i, out.phi, out.theta)
        assert out.thrust[0] == 0.0 and np.all(out.thrust <= desc.rotor.thrust_max + 1e-9)


def test_parameter_cache_follows_every_change():
    """The detectors' cached parameter values are the registry's: a change (PARAM_SET, a .parm load) is seen on
    the very next read, also a change back to an earlier value."""
    reg = ParameterRegistry()
    fs = Failsafes(load_description(), reg, 7.6, np.diag([0.1, 0.1, 0.2]))
    first = fs._p("FS_TILT_MAX")
    assert first == float(reg.get("FS_TILT_MAX"))
    for value in (0.9, 1.1, first):
        reg.set("FS_TILT_MAX", value)
        assert fs._p("FS_TILT_MAX") == float(reg.get("FS_TILT_MAX"))
    reg.set_many({"FS_TILT_MAX": 0.8, "FS_RATE_MAX": 3.0})
    assert (fs._p("FS_TILT_MAX"), fs._p("FS_RATE_MAX")) == (float(reg.get("FS_TILT_MAX")), float(reg.get("FS_RATE_MAX")))


def test_the_thrust_fit_metric_follows_the_inertia_the_model_refills():
    """The vehicle builds the monitor with the model's own inertia array (the straight pose at start) and the model
    refills it in place as the joints move: the fit's acceleration weights W and metric M = W^T W are the pose's
    of each sample, not the construction's (the quad's straight-pose roll inertia is 1/7 of the flying pose's)."""
    from flightstack.control.degraded import acceleration_weights
    from flightstack.runtime.failsafe import ThrustLossMonitor
    desc = load_description()
    m = RobotModel(desc)
    mon = ThrustLossMonitor(m.mass, m.inertia, desc.gravity)
    straight = m.inertia.copy()
    np.testing.assert_array_equal(mon.M, acceleration_weights(m.mass, straight).T @ acceleration_weights(m.mass, straight))
    m.update(np.array(desc.pose("normal").q), np.zeros(4), np.zeros(4))
    assert not np.allclose(m.inertia, straight, rtol=0.5)
    for _ in range(2):
        mon.sample(m.Q, np.full(4, 18.6), np.eye(3), np.zeros(3), np.zeros(3), 0.01)
    W = acceleration_weights(m.mass, m.inertia)
    np.testing.assert_array_equal(mon.W, W)
    np.testing.assert_array_equal(mon.M, W.T @ W)
    # an encoder count of jitter moves the inertia by far less than METRIC_RTOL: the metric stays as built
    built = m.inertia.copy()
    m.inertia[0, 0] *= 1.001
    mon.sample(m.Q, np.full(4, 18.6), np.eye(3), np.zeros(3), np.zeros(3), 0.01)
    np.testing.assert_array_equal(mon.W, acceleration_weights(m.mass, built))
    m.inertia[0, 0] *= 1.05
    mon.sample(m.Q, np.full(4, 18.6), np.eye(3), np.zeros(3), np.zeros(3), 0.01)
    np.testing.assert_array_equal(mon.W, acceleration_weights(m.mass, m.inertia))


def test_the_module_named_lost_is_the_one_the_fit_named_most_while_the_condition_held():
    """In a violent transient the single-tick fit drifts: the failsafe names the module the fit named on most ticks
    of the FS_THR_LOSS_T window (its last deficit for the fraction left), not the one of the last tick. A window
    with one suspect throughout names it, with that tick's deficit (as before)."""
    for sequence, named, left in (([0] * 10 + [2] * 6, 1, 100 * (1 - 9.0 / 20.0)),
                                  ([3] * 16, 4, 100 * (1 - 9.0 / 20.0))):
        p = Plant()
        p.hover()
        mon = p.fs.thrust
        mon.sample = lambda *a, **k: mon.suspect        # the fit's output is scripted below
        mon.expected_of = lambda k: 20.0
        for k in sequence:
            mon.suspect = (k, 9.0, 0.95)
            p.tick()
        texts = p.failsafe_texts()
        assert texts and texts[0].startswith(f"Failsafe: thrust loss on module {named} ({left:.0f} % left)"), texts
        assert p.fs.effectiveness[named - 1] == pytest.approx(left / 100)
