"""Simulated robots that differ from their description (the flight stack keeps the description): one link heavier,
the whole CoG offset. Built from the description's explicit mapping, so the loader validates them."""
from __future__ import annotations

import numpy as np

from flightstack.model.robot_model import RobotModel
from params.frames import rot_from_rpy
from params.robot_description import RobotDescription, description_from_dict, description_to_dict


def heavier_link(desc: RobotDescription, link: int, extra_kg: float) -> RobotDescription:
    """`desc` with link `link`'s segment `extra_kg` heavier (its CoM unchanged)."""
    data = description_to_dict(desc)
    data["links"][link]["mass"] += extra_kg
    return description_from_dict(data, f"<{desc.name}, link {link} +{extra_kg} kg>")


def cog_offset(desc: RobotDescription, offset_root, pose: str = "normal") -> RobotDescription:
    """`desc` with every link segment's CoM moved so that the robot's CoG in `pose` moves by `offset_root` (root
    link frame) and the total mass stays: each segment moves by offset * M / sum(segment masses), expressed in its
    own link frame at that pose."""
    data = description_to_dict(desc)
    p = desc.pose(pose)
    model = RobotModel(desc)
    model.update(np.asarray(p.q, float), np.zeros(desc.n_links), np.zeros(desc.n_links), rot_from_rpy(*p.body_rpy))
    seg_mass = sum(l.body.mass for l in desc.links)
    shift = np.asarray(offset_root, float) * desc.total_mass / seg_mass
    for i, link in enumerate(data["links"]):
        link["com"] = list(np.asarray(link["com"], float) + model.link_R_root[i].T @ shift)
    return description_from_dict(data, f"<{desc.name}, CoG offset {list(offset_root)} m>")


def scaled_masses(desc: RobotDescription, scale: float) -> RobotDescription:
    """`desc` with every mass (links, gimbal modules, fans, inter-joints, end effectors) times `scale`."""
    data = description_to_dict(desc)
    for link in data["links"]:
        link["mass"] *= scale
        g = link["gimbal"]
        for key in ("roll_module", "pitch_module", "fans"):
            g[key]["mass"] *= scale
    for j in data["joints"]:
        j["inter_joint"]["mass"] *= scale
    for e in data["end_effectors"]:
        e["mass"] *= scale
    return description_from_dict(data, f"<{desc.name}, masses x {scale:g}>")
