"""A healthy robot whose wrench asks one rotor for more than thrust_max (a robot heavier than its description with
its CoG off, at takeoff): the command keeps the clipped rotor at the bound and re-solves the others, instead of
clipping alone (which drops the torque and lift that rotor was to give and, flagged saturated, freezes the
integrators that would learn them). Oracles: the exact wrench of the command (allocation.wrench_residual on the full
model, not the linear map the re-solve uses) and a linear programme over vertical thrusts that decides whether the
wrench is feasible at all."""
import numpy as np
import pytest
from scipy.optimize import linprog

from flightstack.control.controller import Controller, Targets
from flightstack.control.external import ExternalWrench
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description

DT = 0.01


def _controller(method: int = 0):
    desc = load_description()
    reg = ParameterRegistry()
    reg.set("CTRL_METHOD", method)
    c = Controller(desc, reg)
    c.update_model(np.array(desc.pose("normal").q), np.zeros(4), np.zeros(4))
    return desc, c


def _load(c, desc, extra_fraction, torque):
    """The robot `extra_fraction` heavier than its model, the extra weight hanging at link 1's origin, plus a
    torque (world): the pose controller's feed-forward asks the allocation for the wrench that holds it."""
    weight = c.model.mass * desc.gravity
    c.set_external_wrenches([ExternalWrench(0, (0.0, 0.0, 0.0), (0.0, 0.0, -extra_fraction * weight), torque)])
    cs = c.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    return c.step(cs, Targets.hold(cs.position), DT, integrate=False)


def _vertical_lp_feasible(c, desc, w) -> bool:
    """Whether (f_z, tau_x, tau_y) of w is reachable with vertical thrusts in [thrust_min, thrust_max].

    Sufficient for the vectored problem, whose horizontal force and yaw torque here are zero.
    """
    m = c.model
    p = (m.rotor_p_root - m.cog_root) @ m.R_des.T
    A = np.vstack([np.ones(m.n), p[:, 1], -p[:, 0]])
    r = linprog(np.zeros(m.n), A_eq=A, b_eq=np.array([w[2], w[3], w[4]]),
                bounds=[(desc.rotor.thrust_min, desc.rotor.thrust_max)] * m.n, method="highs")
    return r.status == 0


@pytest.mark.parametrize("method", [0, 1])
def test_a_feasible_wrench_beyond_one_rotors_bound_is_met_with_that_rotor_at_the_bound(method):
    desc, c = _controller(method)
    out = _load(c, desc, 0.2, (1.9, 1.9, 0.0))
    assert _vertical_lp_feasible(c, desc, out.w_des)          # the oracle: the wrench can be given
    assert out.branch & 16                                    # the two-stage command hit the bound ...
    assert np.all(out.thrust <= desc.rotor.thrust_max + 1e-9)
    assert float(out.thrust.max()) == pytest.approx(desc.rotor.thrust_max)
    # ... and the re-solved command gives the wrench (exact model; clipping alone left 3.2 N / Nm of it out)
    assert out.residual < 0.05, out.residual
    assert not out.saturated                                  # so the integrators keep learning
    assert c.collective_fraction == 1.0


def test_an_infeasible_wrench_keeps_the_attitude_and_gives_up_lift_and_stays_flagged():
    desc, c = _controller()
    out = _load(c, desc, 0.2, (0.0, -2.7, 0.0))
    assert not _vertical_lp_feasible(c, desc, out.w_des)
    assert out.saturated                                      # integrators frozen: the bound is real
    assert np.all(out.thrust <= desc.rotor.thrust_max + 1e-9)
    assert 0.5 < c.collective_fraction < 1.0
    # what is missing is lift: the torque about the CoG is given (the residual is the collective given up)
    given_up = (1.0 - c.collective_fraction) * out.w_des[2]
    assert out.residual == pytest.approx(given_up, abs=desc.rotor.thrust_min + 0.05)


def test_below_the_bound_nothing_changes():
    desc, c = _controller()
    out = _load(c, desc, 0.2, (0.0, 0.0, 0.0))
    assert not out.saturated and not out.branch & 16 and out.residual < 1e-6
    assert float(out.thrust.max()) < desc.rotor.thrust_max


@pytest.mark.parametrize("torque", [9.0, 12.0, 20.0])
def test_the_lift_fraction_reported_is_the_final_commands_own(torque):
    """collective_fraction (the vehicle's 'Thrust: the rotors give NN % of the lift asked') is the {CoG} z force
    of the final command per the z force asked. Oracle: the command's thrust directions on the model,
    R_des R_{L_i} R_x(phi_i) R_y(theta_i) e_z. At 12 and 20 Nm no lift fraction fits the torque (the command is
    the unsolved one, which still lifts 67-98 %): the bisection's 0 was reported before."""
    from params.frames import rot_from_rpy
    desc, c = _controller()
    out = _load(c, desc, 0.2, (0.0, -torque, 0.0))
    m = c.model
    ez = np.array([0.0, 0.0, 1.0])
    lift = sum(out.thrust[i] * (m.R_des @ m.link_R_root[i] @ rot_from_rpy(out.phi[i], 0.0, 0.0)
                                @ rot_from_rpy(0.0, out.theta[i], 0.0) @ ez)[2] for i in range(m.n))
    assert out.saturated
    assert c.collective_fraction == pytest.approx(min(1.0, lift / out.w_des[2]), abs=1e-9)
    assert c.collective_fraction > 0.5
