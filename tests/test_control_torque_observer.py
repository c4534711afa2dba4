"""The momentum-based torque observer (flightstack.control.torque_observer) against a simulated rigid body with a
constant unmodelled torque: the estimate follows the closed-form first-order response 1 - exp(-K t), with a
tumbling body (the omega x I omega term) and with the commanded torque cancelling it; hold/reset."""
import math

import numpy as np
import pytest

from flightstack.control.torque_observer import TorqueObserver


def rigid_body(I, omega, tau, dt):
    """One RK4 step of Euler's equations I w' = tau - w x I w (body frame)."""
    Iinv = np.linalg.inv(I)
    f = lambda w: Iinv @ (tau - np.cross(w, I @ w))
    k1 = f(omega); k2 = f(omega + 0.5 * dt * k1); k3 = f(omega + 0.5 * dt * k2); k4 = f(omega + dt * k3)
    return omega + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("omega0", [np.zeros(3), np.array([0.3, -0.2, 0.5])])
def test_estimate_converges_to_the_external_torque_as_a_first_order_lag(omega0):
    I = np.array([[0.45, 0.02, 0.0], [0.02, 0.5, 0.01], [0.0, 0.01, 0.8]])
    tau_ext = np.array([0.8, -1.5, 0.2])
    K, dt = 2.5, 1e-3
    obs = TorqueObserver()
    omega = omega0.copy()
    tau_cmd = np.array([0.1, 0.0, -0.05])
    for k in range(4000):                     # 4 s
        obs.update(I, omega, tau_cmd, dt, K, np.full(3, 100.0))
        t = k * dt
        if k in (400, 1000):                  # first-order lag of rate K (the discrete observer lags one step)
            expected = tau_ext * (1.0 - math.exp(-K * (t - dt)))
            assert obs.tau_hat == pytest.approx(expected, abs=0.02 * np.abs(tau_ext).max())
        omega = rigid_body(I, omega, tau_cmd + tau_ext, dt)
    assert obs.tau_hat == pytest.approx(tau_ext, abs=0.01)


def test_limit_hold_and_reset():
    I = np.diag([0.5, 0.5, 0.8])
    obs = TorqueObserver()
    omega, dt = np.zeros(3), 1e-3
    for _ in range(3000):
        obs.update(I, omega, np.zeros(3), dt, 2.5, np.array([0.5, 5.0, 5.0]))
        omega = rigid_body(I, omega, np.array([1.0, 0.3, 0.0]), dt)
    assert obs.tau_hat[0] == pytest.approx(0.5)                 # clamped
    held = obs.tau_hat.copy()
    obs.hold(I, omega * 3.0, 2.5)                               # a jump of the momentum while held: no change
    assert np.array_equal(obs.tau_hat, held)
    obs.update(I, omega * 3.0, np.zeros(3), dt, 2.5, np.full(3, 5.0))
    assert obs.tau_hat == pytest.approx(held, abs=1e-12)        # resumes from the held value
    obs.reset()
    assert not obs.tau_hat.any()


def test_the_controllers_observer_cancels_a_cog_offset_torque_of_a_heavy_robot():
    """Closed loop on a rigid body (the allocation taken as exact): a robot 20 % heavier with its CoG 3.5 cm off
    feels m g d = 3.1 Nm about pitch, above the 10 rad/s^2 I clamp (2.74 Nm on the quad) that left a 0.05 rad pitch
    error standing in SITL. The observer's clamp follows the weight (ATT_OBS_COG_MAX): the estimate reaches the
    torque and the error goes (the attitude integrator alone would take K_p / K_i = 50 s)."""
    from flightstack.control.controller import Controller, Targets
    from flightstack.parameters import ParameterRegistry
    from params.frames import rot_from_rpy
    from params.robot_description import load_description
    desc = load_description()
    c = Controller(desc, ParameterRegistry())
    c.update_model(np.array(desc.pose("normal").q), np.zeros(4), np.zeros(4))
    I = c.model.inertia
    tau_ext = np.array([0.0, 1.2 * c.model.mass * desc.gravity * 0.035, 0.0])
    assert tau_ext[1] > 10.0 * I[1, 1] + 0.3
    dt, R, omega = 0.01, np.eye(3), np.zeros(3)
    tg = Targets.hold(np.zeros(3))
    tg.in_air = True
    for _ in range(600):                                    # 6 s
        cs = c.cog_state(np.zeros(3), np.zeros(3), R, omega)
        out = c.step(cs, tg, dt, integrate=True)
        tau = out.w_des[3:] + tau_ext
        for _ in range(10):
            omega = rigid_body(I, omega, tau, dt / 10)
            R = R @ rot_from_rpy(*(omega * dt / 10))
    assert c.torque_observer.tau_hat[1] == pytest.approx(tau_ext[1], rel=0.05)
    assert abs(out.errors[4]) < 0.01, out.errors


