"""Root-link state estimator: mocap + IMU -> root position, velocity, attitude and rate (ENU / FLU).

The algorithm is in `kernels` (complementary attitude filter with gyro bias, IMU-point Kalman filter with
accelerometer bias) and `replay` (delayed mocap fused at its capture time with IMU replay). This class owns
the preallocated buffers and the parameters, converts HAL samples to rows, and reports health. One njit call per
tick (`step`), no IO, no allocation beyond the tick's row array and the returned RootState.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hal.types import ImuSample, MocapSample, SensorFrame
from params.robot_description import RobotDescription, load_description

from . import kernels as K, replay as Rp


class RootState(NamedTuple):
    """Estimated state of the root link {L_1} at time t (the newest IMU sample or mocap fusion). Immutable; the
    vectors are views of `out`, the estimator's state output copied for this state alone (never one of the
    estimator's own arrays), formed when read: a tick reads four of the nine, and each view costs as much as a
    filter step's share of the kernel call."""
    t: float
    initialized: bool             # a mocap sample has set the state
    imu_healthy: bool             # an IMU sample within imu_timeout of `now`
    mocap_healthy: bool           # a mocap sample captured within mocap_timeout of `now` was fused
    healthy: bool                 # all three
    out: np.ndarray               # replay.state_output's layout (N_OUT_STATE values)

    @property
    def position(self) -> np.ndarray:
        """m, root origin, ENU."""
        return self.out[Rp.OUT_P:Rp.OUT_P + 3]

    @property
    def velocity(self) -> np.ndarray:
        """m/s, root origin, ENU."""
        return self.out[Rp.OUT_V:Rp.OUT_V + 3]

    @property
    def rotation(self) -> np.ndarray:
        """3 x 3, root FLU -> ENU."""
        return self.out[Rp.OUT_R:Rp.OUT_R + 9].reshape(3, 3)

    @property
    def quaternion(self) -> np.ndarray:
        """(w, x, y, z), same rotation."""
        return self.out[Rp.OUT_Q:Rp.OUT_Q + 4]

    @property
    def angular_velocity(self) -> np.ndarray:
        """rad/s, root FLU (gyro minus estimated bias)."""
        return self.out[Rp.OUT_W:Rp.OUT_W + 3]

    @property
    def position_std(self) -> np.ndarray:
        """m, 1-sigma of the IMU-point position per ENU axis."""
        return self.out[Rp.OUT_PSTD:Rp.OUT_PSTD + 3]

    @property
    def velocity_std(self) -> np.ndarray:
        """m/s."""
        return self.out[Rp.OUT_VSTD:Rp.OUT_VSTD + 3]

    @property
    def gyro_bias(self) -> np.ndarray:
        """rad/s, FLU."""
        return self.out[Rp.OUT_BG:Rp.OUT_BG + 3]

    @property
    def accel_bias(self) -> np.ndarray:
        """m/s^2, FLU."""
        return self.out[Rp.OUT_BA:Rp.OUT_BA + 3]


_new_state = tuple.__new__   # RootState's own __new__ is a Python function of its six arguments: 3x the cost


STATUS_NAMES = {
    "imu": ("ok", "out_of_order", "non_finite"),
    "mocap": ("fused", "init", "reset", "rejected", "out_of_order", "too_old", "no_imu", "non_finite"),
}


def _positive(name: str, v: float, allow_zero: bool = False) -> float:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        raise ValueError(f"RootStateEstimator: {name}={v!r}; allowed: a finite number "
                         f"{'>= 0' if allow_zero else '> 0'}")
    return float(v)


