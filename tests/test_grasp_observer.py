"""Momentum-based external wrench observer (eqs 103-104) against a rigid body integrated by solve_ivp."""
import numpy as np
import pytest

from flightstack.grasp.config import ObserverConfig
from flightstack.grasp.observer import WrenchObserver, generalized_drive, generalized_momentum, observer_update
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description
from tests import grasp_rigid_body as rb

G = 9.80665
DT = 0.01


def _body():
    desc = load_description(None)
    m = RobotModel(desc).update(np.array([0.0, 1.53, 0.0, np.pi / 2, 0.0, 1.36]), np.zeros(4), np.zeros(4))
    return m.mass, m.inertia.copy()              # the grasp form's inertia: not diagonal


def _run(f_ex, tau_ex, t_step=0.5, t_end=3.0, gains=None, omega0=(0.25, -0.15, 0.3)):
    mass, inertia = _body()
    K = ObserverConfig.from_registry(ParameterRegistry()).gains if gains is None else gains
    obs = WrenchObserver(K, G)
    x = rb.initial_state(velocity=(0.1, -0.05, 0.0), omega=omega0)
    ts, est = [], []
    for k in range(int(round(t_end / DT)) + 1):
        t = k * DT
        R, v, om = x[6:15].reshape(3, 3), x[3:6], x[15:18]
        # a controller's varying command: hover thrust along the body z, a wiggle, small torques
        w = np.concatenate([R.T @ np.array([0.0, 0.0, mass * G]) + 0.5 * np.array([np.sin(3 * t), np.cos(2 * t), 0.0]),
                            0.05 * np.array([np.sin(2 * t), np.cos(3 * t), np.sin(t)])])
        est.append(obs.update(DT, mass, inertia, v, om, R, w))
        ts.append(t)
        on = t >= t_step - 1e-9
        x = rb.step(x, DT, mass, inertia, w, f_ex if on else np.zeros(3), tau_ex if on else np.zeros(3), G)
    return np.array(ts), np.array(est), K


def _time_constant(ts, est, target, t_step):
    """Time after the step at which the estimate first reaches 1 - 1/e of the step (linear interpolation)."""
    frac = est / target
    k = np.flatnonzero((ts > t_step) & (frac >= 1.0 - np.exp(-1.0)))[0]
    t0, t1, f0, f1 = ts[k - 1], ts[k], frac[k - 1], frac[k]
    return t0 + (1.0 - np.exp(-1.0) - f0) / (f1 - f0) * (t1 - t0) - t_step


def test_recovers_a_constant_external_wrench_within_its_time_constant():
    f_ex = np.array([1.5, -2.0, -3.1])           # world
    tau_ex = np.array([0.3, -0.2, 0.15])         # {CoG}
    ts, est, K = _run(f_ex, tau_ex)
    truth = np.concatenate([f_ex, tau_ex])
    quiet = ts < 0.5
    assert np.abs(est[quiet]).max() < 5e-3       # nothing external: nothing estimated (the body rotates and moves)
    for axis in range(6):
        tau_c = _time_constant(ts, est[:, axis], truth[axis], 0.5)
        # discrete pole 1 - K dt: 0.195 s for K = 5/s, 0.395 s for 2.5/s
        assert tau_c == pytest.approx(-DT / np.log(1.0 - K[axis] * DT), rel=0.03)
        assert tau_c == pytest.approx(1.0 / K[axis], rel=0.05)
    late = ts > 0.5 + 6.0 / K.min()
    assert np.abs(est[late] - truth).max() < 5e-3 * np.abs(truth).max()


def test_observer_gains_come_from_the_registry():
    reg = ParameterRegistry()
    assert list(ObserverConfig.from_registry(reg).gains) == [5.0, 5.0, 5.0, 2.5, 2.5, 2.5]   # Table 2
    reg.set("OBS_KW_F", 10.0)
    ts, est, K = _run(np.array([0.0, 0.0, -2.0]), np.zeros(3), t_end=1.5,
                      gains=ObserverConfig.from_registry(reg).gains)
    assert _time_constant(ts, est[:, 2], -2.0, 0.5) == pytest.approx(0.1, rel=0.06)


def test_pure_update_is_the_discrete_eq_104():
    integral, w = np.zeros(6), np.zeros(6)
    K = np.array([5.0] * 3 + [2.5] * 3)
    P0 = np.zeros(6)
    # momentum growing by a constant unexplained force: the estimate is a first-order lag of it
    for k in range(1, 400):
        integral, w = observer_update(integral, w, np.zeros(6), np.full(6, 2.0 * k * DT), P0, K, DT)
        # closed form of the recursion w_k = w_{k-1} + K dt (2 - w_{k-1}), w_0 = 0
        assert np.allclose(w, 2.0 * (1.0 - (1.0 - K * DT) ** k), rtol=0, atol=1e-12)
    assert np.allclose(w, 2.0, atol=1e-4)
    assert generalized_momentum(2.0, np.diag([1.0, 2.0, 3.0]), [1, 0, 0], [0, 1, 0]) == pytest.approx(
        [2.0, 0, 0, 0, 2.0, 0])
    d = generalized_drive(2.0, np.diag([1.0, 2.0, 3.0]), np.eye(3), [0, 0, 19.6133, 0, 0, 0], [1.0, 1.0, 0.0], G)
    assert d[:3] == pytest.approx([0.0, 0.0, 0.0]) and d[3:] == pytest.approx(-np.cross([1, 1, 0], [1, 2, 0]))


def test_model_change_rebases_the_estimate():
    """After the model takes over an estimated mass, the force estimate drops by that weight at once."""
    mass, inertia = _body()
    obs = WrenchObserver([5.0] * 3 + [2.5] * 3, G)
    x = rb.initial_state()
    hidden = 0.5
    for k in range(300):
        R, v, om = x[6:15].reshape(3, 3), x[3:6], x[15:18]
        w = np.array([0.0, 0.0, (mass + hidden) * G, 0.0, 0.0, 0.0])   # the thrust that holds the true mass
        obs.update(DT, mass, inertia, v, om, R, w)
        x = rb.step(x, DT, mass + hidden, inertia, w, np.zeros(3), np.zeros(3), G)
    # the body carries 0.5 kg the model does not know: w_ex_z = -0.5 g
    assert obs.estimate[2] == pytest.approx(-hidden * G, rel=1e-3)
    obs.model_changed(mass + hidden, inertia)
    assert abs(obs.estimate[2]) < 1e-2
    for k in range(100):
        R, v, om = x[6:15].reshape(3, 3), x[3:6], x[15:18]
        w = np.array([0.0, 0.0, (mass + hidden) * G, 0.0, 0.0, 0.0])
        obs.update(DT, mass + hidden, inertia, v, om, R, w)
        x = rb.step(x, DT, mass + hidden, inertia, w, np.zeros(3), np.zeros(3), G)
    assert np.abs(obs.estimate[:3]).max() < 1e-2


def test_bad_gains_are_refused():
    with pytest.raises(ValueError, match="six finite values"):
        WrenchObserver([5.0, 5.0])
    with pytest.raises(ValueError, match="six finite values"):
        WrenchObserver([5.0] * 5 + [float("nan")])