def gyrostat(I, omega, h, h_dot, tau, dt):
    """One RK4 step of a rigid body carrying internal angular momentum h(t) (a gyrostat, body frame):
    I w' = tau - h' - w x (I w + h), h and h' held over the step."""
    Iinv = np.linalg.inv(I)
    f = lambda w: Iinv @ (tau - h_dot - np.cross(w, I @ w + h))
    k1 = f(omega); k2 = f(omega + 0.5 * dt * k1); k3 = f(omega + 0.5 * dt * k2); k4 = f(omega + dt * k3)
    return omega + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_the_joint_motions_momentum_is_not_learned_as_a_disturbance():
    """Links swinging inside the body carry h(t) = h0 sin(2 pi f t): counted in the momentum balance, the observer
    still converges to the external torque alone; not counted, its estimate is off by about -dh/dt."""
    I = np.diag([0.5, 0.45, 0.9])
    tau_ext = np.array([0.4, -0.6, 0.1])
    h0, f, K, dt = np.array([0.15, 0.1, 0.3]), 0.3, 2.5, 1e-3
    with_h, without_h = TorqueObserver(), TorqueObserver()
    omega = np.zeros(3)
    err_with, err_without = [], []
    for k in range(6000):
        t = k * dt
        h = h0 * math.sin(2 * math.pi * f * t)
        h_dot = h0 * 2 * math.pi * f * math.cos(2 * math.pi * f * t)
        with_h.update(I, omega, np.zeros(3), dt, K, np.full(3, 100.0), h)
        without_h.update(I, omega, np.zeros(3), dt, K, np.full(3, 100.0))
        if t > 3.0:
            err_with.append(np.abs(with_h.tau_hat - tau_ext).max())
            err_without.append(np.abs(without_h.tau_hat - tau_ext).max())
        omega = gyrostat(I, omega, h, h_dot, tau_ext, dt)
    assert max(err_with) < 0.01
    assert max(err_without) > 0.5 * np.abs(h0 * 2 * math.pi * f).max()


def test_the_controller_feeds_the_planned_joint_motions_reaction_forward():
    """With a joint trajectory under way the commanded torque carries R_des dh/dt of the planned (q_dot, q_ddot)
    (flightstack/model/momentum.py) on top of the quasi-static command, and nothing when the feed-forward is off
    (ATT_JOINT_FF 0) or the joints are still."""
    from flightstack.control.controller import Controller, Targets
    from flightstack.model.momentum import joint_reaction_torque
    from flightstack.model.robot_model import RobotModel
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description
    desc = load_description()
    q = np.array(desc.pose("normal").q, float)
    rate = np.array([-0.1, -0.3, -0.1, -0.15, 0.0, 0.0])
    acc = np.array([-0.2, -0.6, -0.2, -0.3, 0.0, 0.0])

    def torque(joint_reaction: int, still: bool):
        reg = ParameterRegistry()
        reg.set("ATT_JOINT_FF", joint_reaction)
        c = Controller(desc, reg)
        c.update_model(q, np.zeros(4), np.zeros(4))
        tg = Targets.hold(np.zeros(3))
        tg.joints_still, tg.joint_rate, tg.joint_acc = still, rate, acc
        cs = c.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
        return c.step(cs, tg, 0.01, integrate=True).w_des[3:], c.model

    off, model = torque(0, False)
    on, _ = torque(1, False)
    still, _ = torque(1, True)
    expected = model.R_des @ joint_reaction_torque(model, RobotModel(desc), rate, acc)
    assert np.linalg.norm(expected) > 0.05
    np.testing.assert_allclose(on - off, expected, atol=1e-12)
    np.testing.assert_array_equal(still, off)