class RootStateEstimator:
    """Fuses mocap (pose of the root link's mocap site) and the IMU (root link, flight-controller site).

    desc: robot description (sites of the IMU and the mocap body, gravity); both must be on the root link.
    mocap_latency: s between a mocap sample's capture and its stamp (0 when the stamp is the capture time, as
        in SITL; a relay that stamps on arrival needs its measured latency here).
    latency_compensation: fuse each mocap sample at its capture time (True) or as if it were current (False,
        the baseline the tests compare against).
    history: s of IMU history kept for replay (must exceed the largest latency); sized for max_imu_rate Hz.
    accel_noise: m/s^2/sqrt(Hz) white acceleration noise (also covers attitude and model errors);
    accel_bias_walk: m/s^2/sqrt(s) accelerometer bias random walk; mocap_position_noise: m, 1 sigma;
    attitude_gain k_P (1/s) and gyro_bias_gain k_I (1/s^2) of the attitude PI loop;
    gate: chi-square gate on the position innovation (3 dof); attitude_gate: rad; after max_rejects gated
        samples in a row the state is reset to the measurement (a real jump, e.g. a mocap re-origin);
    mocap_timeout, imu_timeout: s without a fused sample before the health flags drop.
    accel_lpf_hz: 3 dB cutoff of the first-order low-pass the board applies to the accelerometer before it reports
        a sample (the lab's ICM-20948 DLPF, setAccelLpf(6): 5.7 Hz, parameter EST_ACC_LPF_HZ); each sample is
        taken back through that filter's inverse before it is integrated (kernels.accel_dlpf_inverse). 0: the
        samples are the specific force itself (an unfiltered sensor, the SITL ideal profile's).
    rp_lpf_hz, yaw_lpf_hz: cutoffs of the second-order Butterworth low-pass of the gyro's x and y, and z, rates
        in the output angular velocity (and the root velocity's lever-arm term), parameters EST_RP_LPF_HZ and
        EST_YAW_LPF_HZ; the attitude filter integrates the raw rate. 0: unfiltered (kernels.rate_lowpass).
    """

    def __init__(self, desc: RobotDescription | None = None, *, mocap_latency: float = 0.0,
                 latency_compensation: bool = True, history: float = 0.3, max_imu_rate: float = 1000.0,
                 accel_noise: float = 0.1, accel_bias_walk: float = 0.02, mocap_position_noise: float = 0.003,
                 attitude_gain: float = 3.0, gyro_bias_gain: float = 3.0, gate: float = 100.0,
                 attitude_gate: float = 0.35, max_rejects: int = 10, init_velocity_std: float = 0.5,
                 init_accel_bias_std: float = 0.2, mocap_timeout: float = 0.1, imu_timeout: float = 0.05,
                 imu_position=None, mocap_position=None, accel_lpf_hz: float = 0.0,
                 rp_lpf_hz: float = 0.0, yaw_lpf_hz: float = 0.0):
        desc = desc if desc is not None else load_description()
        for site, name in ((desc.flight_controller, "flight_controller"), (desc.mocap, "mocap")):
            if site.link != 0:
                raise ValueError(f"RootStateEstimator: the {name} site is on link {site.link}; the root-link "
                                 f"estimator needs it on link 0 (else its lever arm depends on the joints)")
        r_imu = np.asarray(imu_position if imu_position is not None else desc.flight_controller.position, float)
        r_moc = np.asarray(mocap_position if mocap_position is not None else desc.mocap.position, float)
        if r_imu.shape != (3,) or r_moc.shape != (3,) or not (np.all(np.isfinite(r_imu)) and np.all(np.isfinite(r_moc))):
            raise ValueError("RootStateEstimator: imu_position and mocap_position must be finite 3-vectors")
        if not isinstance(max_rejects, int) or max_rejects < 1:
            raise ValueError(f"RootStateEstimator: max_rejects={max_rejects!r}; allowed: an integer >= 1")
        prm = np.zeros(K.N_PRM)
        prm[K.P_G] = desc.gravity
        prm[K.P_QA] = _positive("accel_noise", accel_noise) ** 2
        prm[K.P_QBA] = _positive("accel_bias_walk", accel_bias_walk, True) ** 2
        prm[K.P_RM] = _positive("mocap_position_noise", mocap_position_noise) ** 2
        prm[K.P_KP] = _positive("attitude_gain", attitude_gain, True)
        prm[K.P_KI] = _positive("gyro_bias_gain", gyro_bias_gain, True)
        prm[K.P_GATE] = _positive("gate", gate)
        prm[K.P_ATT_GATE] = _positive("attitude_gate", attitude_gate)
        prm[K.P_RIMU:K.P_RIMU + 3] = r_imu
        prm[K.P_RMOC:K.P_RMOC + 3] = r_moc
        prm[K.P_V0] = _positive("init_velocity_std", init_velocity_std) ** 2
        prm[K.P_BA0] = _positive("init_accel_bias_std", init_accel_bias_std, True) ** 2
        prm[K.P_MAXDT] = 0.1  # longest interval one attitude correction integrates (after a dropout)
        prm[K.P_MAXREJ] = max_rejects
        prm[K.P_COMPENSATE] = 1.0 if latency_compensation else 0.0
        prm[K.P_DELAY] = _positive("mocap_latency", mocap_latency, True)
        prm[K.P_ACC_LPF] = _positive("accel_lpf_hz", accel_lpf_hz, True)
        prm[K.P_RP_LPF] = _positive("rp_lpf_hz", rp_lpf_hz, True)
        prm[K.P_YAW_LPF] = _positive("yaw_lpf_hz", yaw_lpf_hz, True)
        self.mocap_timeout = _positive("mocap_timeout", mocap_timeout)
        self.imu_timeout = _positive("imu_timeout", imu_timeout)
        n = int(math.ceil(_positive("history", history) * _positive("max_imu_rate", max_imu_rate))) + 2
        self.prm = prm
        self.hist = np.zeros((n, K.HIST_W))
        self.snap = np.zeros((n, K.SNAP_W))
        self.meta = np.zeros(K.N_META, dtype=np.int64)
        self.fmeta = np.zeros(K.N_FMETA)
        self._out = np.zeros(Rp.N_OUT_STATE)
        # one array for the kernel (IMU statuses, then mocap ones), the two views the callers read
        self._counts = np.zeros(len(STATUS_NAMES["imu"]) + len(STATUS_NAMES["mocap"]), dtype=np.int64)
        assert len(STATUS_NAMES["imu"]) == Rp.N_IMU_STATUS
        self.imu_counts = self._counts[:Rp.N_IMU_STATUS]
        self.mocap_counts = self._counts[Rp.N_IMU_STATUS:]
        self.reset()
        # compile (or load from the cache) both kernel entry points now, not in a tick (changes nothing)
        self.process([], [])
        self.state()

    def reset(self) -> None:
        """Forget everything (uninitialised until the next mocap sample)."""
        self.hist[:] = 0.0
        self.snap[:] = 0.0
        self.meta[:] = 0
        self.meta[K.M_HEAD] = self.hist.shape[0] - 1
        self.fmeta[:] = -math.inf
        self.imu_counts[:] = 0
        self.mocap_counts[:] = 0

    # -------------------------------------------------------------------------------------- low level
    def predict(self, sample: ImuSample) -> int:
        """Propagate with one IMU sample; returns kernels.IMU_* (rejected samples change nothing)."""
        st = Rp.add_imu(self.hist, self.snap, self.meta, self.prm, float(sample.t),
                        np.asarray(sample.gyro, dtype=float), np.asarray(sample.accel, dtype=float))
        self.imu_counts[st] += 1
        return st

    def update(self, sample: MocapSample) -> int:
        """Fuse one mocap sample (at its capture time, replaying newer IMU samples); returns kernels.MOCAP_*."""
        st = Rp.fuse_mocap(self.hist, self.snap, self.meta, self.fmeta, self.prm, float(sample.t_taken),
                           np.asarray(sample.position, dtype=float), np.asarray(sample.quaternion, dtype=float))
        self.mocap_counts[st] += 1
        return st

    # ------------------------------------------------------------------------------------------ tick
    def step(self, frame: SensorFrame) -> RootState:
        """Process one frame's IMU samples, then its mocap samples; the state at the newest sample."""
        self._step_kernel(frame.imu, frame.mocap)
        return self._root_state(frame.t)

    def process(self, imu: list, mocap: list) -> None:
        """IMU samples (oldest first) then mocap samples, in one kernel call."""
        self._step_kernel(imu, mocap)

    def _step_kernel(self, imu: list, mocap: list) -> None:
        """The tick's one kernel call: filter steps, status counts, and the state output into self._out."""
        rows = _sample_row(imu, mocap)
        Rp.step_rows(self.hist, self.snap, self.meta, self.fmeta, self.prm, rows, len(imu), self._counts, self._out)

    @property
    def initialized(self) -> bool:
        return bool(self.meta.item(K.M_INIT))

    @property
    def last_imu_time(self) -> float:
        meta = self.meta   # item(): plain Python numbers, without a numpy scalar per index
        return self.hist.item(meta.item(K.M_HEAD), 0) if meta.item(K.M_COUNT) else -math.inf

    @property
    def last_mocap_time(self) -> float:
        """Capture time of the newest fused mocap sample."""
        return self.fmeta.item(K.F_LAST_MOCAP)

    def state(self, now: float | None = None) -> RootState:
        """The current estimate; health judged at `now` (default: the estimate's own time)."""
        Rp.state_output(self.hist, self.snap, self.meta, self.fmeta, self.prm, self._out)
        return self._root_state(now)

    def _root_state(self, now: float | None) -> RootState:
        """RootState from the kernel's state output in self._out, health judged at `now`."""
        init = self.initialized
        o = self._out
        if not init:  # no pose yet: at the newest IMU time, identity attitude, unknown position
            o[:Rp.OUT_T_IMU] = 0.0
            o[Rp.OUT_T] = o[Rp.OUT_T_IMU]
            o[Rp.OUT_PSTD:Rp.OUT_VSTD + 3] = math.inf
            o[Rp.OUT_Q] = 1.0
            o[Rp.OUT_R:Rp.OUT_R + 9:4] = 1.0
        c = o.copy()  # one fresh buffer; the fields are views of it, never of the estimator's arrays
        t = c.item(Rp.OUT_T)
        now = t if now is None else now
        imu_ok = now - c.item(Rp.OUT_T_IMU) <= self.imu_timeout
        mocap_ok = init and now - c.item(Rp.OUT_T_MOCAP) <= self.mocap_timeout
        return _new_state(RootState, (t, init, bool(imu_ok), bool(mocap_ok), bool(init and imu_ok and mocap_ok), c))


