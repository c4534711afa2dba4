"""Commander: arming checks, the mode machine, setpoint profiles (takeoff climb, joint trajectories at <=
JOINT_SPEED_MAX, body-attitude slews at <= ATT_SLEW_RATE, landing), the mocap failsafe, and commands in the wrong
state (DENIED, nothing changes). The plant is kinematic: the CoG is where the last target was."""
import math

import numpy as np
import pytest

from flightstack.link.api import MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED
from flightstack.link.modes import FlightMode
from flightstack.link.telemetry import SERVO_TORQUE_OFF_GIMBALS, SERVO_TORQUE_OFF_JOINTS, VehicleTelemetry
from flightstack.parameters import ParameterRegistry
from flightstack.runtime.commander import (
    LEASH,
    LEASH_MAX,
    TKOFF_STALL_S,
    Commander,
    Profile,
    TickInputs,
)
from params.frames import rot_from_rpy
from params.robot_description import load_description
from params.rotation import so3_exp, so3_log

DT = 0.01


class Plant:
    """Ticks a commander with perfect tracking (optionally stuck on the floor) and healthy sensors."""

    def __init__(self, registry=None):
        self.desc = load_description()
        self.registry = registry or ParameterRegistry()
        self.texts = []
        self.c = Commander(self.desc, self.registry, statustext=lambda sev, text: self.texts.append((sev, text)))
        self.t = 0.0
        self.pos = np.array([0.3, -0.2, 0.04])
        self.vel = np.zeros(3)
        self.R = rot_from_rpy(0.0, 0.0, 0.3)
        self.q = np.array(self.desc.pose("normal").q)
        self.mocap = True
        self.floor_z = 0.04
        self.stuck = False
        self.battery = 25.0
        self.sp = None

    def inputs(self) -> TickInputs:
        return TickInputs(now=self.t, dt=DT, cog_position=self.pos.copy(), cog_velocity=self.vel.copy(),
                          cog_R=self.R.copy(), estimator_initialized=True, imu_healthy=True,
                          mocap_healthy=self.mocap, last_mocap_t=self.t if self.mocap else self._mocap_t,
                          q_meas=self.q.copy(), servo_t=self.t, servo_fault=False, battery_v=self.battery)

    def tick(self, n=1):
        for _ in range(n):
            if self.mocap:
                self._mocap_t = self.t
            self.sp = self.c.update(self.inputs())
            if not self.stuck and self.c.armed:
                new = np.maximum(self.sp.targets.position, [-1e9, -1e9, self.floor_z])
                self.vel = (new - self.pos) / DT
                self.pos = new
            else:
                self.vel = np.zeros(3)
            self.q = self.sp.q_cmd.copy()
            self.t += DT
        return self.sp

    def take_off_stuck(self):
        """Armed and taking off, the robot held on the floor (`stuck`)."""
        self.tick(5)
        self.c.arm(False)
        self.tick()
        self.c.takeoff(1.0)
        self.stuck = True

    def run_until(self, predicate, seconds):
        for _ in range(int(round(seconds / DT))):
            self.tick()
            if predicate():
                return True
        return False

    _mocap_t = 0.0


def state_of(c: Commander):
    return (c.mode, c.armed, c.home is None if c.home is None else tuple(c.home), tuple(c.targets.position),
            tuple(c.q_cmd), c.pose_name, c.body_rpy, c._transform is None)


def fly_to_hover(p: Plant):
    p.tick(5)
    assert p.c.arm(False).result == MAV_RESULT_ACCEPTED
    p.tick()
    assert p.c.takeoff(1.0).result == MAV_RESULT_ACCEPTED
    assert p.run_until(lambda: p.c.mode == FlightMode.HOVER, 20.0)