def test_the_joint_reaction_is_fed_forward_on_a_compliant_chain_too():
    """The six-link chain's attitude gains are scaled below its joint modes (gain_scaling); its planned joint
    motion's reaction dh/dt is fed forward as on a stiff chain, and h enters the observer's balance (without them
    the realistic six-link transform's roll RMS was 0.026-0.136 rad, seeds 0-3; docs/six_link.md). ATT_JOINT_FF 0
    keeps the quasi-static model: no reaction."""
    from flightstack.control.controller import Controller, Targets
    from flightstack.model.momentum import joint_momentum_matrix, joint_reaction_torque
    from flightstack.model.robot_model import RobotModel
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description
    desc = load_description("params/robots/dragon_hex.yaml")
    q = np.array(desc.pose("normal").q, float)
    rate, acc = np.full(desc.n_joints, 0.1), np.full(desc.n_joints, 0.2)
    out = []
    for ff in (0, 1):
        reg = ParameterRegistry()
        reg.set("ATT_JOINT_FF", ff)
        c = Controller(desc, reg)
        c.update_model(q, np.zeros(desc.n_links), np.zeros(desc.n_links))
        tg = Targets.hold(np.zeros(3))
        tg.joints_still, tg.joint_rate, tg.joint_acc = False, rate, acc
        cs = c.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
        out.append(c.step(cs, tg, 0.01).w_des.copy())
        assert c.att_gain_scale < 1.0
        if ff:
            m = c.model
            A = joint_momentum_matrix(m)
            expect = m.R_des @ joint_reaction_torque(m, RobotModel(desc), rate, acc, A=A)
            np.testing.assert_allclose(c.joint_reaction, expect, rtol=1e-12, atol=1e-15)
            assert np.abs(c.joint_reaction).max() > 1e-3
        else:
            assert not c.joint_reaction.any()
    assert not np.array_equal(out[0], out[1])


def _torque_about(out, shift_cog):
    """The commanded torque ({CoG}) moved to a point at -shift_cog from the CoG: tau + shift x f."""
    return out.w_des[3:] + np.cross(shift_cog, out.w_des[:3])


@pytest.mark.parametrize("share,unmodelled", [(0.0, 0.0), (0.4, 0.0), (1.0, 0.0), (1.5, 0.0), (0.4, 0.1), (0.4, 0.6)])
def test_a_newly_modelled_payload_torque_is_not_compensated_twice(share, unmodelled):
    """Issue 13 (the cylinder's 1.23 s): the observer had learned part of the object's torque u when Alg. 2 put the
    object into the model, which then explained all of u, and the learned copy was compensated twice while it
    unlearned. With model_mass_moved the rotors' torque about a fixed point (the CoG without the object) after the
    change compensates the object's torque (1 + unmodelled) u, the truth as the model estimates it: of what the
    observer had learned of it since the contact (share u; b before, w across u stay) the excess over the
    unmodelled share is taken out, at most all of u (beyond that the observer keeps its own: continuous). Without
    it the model adds the whole u on top of the observer's copy."""
    from flightstack.control.controller import Controller, Targets
    from flightstack.grasp.payload import set_object_mass
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description
    desc = load_description()
    b = np.array([0.12, -0.05, 0.03])              # learned before the contact (a CoG offset of the free robot)

    def fly(rebase: bool, learned_of_object):
        c = Controller(desc, ParameterRegistry())
        c.update_model(np.array(desc.pose("normal").q), np.zeros(4), np.zeros(4))
        R = np.eye(3)

        def step():
            cs = c.cog_state(np.zeros(3), np.zeros(3), R, np.zeros(3))
            tg = Targets.hold(cs.position)             # no pose error: the torque is the compensation alone
            tg.in_air = True
            return c.step(cs, tg, 0.01, integrate=False), c.model.R_des @ c.model.cog_root

        c.step(c.cog_state(np.zeros(3), np.zeros(3), R, np.zeros(3)), Targets.hold(np.zeros(3)), 0.01, False)
        c.torque_observer.tau_hat[:] = b + learned_of_object
        c.torque_observer.hold(c.model.inertia, np.zeros(3), 1.0)
        (o0, c0) = step()
        cog_free = c.model.cog_root.copy()
        set_object_mass(c.model, 1.0)
        if rebase:
            c.model_mass_moved(cog_free, b, unmodelled)
        (o1, c1) = step()
        u = c.model.mass * np.cross(c1 - c0, [0.0, 0.0, -desc.gravity])    # the object's torque about c0
        return o0, _torque_about(o1, c1 - c0), u

    _, _, u = fly(False, np.zeros(3))
    assert np.linalg.norm(u) > 0.5                          # 1 kg between the end effectors: a torque to compensate
    w = np.cross(u, [0.0, 0.0, 1.0]) * 0.2 / np.linalg.norm(u)   # learned since the contact, not the object's
    taken_out = min(1.0, max(0.0, share - unmodelled))
    o0, after, _ = fly(True, share * u + w)
    assert after - o0.w_des[3:] == pytest.approx(-(1.0 - taken_out) * u, abs=1e-9 * np.linalg.norm(u))
    o0, after, _ = fly(False, share * u + w)
    assert after - o0.w_des[3:] == pytest.approx(-u, abs=1e-9 * np.linalg.norm(u))   # today: u on top of the copy
