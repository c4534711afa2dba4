"""The approach planned from the object pose (sec. 5.3: "planned in realtime according to the object pose"): where
the end effector must be, just before and at contact, to move a rectangular plate towards its goal along n_1.

Two contact styles of sec. 5.3: `side` (push the plate's edge that trails n_1, at mid-thickness; Fig. 17) and
`bottom` (press the bottom face near its leading edge with a normal force f_eta and pull the plate; Fig. 19,
sec. 5.3.2: "the movement strategy was modified to pull the bottom surface of the plate").

Why the leading edge from below: the ball holds the plate by friction, so the plate turns about the ball as it
goes. Held behind its centre (pushed) it turns away from the travel, an unstable push: in SITL the plate turned
0.08 rad within 2 s and slid off its 5 cm rail correcting it. Held ahead of its centre (pulled) it trails the ball
like a towed load, turning back towards the pull by itself; the yaw feedback of eq 170 then steers the pull, with
n_2 = e_z x n_1 (a pull's n_2 motion turns the plate the other way than a push's). Pressing half the plate's weight
that near the edge (sec. 5.3.2) lifts its leading end: the plate then drags on its frames at its trailing end only
("to reduce the contact area between the plate and the black frames").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .feedback import E_Z, _scalar, _vec, travel_directions

CONTACTS = ("side", "bottom")


@dataclass(frozen=True)
class PlateGeometry:
    width: float           # m, extent along the plate's own x (scene default 0.8, sec. 5.3)
    depth: float           # m, extent along its own y
    thickness: float       # m (sec. 5.3.1: 0.05)

    def __post_init__(self):
        for name in ("width", "depth", "thickness"):
            _scalar(getattr(self, name), f"plate {name}")
            if not getattr(self, name) > 0:
                raise ValueError(f"plate {name} must be positive, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class ApproachPlan:
    n1: np.ndarray               # [3] travel direction (eq 170)
    n2: np.ndarray               # [3] n_1 x e_z
    contact: np.ndarray          # [3] end-effector centre at contact (world)
    pre_contact: np.ndarray      # [3] end-effector centre before contact: `standoff` back along the surface normal
    surface_normal: np.ndarray   # [3] unit normal of the touched face, pointing out of the plate towards the robot
    reaction: np.ndarray         # [3] f_eta of eq 177: |f_eta| along surface_normal (the plate pushes the robot away)
    contact_style: str


def edge_distance(n1, psi_obj: float, half_width: float, half_depth: float) -> float:
    """Distance from the plate centre to its boundary along -n_1 (the rectangle rotated by psi_obj)."""
    ax = np.array([np.cos(psi_obj), np.sin(psi_obj)])
    ay = np.array([-np.sin(psi_obj), np.cos(psi_obj)])
    d = np.asarray(n1, dtype=float)[:2]
    cand = []
    for a, h in ((ax, half_width), (ay, half_depth)):
        c = abs(float(d @ a))
        if c > 1e-12:
            cand.append(h / c)
    return min(cand)


def plan_approach(r_obj, z_obj_top: float, psi_obj: float, r_obj_des, plate: PlateGeometry, ee_radius: float,
                  contact_style: str = "side", standoff: float = 0.1, f_eta: float = 0.0,
                  edge_margin: float = 0.1) -> ApproachPlan:
    """Contact and pre-contact end-effector positions for moving the plate at (r_obj, psi_obj), top face at height
    z_obj_top, towards r_obj_des.

    side: the centre of the ball touches the trailing edge at mid-thickness: contact = r_obj - (s + radius) n_1 with s
      the centre-to-edge distance along -n_1; the pre-contact point is `standoff` further back. Normal = -n_1.
    bottom: the ball touches the bottom face `edge_margin` inside the leading edge: contact = r_obj + (s - margin) n_1
      at z = bottom - radius; the pre-contact point is `standoff` below it. Normal = -e_z; n_2 = e_z x n_1 (module
      docstring).
    """
    if contact_style not in CONTACTS:
        raise ValueError(f"unknown contact style '{contact_style}'; known: {', '.join(CONTACTS)}")
    r = _vec(r_obj, 2, "object position")
    z_top = _scalar(z_obj_top, "plate top height")
    psi = _scalar(psi_obj, "object yaw")
    radius = _scalar(ee_radius, "end-effector radius", nonneg=True)
    standoff = _scalar(standoff, "standoff", nonneg=True)
    f_eta = _scalar(f_eta, "f_eta", nonneg=True)
    margin = _scalar(edge_margin, "edge margin", nonneg=True)
    n1, n2 = travel_directions(r, r_obj_des)
    s = edge_distance(n1, psi, 0.5 * plate.width, 0.5 * plate.depth)
    centre = np.array([r[0], r[1], z_top - 0.5 * plate.thickness])
    if contact_style == "side":
        normal = -n1
        contact = centre - (s + radius) * n1
    else:
        if margin >= s:
            raise ValueError(f"edge margin {margin} m reaches the plate centre (edge {s:.3f} m away)")
        normal = -E_Z
        # the leading edge (a rectangle is as far from its centre along +n_1 as along -n_1): the ball pulls
        contact = centre + (s - margin) * n1 - (0.5 * plate.thickness + radius) * E_Z
        # pulled from ahead of its centre the plate trails the ball and turns towards the pull: the ball's n_2
        # motion turns it the other way than a push does, so n_2 is e_z x n_1 here (see feedback's docstring)
        n2 = -n2
    return ApproachPlan(n1=n1, n2=n2, contact=contact, pre_contact=contact + standoff * normal,
                        surface_normal=normal, reaction=f_eta * normal, contact_style=contact_style)
