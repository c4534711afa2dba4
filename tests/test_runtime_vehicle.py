"""The onboard program on the real bridge physics in one process (tools/sitl/inprocess.py: Simulator + codec behind
loopback TCP to the flight stack's own SitlTransport): arming checks clear once the sensors are in, takeoff and
hover against the simulator's ground truth, the CoG velocity while the joints move (the joint-rate term), and the
mocap failsafe landing on a real mocap dropout."""
import numpy as np
import pytest

from flightstack.link.modes import FlightMode
from flightstack.parameters import ParameterRegistry
from params.robot_description import description_from_dict, description_to_dict, load_description
from tools.sitl.inprocess import InProcessSitl


@pytest.fixture()
def sitl():
    s = InProcessSitl(load_description(), ParameterRegistry(), seed=5)
    yield s
    s.close()


def take_off(s, altitude=1.0):
    c = s.vehicle.commander
    s.run_for(0.5)
    assert c.prearm_reasons() == []
    assert c.arm(False).ok
    s.run_for(0.1)
    assert c.takeoff(altitude).ok
    assert s.run_for(20.0, until=lambda: c.mode == FlightMode.HOVER)
    s.run_for(4.0)


def test_arms_takes_off_and_hovers_at_the_target(sitl):
    v, c = sitl.vehicle, sitl.vehicle.commander
    assert c.prearm_reasons()[:3] == ["estimator not initialised", "IMU unhealthy", "mocap unhealthy"]
    assert c.arm(False).text == "PreArm: estimator not initialised" and c.mode == FlightMode.DISARMED
    take_off(sitl)                                      # the checks clear within half a second of sensor data
    errs = []
    for _ in range(200):
        sitl.step()
        gt = sitl.frame.ground_truth
        errs.append(c.targets.position - gt.cog_position)
    errs = np.array(errs)
    assert np.all(np.abs(errs).max(axis=0) < [0.01, 0.01, 0.03])
    assert c.targets.position[2] == pytest.approx(c.home[2] + 1.0)
    assert v.transport.stats.commands_sent == v.transport.stats.frames   # every frame answered
    assert v.output_errors == 0 and v.link.handler_errors == 0


def test_cog_velocity_includes_the_joint_rates_while_transforming(sitl):
    v, c = sitl.vehicle, sitl.vehicle.commander
    take_off(sitl)
    assert c.transform("transformed", 0.0).ok
    sitl.run_for(2.0)                                    # into the constant-speed part of the profile
    est, naive = [], []
    for _ in range(150):
        sitl.step()
        st, gt = v.state, sitl.frame.ground_truth
        est.append(v.cog.velocity - gt.cog_velocity)
        naive.append(v.controller.cog_state(st.position, st.velocity, st.rotation, st.angular_velocity).velocity
                     - gt.cog_velocity)
    est_rms = np.sqrt(np.mean(np.square(est), axis=0))
    naive_rms = np.sqrt(np.mean(np.square(naive), axis=0))
    assert np.all(est_rms < 0.02), est_rms
    assert naive_rms.max() > 3 * est_rms.max(), (naive_rms, est_rms)   # the term matters while transforming


def test_mocap_dropout_in_flight_lands_and_disarms(sitl):
    c = sitl.vehicle.commander
    take_off(sitl)
    sitl.sim.queue_event("mocap_dropout", (3.0,))
    t0 = sitl.now
    assert sitl.run_for(2.0, until=lambda: c.mode == FlightMode.LAND)
    assert c.failsafe == "mocap lost"
    assert sitl.now - t0 == pytest.approx(ParameterRegistry().get("FS_MOCAP_TMO"), abs=0.05)
    assert sitl.run_for(20.0, until=lambda: c.mode == FlightMode.DISARMED)
    assert sitl.frame.ground_truth.cog_position[2] < c.home[2] + 0.05   # on the floor
    assert c.events[-2:][0][1] == "LAND" and c.events[-1][1] == "DISARMED"


def test_lift_the_allocation_gives_up_is_said_once_and_its_return_once(sitl):
    """Two modules believed at 15 % of their thrust (the thrust-loss estimate the vehicle hands the allocation):
    the allocation keeps the torque and gives up lift (collective_fraction < 1), so the robot cannot hold its
    height whatever the position loop asks; on most ticks not even without lift does the torque fit
    (torque_short). The vehicle says so once (CRITICAL), and once when the full lift is back; before, nothing said
    why the robot sank (the tri's fs-rotor-50 came down at 2.5 m/s in silence)."""
    v = sitl.vehicle
    take_off(sitl)
    said = []
    statustext = v._statustext
    v._statustext = lambda sev, text: (said.append((sev, text)), statustext(sev, text))
    v.failsafes.effectiveness[:] = [0.15, 0.15, 1.0, 1.0]
    sitl.run_for(1.0)
    assert v.controller.collective_fraction < 0.98 or v.controller.torque_short
    lift = [(sev, t) for sev, t in said if t.startswith("Thrust:")]
    assert len(lift) == 1 and lift[0][0] == 2
    assert lift[0][1].endswith("% of the lift asked, the robot cannot hold its height")
    assert 0 <= int(lift[0][1].split()[4]) < 98           # "Thrust: the rotors give NN % ..."
    v.failsafes.effectiveness[:] = 1.0
    sitl.run_for(1.5)
    assert v.controller.collective_fraction == 1.0
    assert len([t for _, t in said if t.startswith("Thrust:")]) == 1     # not before the full lift has held 2 s
    sitl.run_for(1.0)
    lift = [t for _, t in said if t.startswith("Thrust:")]
    assert lift[1:] == ["Thrust: the full lift asked again"]


