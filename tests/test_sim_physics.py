"""Physics validation of the SITL bridge against closed forms and independent balances."""
import mujoco
import numpy as np
import pytest

from params.frames import quat_to_rot
from params.robot_description import load_description
from sim_bridge.events import SimEvent
from sim_bridge.model import ModelOptions, add_robot, set_options
from sim_bridge.scenes import SceneOptions
from sim_bridge.simulator import SimConfig, Simulator
from tests.test_sim_hardware import oracle_duty

DESC = load_description()
QUIET = dict(thrust_noise=0.0, noise_scale=0.0)


def module_hover_thrust(sim):
    """Static balance with vertical rotors: sum lambda = m g, zero torque about the CoG, from MuJoCo's own CoG
    and {F_i} positions; minimum-norm least squares over the modules (both fans of a module share lambda)."""
    b = sim.backend
    c = b.d.subtree_com[b.root_body]
    p = b.d.site_xpos[[b.m.site(f"thrust{i + 1}").id for i in range(DESC.n_links)]]
    a = np.vstack([np.ones(DESC.n_links), p[:, 1] - c[1], -(p[:, 0] - c[0])])
    w = np.array([b.m.body_subtreemass[b.root_body] * DESC.gravity, 0.0, 0.0])
    lam = np.linalg.lstsq(a, w, rcond=None)[0]
    assert np.allclose(a @ lam, w)
    return np.repeat(lam / 2, 2)


def test_free_fall():
    sim = Simulator(DESC, "empty", SimConfig(initial_position=(0, 0, 20.0), **QUIET))
    z0 = sim.last_frame.truth.cog_position[2]
    acc = []
    for _ in range(100):
        f = sim.step(None)
        acc += [s.accel for s in f.imu]
    t = f.time_s
    # NED: z grows downwards by g t^2 / 2; the accelerometer reads no specific force
    # (semi-implicit Euler at 1 kHz is exact up to O(dt / t) = 1e-3 here)
    assert f.truth.cog_position[2] - z0 == pytest.approx(0.5 * DESC.gravity * t * t, rel=1.5e-3)
    assert f.truth.cog_velocity[2] == pytest.approx(DESC.gravity * t, rel=1e-4)
    assert np.max(np.abs(acc)) < 1e-6


def test_hover_thrust_of_the_normal_form_keeps_the_robot_in_the_air():
    sim = Simulator(DESC, "empty", SimConfig(initial_position=(0, 0, 2.0)), seed=3)
    fans = module_hover_thrust(sim)
    sim = Simulator(DESC, "empty", SimConfig(initial_position=(0, 0, 2.0), initial_thrust=tuple(fans)), seed=3)
    q = sim.backend.servo_angles()
    frame, volts, vz = sim.last_frame, None, []
    for _ in range(200):
        volts = frame.battery.voltage if frame.battery else volts  # as the flight stack sees it (10 Hz)
        frame = sim.step(sim.command_from_physical(oracle_duty(fans, volts), q))
        vz.append(frame.truth.cog_velocity[2])
    assert frame.time_s == pytest.approx(2.0)
    assert np.max(np.abs(vz)) < 0.01
    assert abs(frame.truth.cog_position[2] + 2.0) < 0.05


def _joint_step(joint: str, target: float, seconds: float, **cfg):
    """Step one joint servo's target from the initial pose; per-physics-step records (frame rate = 1 kHz)."""
    sim = Simulator(DESC, "empty", SimConfig(rate_hz=1000.0, **QUIET, **cfg))
    k = sim.built.names.joint_names.index(joint)
    q = sim.backend.servo_angles()
    for _ in range(300):  # settle
        sim.step(sim.command_from_physical(np.zeros(8), q, armed=False))
    q[k] = target
    angle, torque, speed = [], [], []
    for _ in range(int(seconds * 1000)):
        sim.step(sim.command_from_physical(np.zeros(8), q, armed=False))
        angle.append(sim.backend.servo_angles()[k])
        torque.append(sim.backend.servo_torques()[k])
        speed.append(sim.backend.servo_velocities()[k])
    return sim, k, np.array(angle), np.array(torque), np.array(speed)


