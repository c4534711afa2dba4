"""The estimator's tick glue (issue 11 item 4): one flat sample row and replay.step_rows against the previous
form (a row array per sample kind and replay.step_batch, the RootState built from slices of the output), bit for
bit on every array of the filter, the status counts and every field of the state."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import flightstack  # noqa: F401  (sets NUMBA_CACHE_DIR)
from flightstack.estimation import RootStateEstimator, kernels as K, replay as Rp
from hal.types import ImuSample, MocapSample, SensorFrame
from tests.test_estimation_root_state import DESC, simulate

FIELDS = ("position", "velocity", "rotation", "quaternion", "angular_velocity", "position_std", "velocity_std",
          "gyro_bias", "accel_bias")


class PreviousStep:
    """The estimator's step before the flat row: nested rows per sample kind, step_batch, RootState's fields as
    slices of a copy of the output, health in Python (estimator.py at 037eaba)."""

    def __init__(self, est: RootStateEstimator):
        self.e = est
        self.imu_counts = np.zeros(3, dtype=np.int64)
        self.mocap_counts = np.zeros(8, dtype=np.int64)

    def step(self, frame):
        e = self.e
        imu = np.array([[s.t, *s.gyro.tolist(), *s.accel.tolist()] for s in frame.imu], dtype=float).reshape(-1, 7)
        moc = np.array([[s.t_taken, *s.position.tolist(), *s.quaternion.tolist()] for s in frame.mocap],
                       dtype=float).reshape(-1, 8)
        Rp.step_batch(e.hist, e.snap, e.meta, e.fmeta, e.prm, imu, moc, self.imu_counts, self.mocap_counts, e._out)
        init = bool(e.meta[K.M_INIT])
        o = e._out
        if not init:
            o[:Rp.OUT_T_IMU] = 0.0
            o[Rp.OUT_T] = o[Rp.OUT_T_IMU]
            o[Rp.OUT_PSTD:Rp.OUT_VSTD + 3] = math.inf
            o[Rp.OUT_Q] = 1.0
            o[Rp.OUT_R:Rp.OUT_R + 9:4] = 1.0
        c = o.copy()
        t = float(c[Rp.OUT_T])
        now = frame.t
        imu_ok = now - float(c[Rp.OUT_T_IMU]) <= e.imu_timeout
        mocap_ok = init and now - float(c[Rp.OUT_T_MOCAP]) <= e.mocap_timeout
        fields = dict(position=c[Rp.OUT_P:Rp.OUT_P + 3], velocity=c[Rp.OUT_V:Rp.OUT_V + 3],
                      rotation=c[Rp.OUT_R:Rp.OUT_R + 9].reshape(3, 3), quaternion=c[Rp.OUT_Q:Rp.OUT_Q + 4],
                      angular_velocity=c[Rp.OUT_W:Rp.OUT_W + 3], position_std=c[Rp.OUT_PSTD:Rp.OUT_PSTD + 3],
                      velocity_std=c[Rp.OUT_VSTD:Rp.OUT_VSTD + 3], gyro_bias=c[Rp.OUT_BG:Rp.OUT_BG + 3],
                      accel_bias=c[Rp.OUT_BA:Rp.OUT_BA + 3])
        return t, fields, (init, bool(imu_ok), bool(mocap_ok), bool(init and imu_ok and mocap_ok))


def _perturbed(frames, rng, p_nan: float, p_swap: float, p_empty: float, jump_at: int):
    """Frames with faults a real link delivers: non-finite values, samples out of order, empty frames, a jump."""
    out = []
    for k, f in enumerate(frames):
        imu = list(f.imu)
        moc = list(f.mocap)
        if rng.random() < p_swap and len(imu) > 1:
            imu[0], imu[1] = imu[1], imu[0]
        if rng.random() < p_nan and imu:
            s = imu[0]
            g = s.gyro.copy()
            g[rng.integers(3)] = math.nan
            imu[0] = ImuSample(s.t, g, s.accel)
        if rng.random() < p_nan and moc:
            s = moc[0]
            moc[0] = MocapSample(s.t_taken, s.position, np.array([math.nan, 0.0, 0.0, 1.0]))
        if k >= jump_at and moc:
            moc = [MocapSample(s.t_taken, s.position + np.array([0.5, 0.0, 0.0]), s.quaternion) for s in moc]
        if rng.random() < p_empty:
            imu, moc = [], []
        out.append(SensorFrame(f.t, f.frame_seq, f.period, f.lockstep, imu, moc))
    return out


def _run_both(frames, **kw):
    new, old = RootStateEstimator(DESC, **kw), PreviousStep(RootStateEstimator(DESC, **kw))
    for f in frames:
        s = new.step(f)
        t, fields, flags = old.step(f)
        assert np.float64(s.t).tobytes() == np.float64(t).tobytes()
        assert (s.initialized, s.imu_healthy, s.mocap_healthy, s.healthy) == flags
        for name in FIELDS:
            got, ref = getattr(s, name), fields[name]
            assert got.shape == ref.shape and got.tobytes() == ref.tobytes(), name
        for a, b in ((new.hist, old.e.hist), (new.snap, old.e.snap), (new.meta, old.e.meta),
                     (new.fmeta, old.e.fmeta)):
            assert a.tobytes() == b.tobytes()
    assert new.imu_counts.tolist() == old.imu_counts.tolist()
    assert new.mocap_counts.tolist() == old.mocap_counts.tolist()
    return new


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), p_nan=st.sampled_from([0.0, 0.05]), p_swap=st.sampled_from([0.0, 0.1]),
       p_empty=st.sampled_from([0.0, 0.1]), jump_at=st.sampled_from([60, 10_000]),
       latency=st.sampled_from([0.0, 0.03]), lpf=st.sampled_from([0.0, 5.7]))
def test_flat_row_step_is_bit_identical_to_step_batch(seed, p_nan, p_swap, p_empty, jump_at, latency, lpf):
    frames = simulate(duration=1.2, latency=latency, seed=seed % 50)
    frames = _perturbed(frames, np.random.default_rng(seed), p_nan, p_swap, p_empty, jump_at)
    est = _run_both(frames, mocap_latency=latency, accel_lpf_hz=lpf)
    assert est.mocap_counts.sum() > 0 and est.imu_counts.sum() > 0


def test_two_mocap_samples_and_several_imu_samples_per_frame():
    """A frame of 10 IMU samples and 2 mocap samples (a 1 kHz board, a mocap at twice the loop rate)."""
    frames = simulate(duration=1.0, latency=0.01, imu_rate=1000, mocap_rate=200, seed=7)
    assert max(len(f.mocap) for f in frames) == 2 and max(len(f.imu) for f in frames) == 10
    _run_both(frames, mocap_latency=0.01)


def test_counts_are_views_of_one_array_and_reset_clears_them():
    est = RootStateEstimator(DESC)
    for f in simulate(duration=0.3, seed=2):
        est.step(f)
    assert est.imu_counts.sum() > 0 and est.mocap_counts.sum() > 0
    assert len(est.imu_counts) == 3 and len(est.mocap_counts) == 8
    est.reset()
    assert est.imu_counts.tolist() == [0, 0, 0] and est.mocap_counts.tolist() == [0] * 8


def test_sequences_take_the_same_path_as_arrays():
    frames = simulate(duration=0.5, seed=5)
    seq = [SensorFrame(f.t, f.frame_seq, f.period, f.lockstep,
                       [ImuSample(s.t, tuple(s.gyro.tolist()), list(s.accel.tolist())) for s in f.imu],
                       [MocapSample(s.t_taken, list(s.position.tolist()), tuple(s.quaternion.tolist()))
                        for s in f.mocap]) for f in frames]
    a, b = RootStateEstimator(DESC), RootStateEstimator(DESC)
    for f, g in zip(frames, seq):
        sa, sb = a.step(f), b.step(g)
        assert sa.out.tobytes() == sb.out.tobytes()


@pytest.mark.parametrize("bad", [
    ImuSample(0.01, np.zeros(4), np.zeros(3)), ImuSample(0.01, np.zeros(3), np.zeros((1, 3))),
    MocapSample(0.01, np.zeros(3), np.zeros(3)), MocapSample(0.01, np.zeros(2), np.array([1.0, 0, 0, 0]))])
def test_a_sample_of_the_wrong_size_is_a_clear_error_and_changes_nothing(bad):
    est = RootStateEstimator(DESC)
    for f in simulate(duration=0.2, seed=3):
        est.step(f)
    before = [a.copy() for a in (est.hist, est.snap, est.meta, est.fmeta, est._counts)]
    imu, moc = ([bad], []) if isinstance(bad, ImuSample) else ([], [bad])
    with pytest.raises(ValueError, match="RootStateEstimator"):
        est.step(SensorFrame(0.3, 30, 0.01, True, imu, moc))
    for a, b in zip(before, (est.hist, est.snap, est.meta, est.fmeta, est._counts)):
        assert a.tobytes() == b.tobytes()


def test_root_state_is_immutable_and_its_vectors_are_its_own():
    est = RootStateEstimator(DESC)
    frames = simulate(duration=0.3, seed=1)
    s = est.step(frames[0])
    keep = s.position.copy()
    with pytest.raises(AttributeError):
        s.t = 1.0
    for f in frames[1:]:
        est.step(f)
    assert s.position.tobytes() == keep.tobytes()       # a later step does not change an earlier state
    assert not np.shares_memory(s.out, est._out) and s.rotation.shape == (3, 3)
