"""Speed rewrites that must not change a number: each fast path against the straightforward numpy code it
replaces (the oracle), bit for bit (issue 11 item 4)."""
import numpy as np
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from flightstack.control.linalg import cross3

_finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
_vec3 = arrays(np.float64, 3, elements=_finite)


@given(_vec3, _vec3)
def test_cross3_is_np_cross_bit_for_bit(a, b):
    assert np.array_equal(cross3(a, b), np.cross(a, b))
    assert np.array_equal(cross3(a.tolist(), tuple(b)), np.cross(a, b))  # lists and tuples too


def _board_imu(seed: int, n_fans: int):
    from sim_bridge.profiles import load_profile
    from sim_bridge.sensors import BoardImu
    spec = dict(load_profile("realistic")["imu"])
    rng = np.random.default_rng(seed)
    return BoardImu(spec, rng, rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3), n_fans, 7.6, 16.4, 638.0)


@settings(max_examples=30)  # each example is 60 samples of a stateful model
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([2, 6, 8, 12]), st.floats(0.0, 3.0))
def test_board_imu_fast_sample_is_the_numpy_reference_bit_for_bit(seed, n_fans, noise_scale):
    """Two IMUs with the same seed and the same inputs (rates, specific forces, fan thrusts from idle and zero
    to beyond the maximum): the plain-float `sample` and the numpy `sample_reference` give the same samples and
    the same state (filter, bias, rotor phases) over many samples."""
    fast, ref = _board_imu(seed, n_fans), _board_imu(seed, n_fans)
    rng = np.random.default_rng(seed + 1)
    for k in range(60):
        gyro, acc = tuple(rng.normal(0, 1, 3).tolist()), tuple(rng.normal(0, 10, 3).tolist())
        thrust = np.where(rng.random(n_fans) < 0.2, 0.0, rng.uniform(-1.0, 20.0, n_fans))
        a = fast.sample(0.005 * k, gyro, acc, thrust, noise_scale)
        b = ref.sample_reference(0.005 * k, gyro, acc, thrust, noise_scale)
        assert a == b
    for name in ("filtered", "bias", "phase"):
        assert np.array_equal(getattr(fast, name), getattr(ref, name)), name


def _identify_thrust_loss_reference(Q, dw, W):
    """identify_thrust_loss as first written (c M c and c M dw each from scratch)."""
    Q, dw = np.asarray(Q, dtype=float), np.asarray(dw, dtype=float)
    M = W.T @ W
    total = float(dw @ M @ dw)
    best = (-1, 0.0, 0.0)
    if total <= 1e-18:
        return best
    for k in range(Q.shape[1]):
        c = Q[:, k]
        cc = float(c @ M @ c)
        if cc <= 1e-18:
            continue
        d = float(c @ M @ dw) / cc
        if d <= 0.0 or dw[2] < 0.5 * d * c[2]:
            continue
        explained = d * d * cc / total
        if explained > best[2]:
            best = (k, d, explained)
    return best


@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([3, 4, 6]))
def test_identify_thrust_loss_is_its_first_form_to_1e_12(seed, n):
    """The compiled search (loops) against its numpy form: numpy's BLAS products sum in their own order (and may
    fuse multiply-adds), so the last bits of d and explained may differ; the module and both figures agree to 1e-12
    (relative), and the precomputed metric M = W^T W gives what W gives."""
    from flightstack.control.degraded import acceleration_weights, identify_thrust_loss
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3))
    W = acceleration_weights(rng.uniform(3, 12), A @ A.T + 0.05 * np.eye(3))
    Q = rng.normal(size=(6, n))
    for _ in range(5):
        dw = Q @ rng.uniform(-2, 2, n) + rng.normal(0, 0.3, 6)
        got, ref = identify_thrust_loss(Q, dw, W), _identify_thrust_loss_reference(Q, dw, W)
        assert got == identify_thrust_loss(Q, dw, W, W.T @ W)
        assert got[0] == ref[0]
        assert np.allclose(got[1:], ref[1:], rtol=1e-12, atol=0.0)


def _generalized_drive_reference(mass, inertia, R, wrench, omega, gravity):
    """grasp.observer.generalized_drive as first written, with np.cross (the oracle of its cross3 form)."""
    w, om = np.asarray(wrench, dtype=float), np.asarray(omega, dtype=float)
    out = np.empty(6)
    out[:3] = np.asarray(R, dtype=float) @ w[:3]
    out[2] -= float(mass) * gravity
    out[3:] = w[3:] - np.cross(om, np.asarray(inertia, dtype=float) @ om)
    return out


@given(st.integers(0, 2 ** 32 - 1))
def test_generalized_drive_is_its_np_cross_form_bit_for_bit(seed):
    from flightstack.grasp.observer import generalized_drive
    from params.rotation import quat_to_rot
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3))
    inertia, R = A @ A.T + 0.05 * np.eye(3), quat_to_rot(rng.normal(size=4) / 2.0 + np.array([1.0, 0, 0, 0]))
    args = (rng.uniform(3, 12), inertia, R, rng.normal(0, 20, 6), rng.normal(0, 3, 3), 9.80665)
    assert np.array_equal(generalized_drive(*args), _generalized_drive_reference(*args))


@settings(max_examples=30)  # each example is 20 updates of a stateful observer
@given(st.integers(0, 2 ** 32 - 1))
def test_wrench_observer_update_is_its_first_form_bit_for_bit(seed):
    """WrenchObserver.update (N's gyroscopic and weight terms shared by both drives of a tick) against the
    update as first written (two full generalized_drive calls with np.cross), over a random flight."""
    from flightstack.grasp.observer import WrenchObserver, generalized_momentum, observer_update
    from params.rotation import quat_to_rot
    rng = np.random.default_rng(seed)
    K = rng.uniform(0, 10, 6)
    obs = WrenchObserver(K)
    P0 = integral = wrench = drive = None
    w_hat = np.zeros(6)
    for _ in range(20):
        A = rng.normal(size=(3, 3))
        m, inertia = rng.uniform(3, 12), A @ A.T + 0.05 * np.eye(3)
        R = quat_to_rot(rng.normal(size=4) / 2.0 + np.array([1.0, 0, 0, 0]))
        v, om, w = rng.normal(0, 1, 3), rng.normal(0, 3, 3), rng.normal(0, 20, 6)
        dt = rng.uniform(0.002, 0.02)
        got = obs.update(dt, m, inertia, v, om, R, w)
        P = generalized_momentum(m, inertia, v, om)
        if P0 is None:
            P0, integral = P.copy(), np.zeros(6)
        else:
            end = _generalized_drive_reference(m, inertia, R, wrench, om, obs.gravity)
            integral, w_hat = observer_update(integral, w_hat, 0.5 * (drive + end), P, P0, K, dt)
        wrench, drive = w.copy(), _generalized_drive_reference(m, inertia, R, w, om, obs.gravity)
        assert np.array_equal(got, w_hat)