def test_joint_yaw_step_stays_within_limits_and_settles():
    """Root on a stand, no gravity (pure servo dynamics): joint1 yaw swings links 2-4 (1.2 kg m^2) by 0.5 rad.
    The servo's setpoint moves at its 1 rad/s speed limit; with the description's gains (kp 60, kd 2, joint
    damping 0.9) the swing is lightly damped (zeta ~ 0.17), so it overshoots and rings down."""
    js = DESC.joint_servo
    start = DESC.pose("normal").q[1]
    sim, k, angle, torque, speed = _joint_step("joint1_yaw", start - 0.5, 6.0, initial_position=(0, 0, 1.0),
                                               model=ModelOptions(fix_root=True, gravity=False))
    lo, hi = sim.backend.servo_range[k]
    assert np.all((angle >= lo) & (angle <= hi))
    assert np.max(np.abs(torque)) <= js.max_torque + 1e-9
    assert np.max(np.abs(torque)) == pytest.approx(js.max_torque)  # it did saturate
    moved = start - angle
    assert moved[200] < 0.2 + 0.05  # no faster than the setpoint ramp (1 rad/s) early on
    assert np.max(moved) < 0.5 * 1.4  # bounded overshoot
    assert abs(moved[-1] - 0.5) < 5e-3 and np.max(np.abs(moved[-500:] - 0.5)) < 0.01  # settled


def test_joint_pitch_step_against_gravity_settles_at_the_static_droop():
    """Robot lying straight on the floor; joint3 pitch lifts link 4 (a negative pitch raises x).
    Steady state of the P servo: kp |q_des - q| = |gravity torque of the lifted subtree about the axis|."""
    js = DESC.joint_servo
    sim, k, angle, torque, _ = _joint_step("joint3_pitch", -0.5, 2.5, initial_pose="straight")
    lo, hi = sim.backend.servo_range[k]
    assert np.all((angle >= lo) & (angle <= hi))
    assert np.max(np.abs(torque)) <= js.max_torque + 1e-9
    m, d = sim.backend.m, sim.backend.d
    jid = m.joint("joint3_pitch").id
    body = m.jnt_bodyid[jid]
    lever = d.subtree_com[body] - d.xanchor[jid]
    weight = np.array([0.0, 0.0, -m.body_subtreemass[body] * DESC.gravity])
    gravity_torque = d.xaxis[jid] @ np.cross(lever, weight)
    droop = abs(gravity_torque) / js.kp
    assert droop > 0.05  # a real load
    assert abs(angle[-1] - (-0.5)) == pytest.approx(droop, rel=0.1)
    assert np.std(angle[-200:]) < 1e-4  # settled
    assert sim.backend.lowest_point() > -0.01  # rest of the robot still lying on the floor


def test_roll_gimbal_step_counter_rotates_the_free_body_eq33():
    """Thrust off, no gravity, straight form: (I_Sigma - I_phi) w + I_phi (w + phidot) = 0 (eq 33), so the
    body turns by -I_phi / I_Sigma times the gimbal's relative roll. I_phi from the description (roll module,
    pitch module and fans about the roll axis, eq 15 plus the modules), I_Sigma from the bodies' inertias."""
    sim = Simulator(DESC, "empty", SimConfig(model=ModelOptions(gravity=False), initial_position=(0, 0, 3.0),
                                             initial_pose="straight", **QUIET))
    b = sim.backend
    m, d = b.m, b.d
    c = d.subtree_com[b.root_body]
    inertia = np.zeros((3, 3))
    for body in range(1, m.nbody):
        rot = d.ximat[body].reshape(3, 3)
        r = d.xipos[body] - c
        inertia += rot @ np.diag(m.body_inertia[body]) @ rot.T + m.body_mass[body] * (r @ r * np.eye(3)
                                                                                      - np.outer(r, r))
    axis = d.xmat[b.root_body].reshape(3, 3)[:, 0]
    i_sigma = axis @ inertia @ axis
    g = DESC.links[0].gimbal
    rm, pm, f = g.roll_module, g.pitch_module, g.fans
    i_phi = (rm.inertia[0] + rm.mass * (rm.com[1] ** 2 + rm.com[2] ** 2)
             + pm.inertia[0] + pm.mass * (pm.com[1] ** 2 + (g.pitch_offset + pm.com[2]) ** 2)
             + f.count * (f.inertia[0] + f.mass * (f.offset_y ** 2 + g.pitch_offset ** 2)))
    assert f.count * f.mass * (f.offset_y ** 2 + g.pitch_offset ** 2) == pytest.approx(g.roll_inertia_eq15)
    target = b.servo_angles()
    k = sim.built.names.servo_joints.index("gimbal1_roll")
    target[k] = 0.4
    for _ in range(60):
        sim.step(sim.command_from_physical(np.zeros(8), target, armed=False))
    rot = quat_to_rot(b.root_pose()[1])
    body_angle = np.arctan2(rot[2, 1], rot[1, 1])
    phi = b.servo_angles()[k]
    assert phi == pytest.approx(0.4, abs=0.01)
    assert body_angle / phi == pytest.approx(-i_phi / i_sigma, rel=0.10)


