"""The onboard program against a simulated robot unlike its description, in one process on the real bridge
physics (tools/sitl/inprocess.py, lockstep, deterministic): a robot 2 % heavier takes off (it sat at a few cm for
ever), a 1 m hold step with one link 0.3 kg heavier in the simulation settles without overshooting 10 % (a 0.35 m
step diverged), and the attitude error of that heavier link is gone within seconds (it took over 50 s)."""
import numpy as np
import pytest

from flightstack.link.modes import FlightMode
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description
from sim_bridge.model import ModelOptions
from sim_bridge.simulator import SimConfig
from tests.sim_variants import heavier_link
from tools.sitl.inprocess import InProcessSitl


def flying(sim_desc=None, mass_scale=1.0, seed=7):
    desc = load_description()
    reg = ParameterRegistry()
    cfg = SimConfig(rate_hz=float(reg.get("LOOP_RATE_HZ")), model=ModelOptions(mass_scale=mass_scale))
    s = InProcessSitl(desc, reg, cfg, seed=seed, sim_desc=sim_desc)
    c = s.vehicle.commander
    s.run_for(0.5)
    assert c.arm(False).ok
    s.run_for(0.1)
    assert c.takeoff(1.0).ok
    return s, c


def test_a_robot_2_percent_heavier_than_its_description_takes_off():
    s, c = flying(mass_scale=1.02)
    try:
        assert s.run_for(15.0, until=lambda: c.mode == FlightMode.HOVER)
        s.run_for(3.0)
        assert s.frame.ground_truth.cog_position[2] == pytest.approx(c.targets.position[2], abs=0.03)
    finally:
        s.close()


def test_a_1_m_hold_step_with_one_link_heavier_settles_without_overshoot():
    s, c = flying(sim_desc=heavier_link(load_description(), 1, 0.3))
    try:
        assert s.run_for(20.0, until=lambda: c.mode == FlightMode.HOVER)
        s.run_for(4.0)
        att = []
        for _ in range(100):
            s.step()
            att.append(s.vehicle.out.errors[3:].copy())
        # the heavier link's torque is observed and fed forward: no lasting tilt (0.13 rad with the integrator)
        assert np.abs(att).max() < 0.02
        start = s.frame.ground_truth.cog_position.copy()
        step = np.array([1.0, 0.0, 0.0])
        assert c.hold(*(c.targets.position + step), None).ok
        progress, lateral, e_max = [], [], 0.0
        for _ in range(1500):                      # 15 s: the move takes 4.3 s at 0.3 m/s, 0.3 m/s^2
            s.step()
            d = s.frame.ground_truth.cog_position - start
            progress.append(d @ step)
            lateral.append(np.linalg.norm(d - (d @ step) * step))
            e_max = max(e_max, float(np.abs(s.vehicle.out.errors[:3]).max()))
        progress = np.array(progress)
        assert progress.max() < 1.1                 # overshoot below 10 %
        assert abs(progress[-300:] - 1.0).max() < 0.03   # settled
        assert max(lateral) < 0.05 and e_max < 0.1  # never near the 1 m error clamp
    finally:
        s.close()
