"""A takeoff that rolls the robot over the edge it stands on (TKOFF_TIP_TILT), on the bridge's physics in one process
(tools/sitl/inprocess.py), lockstep: the six-link zig-zag with its CoG 3 cm off its description (ideal world) pivots
about its long axis, whose torque needs an alternating thrust pattern on +-2 cm lever arms; the flight stack
disarms once the pivot passes TKOFF_TIP_TILT and the robot falls back onto the floor instead of going over with its
rotors on (disarmed at 0.72 rad, 0.6 s after the takeoff began; it rises to 0.78 and is back at rest; without the
limit: past 1 rad 0.76 s after the takeoff began, 1.23 rad at most).
The quad with the same offset recovers from its pivot (0.285 rad) and is not aborted (tests/test_sitl_world.py)."""
import math

import numpy as np
import pytest

from flightstack.link.modes import FlightMode
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description
from sim_bridge.simulator import SimConfig
from tests.sim_variants import cog_offset
from tools.sitl.inprocess import InProcessSitl

HEX = "params/robots/dragon_hex.yaml"


def _tilt(R) -> float:
    return math.acos(max(-1.0, min(1.0, float(R[2, 2]))))


def _fly_off_the_floor(limit: float):
    """Arm and take off the hex whose simulated CoG is 3 cm off; 3 s of the truth's tilt and the vehicle's texts."""
    desc = load_description(HEX)
    reg = ParameterRegistry()
    reg.set("TKOFF_TIP_TILT", limit)
    texts = []
    s = InProcessSitl(desc, reg, SimConfig(rate_hz=float(reg.get("LOOP_RATE_HZ")), profile=None), seed=3,
                      sim_desc=cog_offset(desc, [0.03, 0.0, 0.0]))
    try:
        v, c = s.vehicle, s.vehicle.commander
        say = c._say

        def _say(sev, text):
            texts.append((sev, text))
            say(sev, text)
        c._say = _say
        s.run_for(0.5)
        assert c.arm(False).ok
        s.run_for(0.1)
        assert c.takeoff(1.0).ok
        tilts, modes = [], []
        for _ in range(300):
            s.step()
            tilts.append(_tilt(v.cog.R))
            modes.append(c.mode)
        return np.array(tilts), modes, texts, c
    finally:
        s.close()


@pytest.mark.sitl
def test_the_six_link_robot_tipping_at_lift_off_is_disarmed_and_falls_back_onto_the_floor():
    tilts, modes, texts, c = _fly_off_the_floor(0.7)
    k = modes.index(FlightMode.DISARMED)
    assert all(m == FlightMode.TAKEOFF for m in modes[:k])
    assert 0.7 < tilts[k] < 0.75                       # disarmed the tick it passed the limit
    assert c.failsafe == "takeoff tipping"
    assert any(sev == 0 and text.startswith("Failsafe: takeoff tipping over (0.7") and text.endswith("disarming")
               for sev, text in texts)
    assert tilts.max() < 0.9                          # it rises a little further on its momentum, then falls back
    assert tilts[-50:].max() < 0.1                    # resting on the floor again 2.5 s later


@pytest.mark.sitl
def test_without_the_limit_the_same_takeoff_rolls_the_robot_over():
    """The oracle of the test above: TKOFF_TIP_TILT 0 leaves the rotors on and the robot goes past 1 rad."""
    tilts, modes, _, _ = _fly_off_the_floor(0.0)
    assert tilts.max() > 1.0

