"""The bottom contact's planning pieces (paper sec. 5.3.2): the step limit that keeps eq 170's direction
(planner.limit_step, against a per-component oracle and its own invariants), the rod points under the plate's
frames and their Jacobian rows (against finite differences), the ceiling rows of eq 174 in the QP (against the
scipy reference and the unconstrained solution), and the sequence's bottom-contact settings."""
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.manipulation import feedback as fb
from flightstack.manipulation.config import ManipulationConfig
from flightstack.manipulation.planner import limit_step
from flightstack.manipulation.qp import solve_qp
from flightstack.manipulation.whole_body import Configuration, WholeBodyModel, build_step_qp, plan_step, rotation_exp
from flightstack.parameters import ParameterRegistry
from flightstack.runtime.manipulate_sequence import DONE, MOVE, ManipulateSequence
from params.robot_description import chain_description, load_description
from tests.test_manip_planner import scipy_reference

QUAD = load_description()
WB = WholeBodyModel(QUAD)
CFG = ManipulationConfig.from_registry(ParameterRegistry(), QUAD)
NORMAL = np.array([0, math.pi / 2, 0, math.pi / 2, 0, math.pi / 2])
N1, N2 = fb.travel_directions([0.0, -0.75], [0.0, -1.35])
hyp = settings(max_examples=40, deadline=None, derandomize=True)
comp = st.floats(-0.5, 0.5, allow_nan=False)


@hyp
@given(comp, comp, comp, st.floats(0.001, 0.1))
def test_limit_step_per_component_is_the_clip_of_each_component(a, b, c, step):
    ask = a * N1 + b * N2 + c * fb.E_Z
    out = limit_step(ask, N1, N2, step)
    oracle = np.clip([a, b, c], -step, step)
    assert np.allclose([out @ N1, out @ N2, out @ fb.E_Z], oracle, atol=1e-12)


@hyp
@given(comp, comp, comp, st.floats(0.001, 0.1))
def test_limit_step_keeping_the_direction_scales_the_horizontal_part_as_a_whole(a, b, c, step):
    ask = a * N1 + b * N2 + c * fb.E_Z
    out = limit_step(ask, N1, N2, step, keep_direction=True)
    s1, s2, sz = out @ N1, out @ N2, out @ fb.E_Z
    assert max(abs(s1), abs(s2)) <= step + 1e-12
    assert math.isclose(sz, float(np.clip(c, -step, step)), abs_tol=1e-12)
    # same direction (cross product zero, same sense), and unchanged when already short enough
    assert abs(s1 * b - s2 * a) <= 1e-12 and s1 * a >= 0 and s2 * b >= 0
    if max(abs(a), abs(b)) <= step:
        assert np.allclose([s1, s2], [a, b], atol=1e-12)
    else:
        assert math.isclose(max(abs(s1), abs(s2)), step, rel_tol=1e-9)


def test_limit_step_keeps_eq_170s_ratio_where_the_clip_does_not():
    # e_r saturated at 0.32 m, e_psi 0.05 rad with k_psi 1: n_2 : n_1 = 0.05 : 0.32 (eq 170)
    delta_r = fb.end_effector_step(0.6, 0.05, N1, N2, 0.32, 0.5, 1.0)
    kept = limit_step(delta_r, N1, N2, 0.005, keep_direction=True)
    clipped = limit_step(delta_r, N1, N2, 0.005)
    assert math.isclose((kept @ N2) / (kept @ N1), 0.05 / 0.32, rel_tol=1e-9)
    assert math.isclose((clipped @ N2) / (clipped @ N1), 1.0, rel_tol=1e-9)


def test_limit_step_refuses_bad_input():
    with pytest.raises(ValueError):
        limit_step([0.0, float("nan"), 0.0], N1, N2, 0.01)
    with pytest.raises(ValueError):
        limit_step([0.0, 0.0, 0.0], N1, N2, -0.01)


@pytest.mark.parametrize("desc", [QUAD, chain_description(6)], ids=["quad", "hex"])
def test_rod_point_rows_against_finite_differences(desc):
    wb = WholeBodyModel(desc)
    rng = np.random.default_rng(5)
    for _ in range(3):
        xi = Configuration.make(rotation_exp(rng.uniform(-0.4, 0.4, 3)), rng.uniform(-1, 1, 3),
                                rng.uniform(-1.2, 1.2, desc.n_joints))
        P, rows = wb.rod_points(xi)
        assert P.shape == (2 * (desc.n_links - 1), 3) and rows.shape == (len(P), xi.size)
        h = 1e-6
        for k in range(xi.size):
            e = np.zeros(xi.size)
            e[k] = h
            fd = (wb.rod_points(xi.retract(e))[0][:, 2] - wb.rod_points(xi.retract(-e))[0][:, 2]) / (2 * h)
            assert np.allclose(rows[:, k], fd, atol=1e-7)