def test_prearm_reasons_refuse_arming_with_a_prearm_text_and_change_nothing():
    p = Plant()
    p.tick(3)
    assert p.c.prearm_reasons() == [] and p.c.pose_name == "normal"
    cases = {"mocap unhealthy": dict(mocap=False), "battery below ARM_BATT_MIN_V": dict(battery=20.0)}
    for reason, change in cases.items():
        q = Plant()
        for k, v in change.items():
            setattr(q, k, v)
        q.tick(3)
        before = state_of(q.c)
        res = q.c.arm(False)
        assert res.result == MAV_RESULT_DENIED and res.text == f"PreArm: {reason}"
        assert state_of(q.c) == before and q.c.prearm_reasons() == [reason]
    # a pose below the controllability bounds (Vehicle._judge_pose_for_arming); ARM_CTRL_CHECK 0 lets it arm
    for check in (1, 0):
        reg = ParameterRegistry()
        reg.set("ARM_CTRL_CHECK", check)
        q = Plant(reg)
        q.tick(3)
        weak = q.inputs()
        weak.weak_pose = True
        q.c.update(weak)
        if check:
            assert q.c.prearm_reasons() == ["pose below the controllability bounds (SING_TAU_MIN, SING_F_MIN)"]
            assert q.c.arm(False).text == "PreArm: pose below the controllability bounds (SING_TAU_MIN, SING_F_MIN)"
            assert not q.c.armed
        else:
            assert q.c.prearm_reasons() == [] and q.c.arm(False).ok
    # joints away from the commanded pose, servo states stale
    q = Plant()
    q.tick(3)
    q.q = q.q + np.r_[0.2, np.zeros(5)]
    q.c.update(q.inputs())
    assert q.c.prearm_reasons() == ["joints not at the commanded pose"]
    stale = q.inputs()
    stale.q_meas = q.c.q_cmd.copy()
    stale.servo_t = q.t - 0.5
    q.c.update(stale)
    assert q.c.prearm_reasons() == ["servo states stale"]
    assert q.c.arm(False).result == MAV_RESULT_DENIED
    # forced arming skips the checks
    assert q.c.arm(True).result == MAV_RESULT_ACCEPTED and q.c.mode == FlightMode.IDLE


def test_takeoff_climbs_within_tkoff_speed_integrating_then_hovers():
    p = Plant()
    p.tick(5)
    p.c.arm(False)
    sp = p.tick()
    assert sp.armed and sp.on_ground and not sp.integrate and sp.reset_integrators   # once, after arming
    assert not p.tick().reset_integrators
    home = p.c.home.copy()
    p.c.takeoff(1.0)
    z, zs, vs, accs, integrate = p.c.targets.position[2], [], [], [], []
    while p.c.mode != FlightMode.HOVER:
        sp = p.tick()
        zs.append(sp.targets.position[2])
        vs.append(sp.targets.velocity[2])
        accs.append(sp.targets.acceleration[2])
        integrate.append(sp.integrate)
        assert len(zs) < 3000
    dz = np.diff([z] + zs)
    assert np.all(dz >= -1e-12) and dz.max() <= p.registry.get("TKOFF_SPEED") * DT + 1e-9
    assert zs[-1] == pytest.approx(home[2] + 1.0)
    # the integrators run from the first tick of the climb (a heavier robot lifts off on them)
    assert all(integrate)
    # the feed-forward is the profile's own derivatives: rate ~ dz/dt, acceleration ~ d(rate)/dt, both bounded
    assert np.allclose(np.diff(zs) / DT, np.array(vs[1:]), atol=0.2 * DT / 2.0 + 1e-9)
    acc_max = max(abs(a) for a in accs)
    assert acc_max == pytest.approx(p.registry.get("TKOFF_SPEED") / 2.0, rel=0.05)   # TKOFF_SPEED / CLIMB_RAMP_S
    assert np.allclose(np.diff(vs) / DT, np.array(accs[1:]), atol=acc_max + 1e-9)
    assert vs[-1] == 0.0 and accs[-1] == 0.0
    assert np.allclose(p.c.targets.position[:2], home[:2])
    sp = p.tick()
    assert sp.integrate and not sp.on_ground


def test_takeoff_target_waits_on_a_vehicle_that_does_not_rise():
    p = Plant()
    p.take_off_stuck()
    p.tick(100)
    assert p.c.mode == FlightMode.TAKEOFF
    assert p.c.targets.position[2] <= p.pos[2] + LEASH + 0.1 + 1e-9       # the leash grows at 0.1 m/s ...
    p.tick(400)
    assert p.c.mode == FlightMode.TAKEOFF
    assert p.c.targets.position[2] <= p.pos[2] + LEASH_MAX + 1e-9        # ... up to LEASH_MAX
    assert p.c.targets.position[2] >= p.pos[2] + LEASH_MAX - 0.01
    assert p.sp.integrate                                                  # the integrators lift a heavy robot
    stalls = [(sev, t) for sev, t in p.texts if t.startswith("Takeoff: climb stalled")]
    assert len(stalls) == 1 and stalls[0][0] == 4                          # once, a WARNING