def test_a_torque_beyond_the_rotors_even_without_lift_is_said_as_such(sitl):
    """No lift fraction fits the torque (Controller.torque_short: the unsolved command goes out): the text says the
    attitude cannot be held, not a lift percentage (the bisection's 0 % was said before, while the command lifted
    67-98 %); the return is said once the full wrench has held LIFT_CLEAR_S."""
    v = sitl.vehicle
    take_off(sitl)
    said = []
    statustext = v._statustext
    v._statustext = lambda sev, text: (said.append((sev, text)), statustext(sev, text))
    v.controller.torque_short, v.controller.collective_fraction = True, 1.0
    v._announce_lift()
    assert said == [(2, "Thrust: the rotors cannot give the torque asked even without lift, the robot cannot hold "
                        "its attitude")]
    sitl.run_for(2.5)                               # every tick: the full wrench again
    assert [t for _, t in said][1:] == ["Thrust: the full lift asked again"]


def two_link_chain():
    """The quad's first and last links joined by one joint: every rotor force passes near the line through the two
    gimbals, so the torque about that line is almost out of reach (tau_min 0.085 Nm with free rolls)."""
    data = description_to_dict(load_description())
    data["links"] = [data["links"][0], data["links"][-1]]
    data["joints"] = data["joints"][:1]
    for effector in data.get("end_effectors", []):
        effector["link"] = min(effector["link"], 1)
    data["payloads"] = []
    data["poses"] = {"straight": {"q": [0.0, 0.0]}, "normal": {"q": [0.0, 1.5707963]}}
    return description_from_dict(data, "<two-link chain>")


@pytest.mark.parametrize("check", [1, 0])
def test_a_pose_below_the_controllability_bounds_is_refused_at_arming(check):
    """A robot the loader accepts but whose rotors cannot hold its attitude in the pose it stands in: arming is
    refused with a pre-arm reason (ARM_CTRL_CHECK 1), instead of a takeoff into a crash; the quad arms."""
    desc = two_link_chain()
    reg = ParameterRegistry()
    reg.set("ARM_CTRL_CHECK", check)
    s = InProcessSitl(desc, reg, seed=0)
    try:
        c = s.vehicle.commander
        s.run_for(0.5)
        _, tau_free = s.vehicle.controller.free_minima()
        assert tau_free < reg.get("SING_TAU_MIN")
        if check:
            assert c.prearm_reasons() == ["pose below the controllability bounds (SING_TAU_MIN, SING_F_MIN)"]
            assert c.arm(False).text == "PreArm: pose below the controllability bounds (SING_TAU_MIN, SING_F_MIN)"
            assert c.mode == FlightMode.DISARMED
        else:
            assert c.prearm_reasons() == [] and c.arm(False).ok
    finally:
        s.close()
    quad = InProcessSitl(load_description(), ParameterRegistry(), seed=0)
    try:
        quad.run_for(0.5)
        assert not quad.vehicle._weak_pose and quad.vehicle.commander.prearm_reasons() == []
    finally:
        quad.close()


def test_servo_torque_off_leaves_the_joints_limp_for_a_hand_and_on_again_holds_them_where_they_are(sitl):
    """MAV_CMD_DRAGON_SERVO_TORQUE through the HAL's torque-enable mask to the simulated servos: a hand lifting
    the end link (25 N up at its CoM for 0.3 s) bends the limp pitch joints several times as far as the torqued
    ones; torque on again, the joints are held at the measured angles (no jump back to the named pose)."""
    v, c = sitl.vehicle, sitl.vehicle.commander
    desc = v.desc
    sitl.run_for(0.5)
    b = sitl.sim.backend
    links = b.link_bodies()

    def q():
        return np.asarray(sitl.frame.servos.angle[:desc.n_joints], float).copy()

    def lifted():
        q0, f = q(), np.zeros((len(links), 3))
        f[-1] = [0.0, 0.0, 25.0]
        b.set_body_forces(links, f)
        sitl.run_for(0.3)
        dq = q() - q0
        b.set_body_forces(links, np.zeros((len(links), 3)))
        return float(np.max(np.abs(dq)))

    held = lifted()
    sitl.run_for(0.5)
    assert c.servo_torque(False, True, False).ok
    sitl.run_for(0.3)
    assert not sitl.sim.enabled[:desc.n_joints].any() and sitl.sim.enabled[desc.n_joints:].all()
    limp = lifted()
    assert held < 0.04 and limp > 0.08 and limp > 4 * held
    assert np.allclose(c.q_cmd, q()) and c.prearm_reasons() == ["servo torque off"]
    assert c.arm(True).text == "Arm: servo torque off (turn it on first)" and not c.armed
    q_on = q()
    assert c.servo_torque(True, True, True).ok
    assert c.pose_name == "" and np.allclose(c.q_cmd, q_on)
    sitl.run_for(1.0)
    assert sitl.sim.enabled.all() and float(np.max(np.abs(q() - q_on))) < 0.1