def test_rod_points_are_the_collision_capsule_ends_of_every_link_but_the_end_effectors():
    xi = Configuration.make(np.eye(3), [0.0, 0.0, 1.0], NORMAL)
    P, _ = WB.rod_points(xi)
    m = WB._at(NORMAL)
    expect = [m.point_root(i, (end, 0.0, 0.0)) + [0.0, 0.0, 1.0]
              for i, link in enumerate(QUAD.links) if i != WB.ee_link for end in (0.0, link.length)]
    assert np.allclose(P, expect)


def test_the_ceiling_rows_hold_the_body_down_while_the_end_effector_rises():
    """Asked 5 cm up with the rods 1 cm under a ceiling: without it the QP lifts the whole robot; with it the
    rods stay under it (to first order: the rows of eq 174) and the end effector still rises by the joints and
    the root's tilt; the solution matches the scipy reference of the same problem."""
    xi = Configuration.make(np.eye(3), [0.0, 0.0, 1.0], NORMAL)
    P, rows = WB.rod_points(xi)
    ceiling = float(P[:, 2].max()) + 0.01
    ask = np.array([0.0, 0.0, 0.05])
    free = plan_step(WB, xi, ask, np.zeros(3), CFG)
    cfg = dataclasses.replace(CFG, ceiling=ceiling)
    prob, _, _ = build_step_qp(WB, xi, ask, np.zeros(3), cfg)
    r = solve_qp(prob)
    assert r.ok
    # the ceiling rows have no lower side: 10 m below is the same set for a step of millimetres (SLSQP takes no inf)
    finite = dataclasses.replace(prob, l=np.where(np.isfinite(prob.l), prob.l, -10.0))
    assert np.allclose(r.x, scipy_reference(finite), atol=1e-6)
    assert np.any(P[:, 2] + rows @ free.dxi > ceiling + 1e-4)          # the unbounded step goes through it
    held = plan_step(WB, xi, ask, np.zeros(3), cfg)
    assert held.ok and np.all(P[:, 2] + rows @ held.dxi <= ceiling + 1e-7)
    assert WB.ee_position(held.xi)[2] - WB.ee_position(xi)[2] > 0.005


def test_a_rod_above_the_ceiling_is_not_planned_higher():
    xi = Configuration.make(np.eye(3), [0.0, 0.0, 1.0], NORMAL)
    P, rows = WB.rod_points(xi)
    cfg = dataclasses.replace(CFG, ceiling=float(P[:, 2].min()) - 0.02)
    step = plan_step(WB, xi, np.array([0.0, 0.0, 0.05]), np.zeros(3), cfg)
    assert step.ok and np.all(rows @ step.dxi <= 1e-7)


@hyp
@given(st.floats(0.0, 50.0), st.floats(0.01, 20.0), st.floats(0.0, 300.0))
def test_unloaded_friction_is_coulomb_on_the_load_left(f_fric, mass, lift):
    g = 9.80665
    mu = f_fric / (mass * g)                               # the coefficient the measured friction implies
    assert fb.unloaded_friction(f_fric, mass, g, lift) == pytest.approx(mu * max(0.0, mass * g - lift), abs=1e-9)


def test_unloaded_friction_of_the_paper_plate_and_bad_input():
    # sec. 5.3 / 5.3.2: 3.5 N for the 1 kg plate; 5 N pressed up leaves 4.81 N on the frames
    assert fb.unloaded_friction(3.5, 1.0, 9.80665, 5.0) == pytest.approx(3.5 * (1 - 5.0 / 9.80665))
    with pytest.raises(ValueError):
        fb.unloaded_friction(3.5, 0.0, 9.80665, 5.0)
    with pytest.raises(ValueError):
        fb.unloaded_friction(3.5, 1.0, 9.80665, -1.0)


def test_bottom_parameters_and_the_z_integral_hold():
    reg = ParameterRegistry()
    assert reg.get("MANIP_EDGE_MRG") == 0.05 and reg.get("MANIP_LIFT") == 0.01 and reg.get("MANIP_CEIL_GAP") == 0.1
    assert reg.get("MANIP_OBJ_MASS") == 1.0

    class _Cmd:
        registry = reg
    seq = ManipulateSequence(_Cmd())
    seq.style, seq.phase = "bottom", MOVE
    assert seq.hold_z_integral
    seq.style = "side"
    assert not seq.hold_z_integral