def test_takeoff_stall_is_announced_after_tkoff_stall_s_and_the_leash_resets_once_airborne():
    p = Plant()
    p.take_off_stuck()
    p.tick(int(round(1.5 / DT)))
    assert not any(t.startswith("Takeoff: climb stalled") for _, t in p.texts)
    assert p.run_until(lambda: any(t.startswith("Takeoff: climb stalled") for _, t in p.texts), TKOFF_STALL_S)
    p.stuck = False                                                        # lifts off: follows the target
    assert p.run_until(lambda: p.c.mode == FlightMode.HOVER, 20.0)
    assert p.c._leash == LEASH
    assert p.c.targets.position[2] == pytest.approx(p.c.home[2] + 1.0)


@pytest.mark.parametrize("limit", [0.7, 0.0])
def test_a_pivot_that_keeps_tilting_past_tkoff_tip_tilt_aborts_the_takeoff_by_disarming(limit):
    """A pivot that began on the floor and never came back within TKOFF_PIVOT_TILT is the robot rolling over the
    edge it stands on: beyond TKOFF_TIP_TILT from rest the takeoff ends with a disarm and an EMERGENCY text
    (0 = off: it keeps trying). The same tilt after the pivot was arrested is the loss-of-control failsafe's."""
    reg = ParameterRegistry()
    reg.set("TKOFF_TIP_TILT", limit)
    p = Plant(reg)
    p.R = rot_from_rpy(0.04, 0.0, 0.3)          # resting 0.04 rad off level
    p.take_off_stuck()
    p.tick(10)
    p.R = rot_from_rpy(0.04, 0.05, 0.3)         # pivoting
    p.tick()
    assert p.c.pivoting and p.c.mode == FlightMode.TAKEOFF
    p.R = rot_from_rpy(0.04, 0.69, 0.3)         # 0.689 rad from rest, below the limit: still trying
    p.tick()
    assert p.c.mode == FlightMode.TAKEOFF and p.c.armed
    p.R = rot_from_rpy(0.04, 0.72, 0.3)         # 0.72 rad from rest
    p.tick()
    if limit > 0.0:
        assert p.c.mode == FlightMode.DISARMED and not p.c.armed and p.c.failsafe == "takeoff tipping"
        assert p.texts[-1] == (0, "Failsafe: takeoff tipping over (0.72 rad from rest, pivoting on the floor), "
                                  "disarming")
        assert p.c.arm(False).ok                # a new try is the operator's (nothing latched)
    else:
        assert p.c.mode == FlightMode.TAKEOFF and p.c.armed


def test_a_pivot_once_arrested_leaves_a_tilt_above_tkoff_tip_alt_to_the_loss_of_control_failsafe():
    """Back within TKOFF_PIVOT_TILT of rest the pivot is over (the observer has the torque, or the robot is back
    on its contacts): a later tilt higher than TKOFF_TIP_ALT is the loss-of-control failsafe's, not ended by a
    disarm."""
    p = Plant()
    p.take_off_stuck()
    p.tick(5)
    p.R = rot_from_rpy(0.3, 0.0, 0.3)
    p.tick()
    assert p.c.pivoting
    p.R = rot_from_rpy(0.02, 0.0, 0.3)          # arrested
    p.tick()
    p.stuck = False                             # climbs with the target
    assert p.run_until(lambda: p.pos[2] - p.c.home[2] > p.registry.get("TKOFF_TIP_ALT") + 0.01, 10.0)
    p.R = rot_from_rpy(0.8, 0.0, 0.3)
    p.tick()
    assert p.c.mode == FlightMode.TAKEOFF and p.c.armed and p.c.failsafe is None


