"""ENU/FLU <-> NED/FRD conversions against hand-computed cases and round trips."""
import numpy as np
from hypothesis import given, strategies as st

from params import frames


def test_vector_swap_closed_form():
    assert np.allclose(frames.vec_enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.allclose(frames.vec_flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])


def test_level_body_facing_east_has_ned_yaw_90deg():
    # FLU body x along ENU x (east): identity in ENU/FLU; in NED/FRD the nose points east = yaw +90 deg.
    R = frames.rot_enu_flu_to_ned_frd(np.eye(3))
    assert np.allclose(frames.rpy_from_rot(R), [0.0, 0.0, np.pi / 2])


def test_enu_yaw_left_is_ned_yaw_right():
    R_enu = frames.rot_from_rpy(0.0, 0.0, 0.3)  # nose turned 0.3 rad towards north
    assert np.allclose(frames.rpy_from_rot(frames.rot_enu_flu_to_ned_frd(R_enu)), [0.0, 0.0, np.pi / 2 - 0.3])


angles = st.floats(-3.0, 3.0)


@given(angles, st.floats(-1.5, 1.5), angles)
def test_quaternion_round_trip(r, p, y):
    R = frames.rot_from_rpy(r, p, y)
    q = frames.rot_to_quat(R)
    assert np.allclose(frames.quat_to_rot(q), R, atol=1e-12)
    back = frames.quat_ned_frd_to_enu_flu(frames.quat_enu_flu_to_ned_frd(q))
    assert np.allclose(frames.quat_to_rot(back), R, atol=1e-12)
    # a body-frame vector maps to the same physical world vector in both conventions
    v = np.array([0.3, -0.2, 0.9])
    w_enu = R @ v
    w_ned = frames.rot_enu_flu_to_ned_frd(R) @ frames.vec_flu_to_frd(v)
    assert np.allclose(frames.vec_ned_to_enu(w_ned), w_enu, atol=1e-12)
    assert np.allclose(frames.rpy_from_rot(R), [r, p, y], atol=1e-9)
