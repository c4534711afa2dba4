"""A rigid body integrated with scipy's solve_ivp: the independent oracle of the wrench observer tests.

State [r (world), v (world), R_{W,B} (9), omega (body)]; m v_dot = R f + f_ex - m g e_z,
I omega_dot = tau + tau_ex - omega x I omega; the commanded wrench is held over each tick (zero-order hold)."""
import numpy as np
from scipy.integrate import solve_ivp


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def step(x, dt, mass, inertia, wrench_body, f_ex_world, tau_ex_body, gravity=9.80665):
    """Advance the state x (18,) by dt with the wrench and the external wrench constant over the step."""
    I_inv = np.linalg.inv(inertia)

    def rhs(_t, s):
        v, R, om = s[3:6], s[6:15].reshape(3, 3), s[15:18]
        acc = (R @ wrench_body[:3] + f_ex_world) / mass - np.array([0.0, 0.0, gravity])
        dom = I_inv @ (wrench_body[3:] + tau_ex_body - np.cross(om, inertia @ om))
        return np.concatenate([v, acc, (R @ _skew(om)).reshape(-1), dom])

    sol = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-11, atol=1e-12)
    return sol.y[:, -1]


def initial_state(position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    return np.concatenate([position, velocity, np.eye(3).reshape(-1), omega]).astype(float)