@pytest.mark.parametrize("alt", [0.3, 0.0])
def test_a_takeoff_tilting_past_tkoff_tip_tilt_below_tkoff_tip_alt_is_aborted_by_disarming(alt):
    """A climb that stalls near the floor while the tilt grows (the pivot came back, the robot is off the floor):
    below TKOFF_TIP_ALT a tilt beyond TKOFF_TIP_TILT from rest disarms, the text saying how high it was; 0 = only
    a pivot still on the floor is aborted."""
    reg = ParameterRegistry()
    reg.set("TKOFF_TIP_ALT", alt)
    p = Plant(reg)
    p.take_off_stuck()
    p.tick(5)
    p.R = rot_from_rpy(0.3, 0.0, 0.3)
    p.tick()
    p.R = rot_from_rpy(0.02, 0.0, 0.3)          # arrested
    p.tick()
    p.pos[2] = p.c.home[2] + 0.15               # 0.15 m up, airborne, the climb stalled there
    p.tick()
    assert p.c.airborne and p.c.mode == FlightMode.TAKEOFF
    p.R = rot_from_rpy(0.69, 0.0, 0.3)          # below TKOFF_TIP_TILT: still trying
    p.tick()
    assert p.c.mode == FlightMode.TAKEOFF and p.c.armed
    p.R = rot_from_rpy(0.72, 0.0, 0.3)
    p.tick()
    if alt > 0.0:
        assert p.c.mode == FlightMode.DISARMED and p.c.failsafe == "takeoff tipping"
        assert p.texts[-1] == (0, "Failsafe: takeoff tipping over (0.72 rad from rest, 0.15 m up), disarming")
    else:
        assert p.c.mode == FlightMode.TAKEOFF and p.c.armed and p.c.failsafe is None


@pytest.mark.parametrize("limit", [0.03, 0.0])
def test_a_pivot_on_the_floor_starts_the_torque_observer_before_the_robot_is_airborne(limit):
    """TAKEOFF on a robot whose CoG is off its model: the light side lifts while the heavy side's contact holds,
    the {CoG} frame tilts from its resting attitude before the CoG has risen AIRBORNE_HEIGHT. Beyond
    TKOFF_PIVOT_TILT from rest (not from level: the robot may rest tilted) the targets say in_air, so the
    controller's torque observer learns the tipping torque; 0 = only once airborne. Latched for the takeoff."""
    reg = ParameterRegistry()
    reg.set("TKOFF_PIVOT_TILT", limit)
    p = Plant(reg)
    p.R = rot_from_rpy(0.04, 0.0, 0.3)          # resting 0.04 rad off level: not a pivot by itself
    p.tick(5)
    p.c.arm(False)
    p.tick()
    assert not p.c.targets.in_air
    p.c.takeoff(1.0)
    p.stuck = True
    p.tick(20)
    assert p.c.mode == FlightMode.TAKEOFF and not p.c.airborne and not p.c.targets.in_air
    p.R = rot_from_rpy(0.04, 0.025, 0.3)        # 0.025 rad from rest
    p.tick(5)
    assert not p.c.targets.in_air
    p.R = rot_from_rpy(0.04, 0.035, 0.3)        # 0.035 rad from rest: pivoting
    p.tick()
    assert p.c.targets.in_air == (limit > 0.0) and p.c.pivoting == (limit > 0.0)
    assert not p.c.airborne
    p.R = rot_from_rpy(0.04, 0.0, 0.3)          # back on both contacts: the observer keeps learning
    p.tick(5)
    assert p.c.targets.in_air == (limit > 0.0)
    p.stuck = False
    assert p.run_until(lambda: p.c.mode == FlightMode.HOVER, 20.0)
    assert p.c.airborne and p.c.targets.in_air
    p.c.land()
    assert p.run_until(lambda: p.c.mode == FlightMode.DISARMED, 30.0)
    assert not p.c.targets.in_air
    p.c.arm(False)
    p.tick()
    p.c.takeoff(1.0)                            # a new takeoff starts unpivoted, at the attitude it rests in now
    p.stuck = True
    p.tick()
    assert not p.c.pivoting and not p.c.targets.in_air