@pytest.mark.parametrize("push", [6.0, 8.0])
def test_plate_slides_with_coulomb_friction(push):
    """a = (F - f_fric) / m with the scene's 3.5 N sliding friction on the 1 kg plate."""
    opts = SceneOptions(object_position=(3.0, 0.0, 0.0))
    sim = Simulator(DESC, "plate", SimConfig(scene=opts, **QUIET), events=(SimEvent(0.5, "push_plate",
                                                                                     (push, 0.0, 1.0)),))
    t, x = [], []
    for _ in range(90):
        f = sim.step(None)
        t.append(f.time_s)
        x.append(sim.backend.object_poses()[0][1][0])
    t, x = np.array(t), np.array(x)
    assert np.all(np.abs(x[t <= 0.5] - 3.0) < 1e-4)  # resting before the push
    sel = t > 0.55  # sliding, still on the hatch frame
    accel = 2.0 * np.polyfit(t[sel], x[sel], 2)[0]
    expected = (push - opts.plate_friction_force) / opts.plate_mass
    assert accel == pytest.approx(expected, rel=0.05)


def test_plate_below_breakaway_stays_put():
    sim = Simulator(DESC, "plate", SimConfig(scene=SceneOptions(object_position=(3.0, 0.0, 0.0)), **QUIET),
                    events=(SimEvent(0.1, "push_plate", (3.0, 0.0, 1.0)),))
    for _ in range(100):
        sim.step(None)
    assert abs(sim.backend.object_poses()[0][1][0] - 3.0) < 2e-3  # soft-contact creep only


def _scripted_run(seed):
    sim = Simulator(DESC, "box", SimConfig(), seed=seed, events=(SimEvent(1.0, "release_object"),))
    q = sim.backend.servo_angles()
    trace = []
    for k in range(500):
        tgt = q.copy()
        tgt[6] = 0.3 * np.sin(0.02 * k)  # a gimbal and a joint moving
        tgt[1] = q[1] - 0.2 * np.sin(0.01 * k)
        duty = np.full(8, 0.7 if k > 50 else 0.0)
        f = sim.step(sim.command_from_physical(duty, tgt, armed=k > 50))
        trace.append(np.r_[sim.backend.d.qpos, sim.backend.d.qvel, f.imu[-1].accel, f.imu[-1].gyro,
                           [p.position for p in f.mocap][0] if f.mocap else np.zeros(3)])
    return np.array(trace)


def test_same_seed_same_trajectory_bit_identical():
    a, b = _scripted_run(7), _scripted_run(7)
    assert a.shape[0] == 500 and np.array_equal(a, b)
    c = _scripted_run(8)
    assert not np.array_equal(a, c)


def test_imu_truth_matches_mujoco_sensors_on_a_tumbling_body():
    """The bridge computes gyro and specific force from the free joint's state (cheap); MuJoCo's own gyro and
    accelerometer sensors on the same site are the oracle."""
    spec = mujoco.MjSpec()
    opts = ModelOptions()
    set_options(spec, DESC, opts)
    add_robot(spec, DESC, opts)
    for kind, name in ((mujoco.mjtSensor.mjSENS_GYRO, "gyro"), (mujoco.mjtSensor.mjSENS_ACCELEROMETER, "acc")):
        s = spec.add_sensor()
        s.name, s.type, s.objtype, s.objname = name, kind, mujoco.mjtObj.mjOBJ_SITE, "fc"
    from sim_bridge.backend import MujocoBackend
    from sim_bridge.model import BuiltModel, gimbal_axis_inertia
    built = BuiltModel(spec, spec.compile(), None, gimbal_axis_inertia(DESC, opts))
    built.names = add_robot(mujoco.MjSpec(), DESC, opts)  # names only
    backend = MujocoBackend(built, DESC)
    m, d = backend.m, backend.d
    backend.reset(np.array(DESC.pose("normal").q), (0, 0, 5.0))
    d.qvel[0:6] = [0.3, -0.2, 0.5, 1.5, -2.0, 0.7]
    ctrl = np.zeros((1, m.nu))
    ctrl[0, :8] = np.linspace(3, 12, 8)
    ctrl[0, 8:] = backend.servo_angles()
    for _ in range(50):
        backend.step(backend.physics_dt, ctrl)
    mujoco.mj_forward(m, d)  # sensors and qacc at the same state
    gyro, acc = backend.imu_truth()
    np.testing.assert_allclose(gyro, d.sensor("gyro").data, atol=1e-12)
    np.testing.assert_allclose(acc, d.sensor("acc").data, atol=1e-9)
