"""The telemetry encoders' frame conversions on Python floats (issue 11 item 4) give the values of the numpy forms
they replaced (params.frames), for any quaternion and vector, including non-unit, NaN and too-short inputs."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from flightstack.link.encode import attitude_ned_frd, frd, ned, padded
from params import frames

_f = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)


def _reference(q_enu_flu):
    """attitude_ned_frd as it was written with params.frames (the oracle)."""
    q = np.asarray(padded(q_enu_flu, 4), dtype=float)
    norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or norm < 1e-9:
        return None
    R = frames.rot_enu_flu_to_ned_frd(frames.quat_to_rot(q / norm))
    return frames.rot_to_quat(R), frames.rpy_from_rot(R)


@settings(max_examples=500)
@given(arrays(np.float64, 4, elements=_f))
def test_attitude_ned_frd_is_the_frames_form(q):
    got, ref = attitude_ned_frd(q), _reference(q)
    if ref is None:
        assert got is None
        return
    assert np.array_equal(np.array(got[0]), ref[0]) and np.array_equal(np.array(got[1]), ref[1])


def test_attitude_ned_frd_refuses_what_the_frames_form_refuses():
    for q in ([0.0, 0.0, 0.0, 0.0], [math.nan, 0.0, 0.0, 1.0], [1e-12, 0, 0, 0], []):
        assert attitude_ned_frd(q) is None and _reference(q) is None
    assert attitude_ned_frd([1.0]) is not None      # padded with zeros: the identity, as before
    assert np.array_equal(np.array(attitude_ned_frd([1.0])[0]), _reference([1.0])[0])


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5))
def test_ned_and_frd_are_the_frames_forms(v):
    ref_ned = [float(x) for x in frames.vec_enu_to_ned(padded(v, 3))]
    ref_frd = [float(x) for x in frames.vec_flu_to_frd(padded(v, 3))]
    np.testing.assert_array_equal(ned(v), ref_ned)
    np.testing.assert_array_equal(frd(v), ref_frd)
    assert [math.copysign(1, x) for x in ned(v) if x == 0] == [math.copysign(1, x) for x in ref_ned if x == 0]