def test_transform_moves_joints_within_joint_speed_and_returns_to_hover():
    p = Plant()
    fly_to_hover(p)
    q0 = p.c.q_cmd.copy()
    q1 = np.array(p.desc.pose("transformed").q)
    assert p.c.transform("transformed", 0.0).result == MAV_RESULT_ACCEPTED
    assert p.c.mode == FlightMode.TRANSFORM and p.c.pose_name == ""
    target = p.c.targets.position.copy()
    qs = [q0]
    while p.c.mode == FlightMode.TRANSFORM:
        qs.append(p.tick().q_cmd.copy())
        assert len(qs) < 5000
    qs = np.array(qs)
    rate = np.abs(np.diff(qs, axis=0)).max(axis=0) / DT
    assert rate.max() <= p.registry.get("JOINT_SPEED_MAX") + 1e-9
    assert rate.max() >= 0.9 * p.registry.get("JOINT_SPEED_MAX")       # not needlessly slow either
    assert np.allclose(qs[-1], q1) and p.c.pose_name == "transformed" and p.c.mode == FlightMode.HOVER
    # all joints move together (one normalised profile): progress is the same fraction for every moving joint
    moving = np.abs(q1 - q0) > 1e-6
    frac = (qs[:, moving] - q0[moving]) / (q1 - q0)[moving]
    assert np.allclose(frac, frac[:, :1], atol=1e-9)
    assert np.allclose(p.c.targets.position, target)                   # the CoG target holds meanwhile


def test_body_attitude_slews_at_most_att_slew_rate_and_the_cog_target_stays_level():
    p = Plant()
    fly_to_hover(p)
    R_level = p.c.targets.R.copy()
    assert p.c.transform("vertical", 0.0).result == MAV_RESULT_ACCEPTED
    Rs = [p.c.body_R.copy()]
    while p.c.mode == FlightMode.TRANSFORM:
        p.tick()
        Rs.append(rot_from_rpy(*p.c.body_rpy))
        assert np.allclose(p.c.targets.R, R_level)
        assert len(Rs) < 5000
    steps = [np.linalg.norm(so3_log(a.T @ b)) for a, b in zip(Rs[:-1], Rs[1:])]
    assert max(steps) / DT <= p.registry.get("ATT_SLEW_RATE") + 1e-6
    assert np.allclose(rot_from_rpy(*p.c.body_rpy), rot_from_rpy(*p.desc.pose("vertical").body_rpy), atol=1e-9)
    # the slew is a geodesic: one fixed axis
    axes = [so3_log(Rs[0].T @ R) for R in Rs[1:]]
    axes = [a / np.linalg.norm(a) for a in axes if np.linalg.norm(a) > 1e-6]
    assert all(np.allclose(a, axes[0], atol=1e-6) for a in axes)


def test_land_descends_within_land_speed_and_disarms_on_touchdown():
    p = Plant()
    fly_to_hover(p)
    p.floor_z = p.c.home[2]
    assert p.c.land().result == MAV_RESULT_ACCEPTED and p.c.mode == FlightMode.LAND
    zs = [p.c.targets.position[2]]
    ok = p.run_until(lambda: (zs.append(p.c.targets.position[2]) or True) and p.c.mode == FlightMode.DISARMED, 20)
    assert ok and not p.c.armed and p.sp is not None
    dz = np.diff(zs)
    assert dz.min() >= -p.registry.get("LAND_SPEED") * DT - 1e-9
    assert ("Landed, disarmed" in [t for _, t in p.texts])
    assert p.tick().reset_integrators is False and p.c.airborne is False


def test_mocap_loss_while_flying_lands_after_fs_mocap_tmo():
    p = Plant()
    fly_to_hover(p)
    p.mocap = False
    t_lost = p.t
    assert p.run_until(lambda: p.c.mode == FlightMode.LAND, 2.0)
    assert p.t - t_lost == pytest.approx(p.registry.get("FS_MOCAP_TMO"), abs=2 * DT)
    assert p.c.failsafe == "mocap lost"
    sev, text = p.texts[-1]
    assert sev == 2 and text.startswith("Failsafe: mocap lost")


