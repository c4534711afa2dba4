"""The sync window on Python floats (issue 11 item 4) gives the numbers of the numpy forms it replaced, bit for
bit: the truth rotation against params.rotation.quat_to_rot, the window's sums against the numpy accumulation
(the scenario reports do not change)."""
import numpy as np
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from flightstack.runtime import sync as S
from flightstack.runtime.sync import truth_rotation
from params.rotation import quat_to_rot

_q = arrays(np.float64, 4, elements=st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)).filter(
    lambda q: float(np.dot(q, q)) > 1e-6)


@given(_q)
def test_truth_rotation_is_quat_to_rot_bit_for_bit(q):
    assert np.array_equal(truth_rotation(q), quat_to_rot(q))
    assert np.array_equal(truth_rotation(q.tolist()), quat_to_rot(q))


class _NumpyWindow:
    """WindowStats as it was written, accumulating into the numpy array (the oracle)."""

    def __init__(self):
        self.data = np.zeros(S.DATA_LEN)

    def add_roll_rates(self, phi_rate):
        n = len(phi_rate)
        if n:
            self.data[S.W_PHI_RATE2] += float(np.dot(phi_rate, phi_rate)) / n
            self.data[S.W_PHI_TICKS] += 1.0

    def add_control(self, errors, saturated):
        d = self.data
        d[S.W_TICKS] += 1.0
        for k in range(3):
            e = errors[k]
            d[S.W_ER2 + k] += e * e
            a = abs(e)
            if a > d[S.W_ER_MAX + k]:
                d[S.W_ER_MAX + k] = a
            e = errors[3 + k]
            d[S.W_EATT2 + k] += e * e
            a = abs(e)
            if a > d[S.W_EATT_MAX]:
                d[S.W_EATT_MAX] = a
        if saturated:
            d[S.W_SATURATED] += 1.0

    def add_truth(self, e_pos, e_att, tilt):
        d = self.data
        d[S.W_GT_TICKS] += 1.0
        for k in range(3):
            e = e_pos[k]
            d[S.W_GT_ER2 + k] += e * e
            a = abs(e)
            if a > d[S.W_GT_ER_MAX + k]:
                d[S.W_GT_ER_MAX + k] = a
            e = e_att[k]
            d[S.W_GT_EATT2 + k] += e * e
            a = abs(e)
            if a > d[S.W_GT_EATT_MAX]:
                d[S.W_GT_EATT_MAX] = a
        if tilt > d[S.W_GT_TILT_MAX]:
            d[S.W_GT_TILT_MAX] = tilt

    def add_truth_height(self, z, vz):
        d = self.data
        if vz < d[S.W_GT_VZ_MIN]:
            d[S.W_GT_VZ_MIN] = vz
        if d[S.W_GT_TICKS] <= 1.0 or z < d[S.W_GT_Z_MIN]:
            d[S.W_GT_Z_MIN] = z


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 40), st.booleans())
def test_window_sums_are_the_numpy_accumulation_bit_for_bit(seed, ticks, with_truth):
    """Random windows (errors, saturation, truth, heights, roll rates, markers filling the other slots, resets):
    the same `data` as the numpy accumulation, bit for bit."""
    rng = np.random.default_rng(seed)
    w, ref = S.WindowStats(), _NumpyWindow()
    for k in range(ticks):
        errors = rng.normal(0.0, 0.1, 6)
        sat = bool(rng.random() < 0.2)
        w.add_control(errors, sat)
        ref.add_control(errors, sat)
        rates = rng.normal(0.0, 1.0, int(rng.integers(0, 7)))
        w.add_roll_rates(rates)
        ref.add_roll_rates(rates)
        if with_truth:
            e_pos, e_att, tilt = rng.normal(0, 0.05, 3), rng.normal(0, 0.05, 3), float(rng.random())
            w.add_truth(e_pos, e_att, tilt)
            ref.add_truth(e_pos, e_att, tilt)
            z, vz = rng.normal(1.0, 0.5, 2).tolist()
            w.add_truth_height(z, vz)
            ref.add_truth_height(z, vz)
        if k % 7 == 6:             # a marker: the vehicle's slots, the comparison, the reset
            for d in (w.data, ref.data):
                d[S.W_MODE], d[S.W_COG:S.W_COG + 3], d[S.W_Q:S.W_Q + 4] = 5.0, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3, 0.4)
            assert np.array_equal(w.data, ref.data)
            w.reset()
            ref.data[:] = 0.0
    assert np.array_equal(w.data, ref.data)
