"""The `hatch` scene (paper 5.3.2, Fig. 19): the plate rests at its two edges on raised frames, open underneath,
and slides along them with the paper's 3.5 N friction; the robot can fly under it."""
import mujoco
import numpy as np
import pytest

from params.robot_description import load_description
from sim_bridge.events import EventError, SimEvent, check_event
from sim_bridge.scenes import SceneOptions, add_scene
from sim_bridge.simulator import SimConfig, Simulator

DESC = load_description()
QUIET = dict(thrust_noise=0.0, noise_scale=0.0)


def _scene(**kw):
    spec = mujoco.MjSpec()
    info = add_scene(spec, "hatch", SceneOptions(**kw))
    return spec.compile(), info


def test_the_plate_rests_on_the_frames_at_the_hatch_height():
    o = SceneOptions()
    m, info = _scene()
    d = mujoco.MjData(m)
    for _ in range(1000):
        mujoco.mj_step(m, d)
    adr = m.jnt_qposadr[m.body("plate").jntadr[0]]
    z_centre = o.hatch_height + 0.5 * o.plate_thickness
    assert d.qpos[adr + 2] == pytest.approx(z_centre, abs=1e-3)     # resting, not fallen through
    assert np.allclose(d.qpos[adr:adr + 2], [0.0, -0.75], atol=1e-4)
    assert info.name == "hatch" and info.plate_body == "plate"


def test_nothing_of_the_world_is_under_the_plate_between_the_frames():
    """A ray cast up from the floor anywhere between the rails and across the travel hits the plate first."""
    o = SceneOptions()
    m, _ = _scene()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    plate_geom = m.geom("plate").id
    half, w = 0.5 * o.plate_width, o.frame_rail_width
    gid = np.array([-1], dtype=np.int32)
    for x in np.linspace(-(half - w) + 0.01, half - w - 0.01, 7):
        for y in np.linspace(-0.75 - half + 0.01, -0.75 + half - 0.01, 7):
            dist = mujoco.mj_ray(m, d, np.array([x, y, 0.01]), np.array([0.0, 0.0, 1.0]), None, 1, -1, gid)
            assert gid[0] == plate_geom and dist == pytest.approx(o.hatch_height - 0.01, abs=1e-6)


@pytest.mark.parametrize("push", [6.0, 8.0])
def test_the_plate_slides_along_the_frames_with_coulomb_friction(push):
    """a = (F - f_fric) / m along the rails (-y) with the scene's 3.5 N friction (paper 5.3)."""
    opts = SceneOptions(object_position=(3.0, 0.0, 0.0))
    sim = Simulator(DESC, "hatch", SimConfig(scene=opts, **QUIET),
                    events=(SimEvent(0.5, "push_plate", (0.0, -push, 1.0)),))
    t, y = [], []
    for _ in range(90):
        f = sim.step(None)
        t.append(f.time_s)
        y.append(sim.backend.object_poses()[0][1][1])
    t, y = np.array(t), np.array(y)
    assert np.all(np.abs(y[t <= 0.5]) < 1e-4)
    sel = t > 0.55
    accel = -2.0 * np.polyfit(t[sel], y[sel], 2)[0]
    assert accel == pytest.approx((push - opts.plate_friction_force) / opts.plate_mass, rel=0.05)


def test_bad_hatch_options_are_refused():
    with pytest.raises(ValueError, match="hatch_height"):
        SceneOptions(hatch_height=-1.0)
    with pytest.raises(ValueError, match="must exceed the rail height"):
        _scene(hatch_height=0.04)
    with pytest.raises(EventError, match="plate scene"):
        check_event("push_plate", (), 4, 11, "empty")
    check_event("push_plate", (), 4, 11, "hatch")       # accepted in the hatch scene