def test_commands_in_the_wrong_state_are_denied_and_change_nothing():
    p = Plant()
    p.tick(5)
    for call in (lambda: p.c.takeoff(1.0), p.c.land, lambda: p.c.transform("transformed", 0.0),
                 lambda: p.c.hold(0, 0, 1, None), lambda: p.c.disarm(False)):
        before = state_of(p.c)
        assert call().result == MAV_RESULT_DENIED
        assert state_of(p.c) == before
    p.c.arm(False)
    p.tick()
    for call in (p.c.land, lambda: p.c.transform("transformed", 0.0), lambda: p.c.hold(0, 0, 1, None),
                 lambda: p.c.arm(False)):
        before = state_of(p.c)
        assert call().result == MAV_RESULT_DENIED
        assert state_of(p.c) == before
    p.c.takeoff(1.0)
    p.run_until(lambda: p.c.mode == FlightMode.HOVER, 20)
    for call in (lambda: p.c.takeoff(1.0), lambda: p.c.arm(False), lambda: p.c.disarm(False),
                 lambda: p.c.hold(0, 0, p.c.home[2] + 0.01, None)):
        before = state_of(p.c)
        assert call().result == MAV_RESULT_DENIED
        assert state_of(p.c) == before
    before = state_of(p.c)
    assert p.c.grasp(5.0).result == MAV_RESULT_UNSUPPORTED and state_of(p.c) == before
    assert p.c.set_mode(1, int(FlightMode.TRANSFORM)).result == MAV_RESULT_DENIED and state_of(p.c) == before


def test_servo_torque_off_only_disarmed_refuses_arming_and_on_again_holds_the_joints_where_they_are():
    """A robot powered up in a pose it cannot fly from is placed by hand: joints limp (torque off, disarmed
    only), the joint command follows the measured angles, arming (even forced) is refused; torque on again holds
    the joints where they are, and at a named pose within ARM_JOINT_TOL takes that pose (its body attitude)."""
    p = Plant()
    p.q = np.array(p.desc.pose("straight").q)
    p.tick(5)
    res = p.c.servo_torque(False, True, False)
    assert res.result == MAV_RESULT_ACCEPTED and p.texts[-1][1].startswith("Servo torque off (the joints)")
    p.tick()
    assert not p.sp.torque_joints and p.sp.torque_gimbals and p.c.pose_name == ""
    assert p.c.prearm_reasons() == ["servo torque off"]
    tel = VehicleTelemetry()
    p.c.fill_telemetry(tel)
    assert tel.servo_torque_off == SERVO_TORQUE_OFF_JOINTS      # the GCS sees which servos are limp
    assert p.c.arm(False).text == "PreArm: servo torque off"
    assert p.c.arm(True).text == "Arm: servo torque off (turn it on first)" and not p.c.armed
    # a hand moves the limp joints: the command follows them (Plant's joints follow the command, so set both)
    moved = np.array(p.desc.pose("normal").q) + 0.01
    for _ in range(3):
        p.q = moved.copy()
        p.sp = p.c.update(p.inputs())
        p.t += DT
    assert np.allclose(p.c.q_cmd, moved)
    assert p.c.servo_torque(True, True, True).result == MAV_RESULT_ACCEPTED
    assert p.texts[-1][1] == "Servo torque on (all servos): the joints held at 'normal'"
    assert p.c.pose_name == "normal" and np.allclose(p.c.q_cmd, p.desc.pose("normal").q)
    assert p.c.body_rpy == pytest.approx(tuple(p.desc.pose("normal").body_rpy), abs=1e-9)
    p.tick()
    assert p.sp.torque_joints and p.sp.torque_gimbals and p.c.prearm_reasons() == []
    p.c.fill_telemetry(tel)
    assert tel.servo_torque_off == 0
    # off the named poses: held at the measured angles
    p.c.servo_torque(False, True, True)
    p.q = np.array(p.desc.pose("normal").q) + 0.3
    p.tick()
    p.c.servo_torque(True, True, False)
    assert p.c.pose_name == "" and np.allclose(p.c.q_cmd, p.q) and "held where they are" in p.texts[-1][1]
    assert p.c.prearm_reasons() == ["servo torque off"]          # the gimbals' still off
    p.c.fill_telemetry(tel)
    assert tel.servo_torque_off == SERVO_TORQUE_OFF_GIMBALS
    p.c.servo_torque(True, False, True)
    p.q = np.array(p.desc.pose("normal").q)
    p.c.servo_torque(False, True, False)
    p.tick()
    p.c.servo_torque(True, True, False)
    p.tick()
    assert p.c.arm(False).result == MAV_RESULT_ACCEPTED
    # armed: refused, nothing changes
    before = state_of(p.c)
    res = p.c.servo_torque(False, True, True)
    assert res.result == MAV_RESULT_DENIED and res.text == "Servo torque: only while disarmed (mode IDLE)"
    assert state_of(p.c) == before and p.c.setpoints.torque_joints and p.c.setpoints.torque_gimbals


