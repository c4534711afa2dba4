"""Attitude-loop bandwidth against the chain's own flexibility (joint servo compliance).

The pose control of eqs 26/42 treats the robot as one rigid body (the quasi-static model), and its gains are
angular accelerations, so the attitude loop has the same natural frequency sqrt(K_tau,p) on every robot. But the
joints are position-controlled servos of finite stiffness k (the description's `joint_servo.kp`): each joint axis
splits the chain into two bodies that swing against each other at omega_j = sqrt(k (1/I_a + 1/I_b)), I_a, I_b the
two sides' inertias about that axis. The rotors of the far links move with that mode while the IMU on the root link
does not see it in time; when the attitude loop's frequency comes near the slowest joint mode the loop pumps it
and the oscillation grows (a six-link zig-zag at 0.7 Hz, though the allocation's margins stay healthy). A chain of
more or heavier links has a slower mode, so the attitude gains must scale with the pose's inertia: the natural
frequency is kept at most 1/ratio of the slowest joint mode, scaling K_p by s^2 and K_d by s (the rigid loop's
damping ratio kept) and K_i by s^2 (its time constant K_p / K_i kept; see scale_attitude_gains).
"""
from __future__ import annotations

import math

import numpy as np

from flightstack.model.arrays import G_PITCH_COM, G_PITCH_MASS, G_PITCH_OFF, G_POS, G_ROLL_COM, G_ROLL_MASS


def segment_lumps(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(mass [K], position in root [K,3], inertia about own CoM in root [K,3,3], owner link [K]) of every rigid
    segment of the model's current snapshot: link rods, gimbal roll and pitch (+ fans) modules, inter-joints,
    fixed extras. Inter-joint i belongs to link i + 1 for the yaw axis (it turns with it), to link i for pitch
    it does not matter: it sits on the pitch axis."""
    a = model.arrays
    n = model.n
    m, p, inert, owner = [], [], [], []
    for i in range(n):
        R, o = model.link_R_root[i], model.link_o_root[i]
        m.append(a.link_mass[i]); p.append(o + R @ a.link_com[i]); inert.append(R @ a.link_inertia[i] @ R.T)
        owner.append(i)
        g = a.gimbal[i]
        gpos = o + R @ g[G_POS]
        m.append(g[G_ROLL_MASS]); p.append(gpos + R @ g[G_ROLL_COM]); inert.append(R @ a.roll_inertia[i] @ R.T)
        owner.append(i)
        m.append(g[G_PITCH_MASS]); p.append(gpos + R @ (np.array([0.0, 0.0, g[G_PITCH_OFF]]) + g[G_PITCH_COM]))
        inert.append(R @ a.pitch_inertia[i] @ R.T)
        owner.append(i)
    for i in range(n - 1):
        R = model.joint_R_root[i]
        m.append(a.joint_mass[i]); p.append(model.joint_o_root[i] + R @ a.joint_com[i])
        inert.append(R @ a.joint_inertia[i] @ R.T)
        owner.append(i + 1)
    for k in range(len(a.extra_mass)):
        li = int(a.extra_link[k]) % n
        R = model.link_R_root[li]
        m.append(a.extra_mass[k]); p.append(model.link_o_root[li] + R @ a.extra_com[k])
        inert.append(R @ a.extra_inertia[k] @ R.T)
        owner.append(li)
    return np.array(m), np.array(p), np.array(inert), np.array(owner)


def inertia_about_axis(mass, pos, inertia, point, axis) -> float:
    """Moment of inertia of point-located rigid segments about the line through `point` along unit `axis`
    (parallel-axis theorem: u^T I u + m |r_perp|^2)."""
    r = pos - point
    r_perp = r - np.outer(r @ axis, axis)
    return float(np.einsum("i,kij,j->", axis, inertia, axis) + np.sum(mass * np.sum(r_perp * r_perp, axis=1)))


def joint_mode_frequencies(model, stiffness: float) -> np.ndarray:
    """omega_j = sqrt(k (1/I_a + 1/I_b)) of every joint axis (pitch then yaw of each joint), rad/s: the two sides
    of the chain swinging against each other on the joint servo's stiffness k (two-body torsional mode)."""
    mass, pos, inertia, owner = segment_lumps(model)
    out = []
    for j in range(model.n - 1):
        Rj, oj = model.joint_R_root[j], model.joint_o_root[j]
        axes = ((oj, Rj[:, 1]), (oj + Rj[:, 0] * model.arrays.joint_offset[j], Rj[:, 2]))
        for point, axis in axes:
            near = owner <= j
            ia = inertia_about_axis(mass[near], pos[near], inertia[near], point, axis)
            ib = inertia_about_axis(mass[~near], pos[~near], inertia[~near], point, axis)
            out.append(math.sqrt(stiffness * (1.0 / max(ia, 1e-9) + 1.0 / max(ib, 1e-9))))
    return np.array(out)


def attitude_bandwidth_scale(kp_att: np.ndarray, omega_mode_min: float, ratio: float) -> float:
    """s in (0, 1]: the factor on the attitude loop's natural frequency that keeps max sqrt(K_p) at most
    omega_mode_min / ratio (1 when it already is, or when the ratio is 0 = off)."""
    w_att = math.sqrt(max(float(np.max(kp_att)), 0.0))
    if ratio <= 0.0 or w_att <= 0.0 or not math.isfinite(omega_mode_min):
        return 1.0
    return min(1.0, omega_mode_min / (ratio * w_att))


def scale_attitude_gains(kp, ki, kd, s: float):
    """The attitude PID slowed down in frequency by s: K_p s^2, K_d s (the damping ratio K_d / (2 sqrt(K_p))
    unchanged), K_i s^2 (the integrator's time constant K_p / K_i unchanged).

    K_d must scale too: above the rigid loop's bandwidth the attitude PID is a rate damper of gain K_d, and the
    root-link gyro it feeds on sees the chain's compliance modes non-collocated with the far links' rotors that
    act on them. Keeping Table 2's K_d on a six-link zig-zag (s = 0.61) pumped a ~2.5 Hz roll oscillation
    mid-transform (seed 5, ideal: transform roll RMS 0.108 rad, 0.4 rad error clamp hit; ATT_KD 3 -> 0.065,
    7 -> 0.144: monotone in K_d, and in ATT_MODE_RATIO the other way, 0 and 2 crashed)."""
    return np.asarray(kp) * s * s, np.asarray(ki) * s * s, np.asarray(kd, dtype=float) * s