def test_the_plate_slides_on_the_rails_with_its_friction_and_the_ball_grips_with_the_robots():
    """Contact coefficients MuJoCo uses: plate-rail = the plate's mu (3.5 N / m g), ball-plate = the robot geoms'
    (MuJoCo's default 1.0; the larger of the two is taken without priority)."""
    o = SceneOptions()
    spec = mujoco.MjSpec()
    add_scene(spec, "hatch", o)
    from sim_bridge.collision import ROBOT_CONAFFINITY, ROBOT_CONTYPE
    hand = spec.worldbody.add_body()
    hand.name, hand.mocap, hand.pos = "ball", True, [0.0, -0.45, o.hatch_height - 0.029]
    g = hand.add_geom()
    g.name, g.type, g.size = "ball", mujoco.mjtGeom.mjGEOM_SPHERE, [0.03, 0, 0]
    g.contype, g.conaffinity, g.condim = ROBOT_CONTYPE, ROBOT_CONAFFINITY, 3
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mu = o.plate_friction_force / (o.plate_mass * -m.opt.gravity[2])     # the scene's own g
    pairs = {frozenset((m.geom(c.geom1).name, m.geom(c.geom2).name)): c.friction[0] for c in d.contact[:d.ncon]}
    assert pairs[frozenset(("plate", "ball"))] == pytest.approx(1.0)
    rails = [f for k, f in pairs.items() if "plate" in k and any(n.startswith("hatch_rail") for n in k)]
    assert len(rails) >= 2 and all(f == pytest.approx(mu) for f in rails)


def _hold_slip(elliptic: bool) -> tuple[float, float]:
    """A 6 cm ball (free to translate, not to roll, like the robot's on its link) pressed up against the plate's
    bottom 5 cm inside its -y edge with 5 N (f_eta, sec. 5.3.2) and pulled along the rails with 2 N
    (|f_t| / f_n = 0.4 < mu = 1; above the rails' 0.36 x 4.8 N): (its slip relative to the plate over 1.2 s after
    0.3 s of settling, the plate's y at the end)."""
    from sim_bridge.collision import ROBOT_CONAFFINITY, ROBOT_CONTYPE
    o = SceneOptions(grasp_elliptic_cone=elliptic)
    spec = mujoco.MjSpec()
    add_scene(spec, "hatch", o)
    ball = spec.worldbody.add_body()
    ball.name, ball.pos = "ball", [0.0, -1.1, o.hatch_height - 0.03]
    for axis in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
        j = ball.add_joint()
        j.type, j.axis = mujoco.mjtJoint.mjJNT_SLIDE, list(axis)
    g = ball.add_geom()
    g.name, g.type, g.size, g.mass = "ball", mujoco.mjtGeom.mjGEOM_SPHERE, [0.03, 0, 0], 0.3
    g.contype, g.conaffinity, g.condim = ROBOT_CONTYPE, ROBOT_CONAFFINITY, 3
    m = spec.compile()
    assert m.opt.cone == (mujoco.mjtCone.mjCONE_ELLIPTIC if elliptic else mujoco.mjtCone.mjCONE_PYRAMIDAL)
    d = mujoco.MjData(m)
    b, p = m.body("ball").id, m.body("plate").id
    weight = m.body_mass[b] * -m.opt.gravity[2]
    rel = []
    for _ in range(int(1.5 / m.opt.timestep)):
        d.xfrc_applied[b, :3] = [0.0, -2.0, weight + 5.0]
        mujoco.mj_step(m, d)
        rel.append(d.xpos[b, 1] - d.xpos[p, 1])
    return abs(rel[-1] - rel[int(0.3 / m.opt.timestep)]), float(d.xpos[p, 1])


def test_a_ball_pulling_below_the_friction_limit_holds_the_plate():
    """With the hatch's elliptic cone and impratio 10 the ball drags the plate along the rails and slips less than
    1 mm on it; with MuJoCo's default pyramidal cone (impratio 1) the same hold creeps over ten times as far (the
    defect the option removes: in SITL the ball crept 5 cm off the plate's edge during the 0.6 m pull)."""
    slip, y_plate = _hold_slip(True)
    assert y_plate < -0.76 and slip < 0.001
    creep, _ = _hold_slip(False)
    assert creep > 10 * slip and creep > 0.005
