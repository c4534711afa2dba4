"""Flatten a RobotDescription into the contiguous float arrays the numba kernels read.

The controller model lumps each gimbal pitch module with its fans into one rigid segment (they move together);
end effectors and payloads become point-like segments fixed to their link. Built once per description (and again
when a payload is added or removed), never inside the tick.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from params.robot_description import MassBody, RobotDescription

# column layout of ModelArrays.gimbal
G_POS = slice(0, 3)      # gimbal roll axis origin in {L_i}
G_PITCH_OFF = 3          # pitch axis offset along the rolled z
G_ROLL_MASS = 4
G_ROLL_COM = slice(5, 8)  # in the rolled frame {G_i}
G_PITCH_MASS = 8         # pitch module + fans
G_PITCH_COM = slice(9, 12)  # in {F_i}
GIMBAL_COLS = 12


@dataclass(frozen=True)
class ModelArrays:
    n_links: int
    link_length: np.ndarray      # [N]
    joint_offset: np.ndarray     # [N-1]
    link_mass: np.ndarray        # [N]
    link_com: np.ndarray         # [N,3] in {L_i}
    link_inertia: np.ndarray     # [N,3,3] about the link CoM
    joint_mass: np.ndarray       # [N-1] inter-joint segment
    joint_com: np.ndarray        # [N-1,3] in the frame after the pitch hinge
    joint_inertia: np.ndarray    # [N-1,3,3]
    gimbal: np.ndarray           # [N, GIMBAL_COLS]
    roll_inertia: np.ndarray     # [N,3,3] roll module about its CoM, in {G_i}
    pitch_inertia: np.ndarray    # [N,3,3] pitch module + fans about their CoM, in {F_i}
    extra_link: np.ndarray       # [K] int, link index of fixed extras (end effectors, payloads)
    extra_mass: np.ndarray       # [K]
    extra_com: np.ndarray        # [K,3] in {L_link}
    extra_inertia: np.ndarray    # [K,3,3]
    total_mass: float


def _inertia(b: MassBody) -> np.ndarray:
    return np.array(b.inertia_matrix(), dtype=float)


def _lump(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Combine (mass, com, inertia-about-com) parts expressed in one frame (parallel-axis theorem)."""
    m = sum(p[0] for p in parts)
    c = sum(p[0] * p[1] for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, ii in parts:
        d = ci - c
        inertia += ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, inertia


def pitch_module_with_fans(gimbal) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, CoM and inertia (about the CoM, in {F_i}) of the pitch module carrying its fans."""
    fans = gimbal.fans
    fan_i = np.array(MassBody(fans.mass, (0, 0, 0), fans.inertia).inertia_matrix(), dtype=float)
    parts = [(gimbal.pitch_module.mass, np.array(gimbal.pitch_module.com, float), _inertia(gimbal.pitch_module))]
    for k in range(fans.count):
        # fans alternate sides (+y, -y) of the pitch axis; an odd extra fan sits on the axis
        side = 0.0 if (fans.count % 2 == 1 and k == fans.count - 1) else (1.0 if k % 2 == 0 else -1.0)
        parts.append((fans.mass, np.array([0.0, side * fans.offset_y, 0.0]), fan_i))
    return _lump(parts)


def build_arrays(desc: RobotDescription) -> ModelArrays:
    n = desc.n_links
    gim = np.zeros((n, GIMBAL_COLS))
    roll_i = np.zeros((n, 3, 3))
    pitch_i = np.zeros((n, 3, 3))
    for i, link in enumerate(desc.links):
        g = link.gimbal
        gim[i, G_POS] = g.position
        gim[i, G_PITCH_OFF] = g.pitch_offset
        gim[i, G_ROLL_MASS] = g.roll_module.mass
        gim[i, G_ROLL_COM] = g.roll_module.com
        roll_i[i] = _inertia(g.roll_module)
        m, c, inertia = pitch_module_with_fans(g)
        gim[i, G_PITCH_MASS] = m
        gim[i, G_PITCH_COM] = c
        pitch_i[i] = inertia
    extras = [(e.link, e.mass, e.position, np.zeros((3, 3))) for e in desc.end_effectors]
    extras += [(p.link, p.body.mass, p.body.com, _inertia(p.body)) for p in desc.payloads]
    k = len(extras)
    arrays = ModelArrays(
        n_links=n,
        link_length=np.array([l.length for l in desc.links]),
        joint_offset=np.array([j.offset for j in desc.joints]),
        link_mass=np.array([l.body.mass for l in desc.links]),
        link_com=np.array([l.body.com for l in desc.links], dtype=float).reshape(n, 3),
        link_inertia=np.array([_inertia(l.body) for l in desc.links]).reshape(n, 3, 3),
        joint_mass=np.array([j.inter_joint.mass for j in desc.joints]),
        joint_com=np.array([j.inter_joint.com for j in desc.joints], dtype=float).reshape(n - 1, 3),
        joint_inertia=np.array([_inertia(j.inter_joint) for j in desc.joints]).reshape(n - 1, 3, 3),
        gimbal=gim,
        roll_inertia=roll_i,
        pitch_inertia=pitch_i,
        extra_link=np.array([e[0] for e in extras], dtype=np.int64),
        extra_mass=np.array([e[1] for e in extras], dtype=float),
        extra_com=np.array([e[2] for e in extras], dtype=float).reshape(k, 3),
        extra_inertia=np.array([e[3] for e in extras], dtype=float).reshape(k, 3, 3),
        total_mass=float(desc.total_mass),
    )
    return arrays
