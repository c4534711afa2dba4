"""Identification of the gimbal servo gains of eqs 13-14 (I phi'' = I (k_p e - k_d phi'), i.e. per unit inertia)
from the realistic profile's Dynamixel servo model: simulate a small step of that servo driving the nominal
gimbal inertia in MuJoCo (the bridge's own actuator semantics), then least-squares fit the step response of
w_n^2 / (s^2 + 2 zeta w_n s + w_n^2); k_p = w_n^2, k_d = 2 zeta w_n.

`dragon sim --profile realistic` flies these servos; the robot description's kp_roll/kd_roll/kp_pitch/kd_pitch
(used by the controller's model and `dragon analyze stability`) are the values this returns
(tests/test_sim_realism.py checks that they agree).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.optimize import least_squares

from params.robot_description import RobotDescription
from sim_bridge.model import ModelOptions, gimbal_axis_inertia
from sim_bridge.profiles import Profile, ServoPhysics, servo_physics

STEP_RAD = 0.05  # small enough to stay off the PWM and speed limits: the linear part the PD model describes
DURATION_S = 0.4
DT = 1e-4


def simulate_step(servo: ServoPhysics, inertia: float, step: float = STEP_RAD, duration: float = DURATION_S,
                  dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """(t, angle) of a hinge of `inertia` [kg m^2] under the servo's position actuator after a target step."""
    spec = mujoco.MjSpec()
    spec.option.timestep = dt
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    body = spec.worldbody.add_body()
    body.name = "rotor"
    body.explicitinertial = True
    body.mass = 1.0
    body.fullinertia = [inertia, inertia, inertia, 0.0, 0.0, 0.0]
    j = body.add_joint()
    j.name, j.type, j.axis = "hinge", mujoco.mjtJoint.mjJNT_HINGE, [1.0, 0.0, 0.0]
    a = spec.add_actuator()
    a.trntype, a.target = mujoco.mjtTrn.mjTRN_JOINT, "hinge"
    a.set_to_position(kp=servo.kp, kv=servo.kv)
    a.forcerange, a.forcelimited = [-servo.max_torque, servo.max_torque], mujoco.mjtLimited.mjLIMITED_TRUE
    m = spec.compile()
    d = mujoco.MjData(m)
    d.ctrl[0] = step
    n = int(round(duration / dt))
    out = np.empty(n + 1)
    out[0] = 0.0
    for k in range(n):
        mujoco.mj_step(m, d)
        out[k + 1] = d.qpos[0]
    return dt * np.arange(n + 1), out


def second_order_step(t, wn: float, zeta: float) -> np.ndarray:
    """Unit step response of w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) (under-, critically and over-damped)."""
    t = np.asarray(t, float)
    if abs(zeta - 1.0) < 1e-6:
        return 1.0 - np.exp(-wn * t) * (1.0 + wn * t)
    if zeta < 1.0:
        wd = wn * math.sqrt(1.0 - zeta * zeta)
        return 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    r = wn * math.sqrt(zeta * zeta - 1.0)
    p1, p2 = -zeta * wn + r, -zeta * wn - r
    return 1.0 + (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p1 - p2)


def fit_second_order(t, y) -> tuple[float, float]:
    """(w_n, zeta) of the least-squares second-order fit to a unit step response y(t)."""
    def resid(x):
        return second_order_step(t, math.exp(x[0]), math.exp(x[1])) - y
    x0 = [math.log(10.0 / max(t[np.argmax(y >= 0.63)] if np.any(y >= 0.63) else t[-1], 1e-3)), math.log(0.7)]
    sol = least_squares(resid, x0, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return math.exp(sol.x[0]), math.exp(sol.x[1])


def identify_gimbal_gains(desc: RobotDescription, profile: Profile) -> dict:
    """kp_roll, kd_roll, kp_pitch, kd_pitch (eqs 13-14, per unit inertia) of the profile's gimbal servo on the
    description's nominal gimbal inertias (mean over links), plus the fit's w_n, zeta and residual."""
    servo = servo_physics(profile["gimbal_servo"], profile["servo_common"]["pwm_limit"])
    inertia = gimbal_axis_inertia(desc, ModelOptions()).mean(axis=0)
    out = {}
    for axis, name in ((0, "roll"), (1, "pitch")):
        t, y = simulate_step(servo, float(inertia[axis]))
        y = y / STEP_RAD
        wn, zeta = fit_second_order(t, y)
        out[f"kp_{name}"] = wn * wn
        out[f"kd_{name}"] = 2.0 * zeta * wn
        out[f"{name}_inertia"] = float(inertia[axis])
        out[f"{name}_wn"], out[f"{name}_zeta"] = wn, zeta
        out[f"{name}_fit_rms"] = float(np.sqrt(np.mean((second_order_step(t, wn, zeta) - y) ** 2)))
    return out