def test_set_mode_maps_to_the_commands():
    p = Plant()
    p.tick(5)
    assert p.c.set_mode(1, int(FlightMode.IDLE)).result == MAV_RESULT_ACCEPTED and p.c.mode == FlightMode.IDLE
    p.tick()
    assert p.c.set_mode(1, int(FlightMode.TAKEOFF)).result == MAV_RESULT_ACCEPTED
    p.tick(50)
    assert p.c.set_mode(1, int(FlightMode.HOVER)).result == MAV_RESULT_ACCEPTED and p.c.mode == FlightMode.HOVER
    z = p.c.targets.position[2]
    p.tick(20)
    assert p.c.targets.position[2] == z                                 # stopped climbing
    assert p.c.set_mode(1, int(FlightMode.LAND)).result == MAV_RESULT_ACCEPTED and p.c.mode == FlightMode.LAND


def test_hold_moves_the_target_and_yaw():
    p = Plant()
    fly_to_hover(p)
    start = p.c.targets.position.copy()
    goal = np.array([1.0, 2.0, 1.5])
    assert p.c.hold(*goal, 0.5).result == MAV_RESULT_ACCEPTED
    assert np.allclose(p.c.targets.R, rot_from_rpy(0.0, 0.0, 0.5)) and p.c.yaw_target == 0.5
    # not a step: the target moves along a straight bounded-speed, bounded-acceleration profile to the goal
    assert np.linalg.norm(p.c.targets.position - start) < 1e-3
    from flightstack.link.telemetry import VehicleTelemetry
    tel = VehicleTelemetry()
    p.c.fill_telemetry(tel)
    assert np.array_equal(tel.cog_target_enu, goal)                    # the telemetry shows the goal
    v_max, a_max = p.registry.get("HOLD_SPEED"), p.registry.get("HOLD_ACC")
    path, vel, acc = [], [], []
    while np.abs(p.c.targets.position - goal).max() > 1e-12:
        p.tick()
        path.append(p.c.targets.position.copy())
        vel.append(p.c.targets.velocity.copy())
        acc.append(p.c.targets.acceleration.copy())
        assert len(path) < 3000
    path, vel, acc = np.array(path), np.array(vel), np.array(acc)
    direction = (goal - start) / np.linalg.norm(goal - start)
    off_line = (path - start) - np.outer((path - start) @ direction, direction)
    assert np.abs(off_line).max() < 1e-9
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= v_max * DT + 1e-9
    assert np.linalg.norm(vel, axis=1).max() == pytest.approx(v_max)
    assert np.linalg.norm(acc, axis=1).max() == pytest.approx(a_max)
    assert np.all(np.linalg.norm(vel, axis=1) <= v_max + 1e-9)
    assert np.allclose(vel[-1], 0.0) and np.allclose(acc[-1], 0.0)
    p.tick(10)
    assert np.allclose(p.c.targets.position, goal) and np.allclose(p.c.targets.velocity, 0.0)


def test_profile_and_so3_helpers():
    prof = Profile(1.0, Profile.duration_for(math.pi, 0.31))
    ts = np.arange(0.0, prof.t0 + prof.T + 0.5, 1e-3)
    s = np.array([prof.s(t) for t in ts])
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    assert np.abs(np.diff(s)).max() / 1e-3 * math.pi <= 0.31 + 1e-6
    rates = np.array([prof.rate(t) for t in ts[:-1]])
    assert np.allclose(np.diff(s) / 1e-3, rates, atol=prof.acc * 1e-3 + 1e-9)
    rng = np.random.default_rng(3)
    for _ in range(50):
        v = rng.normal(size=3)
        v *= rng.uniform(0.0, math.pi - 1e-3) / np.linalg.norm(v)
        assert np.allclose(so3_log(so3_exp(v)), v, atol=1e-8)
    assert np.allclose(so3_log(so3_exp([math.pi - 1e-7, 0, 0])), [math.pi - 1e-7, 0, 0], atol=1e-5)