def _sample_row(imu: list, mocap: list) -> np.ndarray:
    """The kernel's one flat row: [t, gyro, accel] per ImuSample (oldest first), then [t_taken, position,
    quaternion] per MocapSample (replay.step_rows)."""
    row: list = []
    try:  # tolist(): one call instead of a numpy scalar per element
        for s in imu:
            g, a = s.gyro.tolist(), s.accel.tolist()
            if len(g) != 3 or len(a) != 3:
                _bad_sample("IMU", s)
            row.append(s.t)
            row += g
            row += a
        for s in mocap:
            p, q = s.position.tolist(), s.quaternion.tolist()
            if len(p) != 3 or len(q) != 4:
                _bad_sample("mocap", s)
            row.append(s.t_taken)
            row += p
            row += q
    except AttributeError:  # vectors given as sequences
        return _sample_row([ImuSample(s.t, np.asarray(s.gyro, float), np.asarray(s.accel, float)) for s in imu],
                           [MocapSample(s.t_taken, np.asarray(s.position, float), np.asarray(s.quaternion, float))
                            for s in mocap])
    return np.array(row, dtype=float)


def _bad_sample(kind: str, sample) -> None:
    raise ValueError(f"RootStateEstimator: an {kind} sample of vectors of the wrong size ({sample!r}); allowed: "
                     f"{'gyro and accel of 3 values' if kind == 'IMU' else 'a position of 3 and a quaternion of 4'}")
