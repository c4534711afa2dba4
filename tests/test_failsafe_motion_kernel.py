"""Failsafes._motion's compiled form (failsafe_kernels.motion_figures, issue 11 item 4) against its Python form
(the previous _motion, below): the same height, tilt, rate and speed bits on random states, with and without a
home, NaN and out-of-range R[2, 2], signed zeros and magnitudes from 1e-8 to 1e4; other inputs (lists, float32)
take the Python form."""
import math
from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings, strategies as st

from flightstack.runtime.failsafe import Failsafes


def previous_motion(inp, home):
    height = float(inp.cog_position[2] - home[2]) if home is not None else 0.0
    R = inp.cog_R
    tilt = math.acos(max(-1.0, min(1.0, float(R[2, 2]))))
    om, vel = np.asarray(inp.cog_omega, dtype=float), np.asarray(inp.cog_velocity, dtype=float)
    return height, tilt, math.sqrt(float(om.dot(om))), math.sqrt(float(vel.dot(vel)))


def _bits(t):
    return np.array(t, dtype=float).tobytes()


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(-8, 4), st.sampled_from(["rot", "nan", "above", "below", "zero"]),
       st.booleans())
def test_compiled_motion_is_the_python_form_bit_for_bit(seed, log_scale, r22, with_home):
    rng = np.random.default_rng(seed)
    s = 10.0 ** log_scale
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    R[2, 2] = {"rot": R[2, 2], "nan": math.nan, "above": 1.0 + 1e-12, "below": -1.0 - 1e-12, "zero": -0.0}[r22]
    om, vel = rng.normal(0, s, 3), rng.normal(0, s, 3)
    if rng.random() < 0.2:
        om[rng.integers(3)] = -0.0
    inp = SimpleNamespace(cog_position=rng.normal(0, 3, 3), cog_R=R, cog_omega=om, cog_velocity=vel)
    home = rng.normal(0, 1, 3) if with_home else None
    got, ref = Failsafes._motion(inp, home), previous_motion(inp, home)
    assert _bits(got) == _bits(ref)
    assert all(type(v) is float for v in got)


def test_other_inputs_take_the_python_form():
    inp = SimpleNamespace(cog_position=[0.0, 0.0, 1.5], cog_R=np.eye(3).tolist(), cog_omega=(0.1, 0.2, 0.3),
                          cog_velocity=np.array([0.1, 0.0, 0.2], dtype=np.float32))
    inp.cog_R = np.array(inp.cog_R)
    for home in (None, [0.0, 0.0, 0.5], np.array([0.0, 0.0, 0.5])):
        assert _bits(Failsafes._motion(inp, home)) == _bits(previous_motion(inp, home))