@pytest.fixture(scope="module")
def bottom_flight():
    """Lockstep in-process SITL (ideal world, `hatch` scene, seed 0): take off under the plate's side, manipulate it
    from below 0.6 m along -y (sec. 5.3.2, f_eta 5 N) to the end of the sequence; the truth of the plate, the ball's
    contact force and every robot contact with the frames recorded each tick."""
    import mujoco

    from flightstack.link.api import MAV_RESULT_ACCEPTED
    from flightstack.link.modes import FlightMode
    from sim_bridge.scenes import SceneOptions
    from sim_bridge.simulator import SimConfig
    from tools.sitl.inprocess import InProcessSitl
    reg = ParameterRegistry()
    reg.set("MANIP_F_ETA", 5.0)
    cfg = SimConfig(rate_hz=float(reg.get("LOOP_RATE_HZ")), scene=SceneOptions(object_position=(0.0, -0.75, 0.0)))
    s = InProcessSitl(QUAD, reg, cfg, scene="hatch")
    c = s.vehicle.commander
    m, d = s.sim.backend.m, s.sim.backend.d
    ball, plate = m.geom("tail_ball").id, m.body("plate").id
    frames = {g for g in range(m.ngeom) if (m.geom(g).name or "").startswith("hatch_")}
    robot_root = m.body(QUAD.links[0].name).id
    texts = []
    say = c._say
    c._say = lambda sev, text: (texts.append(text), say(sev, text))
    s.run_for(3.0)
    assert c.arm(False).result == MAV_RESULT_ACCEPTED and c.takeoff(1.0).result == MAV_RESULT_ACCEPTED
    assert s.run_for(20.0, until=lambda: c.mode == FlightMode.HOVER)
    s.run_for(3.0)
    p0 = c.inputs.objects["plate"].position.copy()
    goal = (p0[0], p0[1] - 0.6)
    assert c.manipulate(True, goal, 0.0, 1).result == MAV_RESULT_ACCEPTED
    f6 = np.zeros(6)
    rec = dict(press=[], frame_hits=0, yaw=[], q=[])

    def watch():
        from sim_bridge.model import body_in_subtree
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            if c.manip.phase == MOVE and ball in (g1, g2) and plate in (m.geom_bodyid[g1], m.geom_bodyid[g2]):
                mujoco.mj_contactForce(m, d, i, f6)
                rec["press"].append(f6[0])
            for a, b in ((g1, g2), (g2, g1)):
                if a in frames and body_in_subtree(m, int(m.geom_bodyid[b]), robot_root):
                    rec["frame_hits"] += 1
        qw = d.xquat[plate]
        rec["yaw"].append(math.atan2(2 * (qw[0] * qw[3] + qw[1] * qw[2]), 1 - 2 * (qw[2] ** 2 + qw[3] ** 2)))
        rec["q"].append(c.q_cmd.copy())
        return c.manip.phase in (0, 5)
    s.run_for(60.0, until=watch)
    rec.update(phase=c.manip.phase, lost=c.manip.contact_lost, texts=texts, goal=np.array(goal),
               plate=d.xpos[plate].copy())
    s.close()
    return rec


def test_the_plate_is_pulled_to_its_goal_from_below_at_its_yaw(bottom_flight):
    f = bottom_flight
    assert f["phase"] == DONE and f["lost"] == 0, f["texts"][-3:]
    assert abs(f["plate"][1] - f["goal"][1]) <= 0.05                 # along n_1 = -y
    assert abs(f["yaw"][-1]) <= 0.03                                  # Table 3's bound (paper 0.02)
    assert abs(f["plate"][2] - 1.225) < 0.01                          # still on its frames


def test_the_body_never_touches_the_frames_and_the_press_is_f_eta(bottom_flight):
    f = bottom_flight
    assert f["frame_hits"] == 0
    press = np.array(f["press"])
    # the ball carries the plate's lifted leading end: about half its weight (sec. 5.3.2: f_eta = 10/2 N), once
    # the 2 s ramp of eq 177 is through (the median over the move)
    assert 3.5 < float(np.median(press)) < 6.5


def test_the_bottom_flight_never_commands_a_joint_past_its_range_or_speed(bottom_flight):
    q = np.array(bottom_flight["q"])
    assert np.all(q >= CFG.joint_lower) and np.all(q <= CFG.joint_upper)
    assert np.max(np.abs(np.diff(q, axis=0))) <= CFG.joint_v_max * CFG.dt + 1e-12
