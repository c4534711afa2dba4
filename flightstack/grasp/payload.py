"""The grasped object as a payload module of the model (sec. 4.3, Alg. 2: update m_Sigma, I_Sigma and the rotor
positions of eq 49 with the estimated mass; remove it on release)."""
from __future__ import annotations

import numpy as np

from params.robot_description import MassBody, Payload

GRASPED_OBJECT = "grasped_object"


def grasped_object_payload(model, mass: float, contacts=(0, -1), inertia=None, name: str = GRASPED_OBJECT) -> Payload:
    """A Payload for an object of `mass` held between two end effectors: its CoM at the midpoint of the two
    end-effector centres, fixed to the root link (coordinates in {L_1}, the root frame) for the held joint angles.
    `inertia` is [ixx, iyy, izz, ixy, ixz, iyz] about the CoM in {L_1}; default a point mass (the mass matters more
    than the object's inertia, sec. 4.3)."""
    m = float(mass)
    if not (np.isfinite(m) and m > 0):
        raise ValueError(f"object mass must be a finite number > 0, got {mass!r}")
    ees = model.desc.end_effectors
    e = [ees[contacts[0]], ees[contacts[1]]]
    mid = 0.5 * (model.point_root(e[0].link, e[0].position) + model.point_root(e[1].link, e[1].position))
    body_inertia = tuple(float(x) for x in (inertia if inertia is not None else (0.0,) * 6))
    if len(body_inertia) != 6 or not all(np.isfinite(body_inertia)):
        raise ValueError("object inertia must be six finite values [ixx, iyy, izz, ixy, ixz, iyz]")
    return Payload(name=name, link=0, body=MassBody(m, tuple(float(x) for x in mid), body_inertia))


def set_object_mass(model, mass: float, contacts=(0, -1), name: str = GRASPED_OBJECT):
    """Alg. 2's model update: replace the grasped object's payload by one of `mass` (add it if absent)."""
    if any(p.name == name for p in model.desc.payloads):
        model.detach_payload(name)
    return model.attach_payload(grasped_object_payload(model, mass, contacts, name=name))


def remove_object(model, name: str = GRASPED_OBJECT):
    """Release: drop the grasped object's payload if it is attached."""
    if any(p.name == name for p in model.desc.payloads):
        model.detach_payload(name)
    return model
