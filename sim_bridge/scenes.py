"""Scenes around the robot: `empty` (floor), `plate` (hatch plate on a frame), `hatch` (the plate resting at two
edges on raised frames, open underneath: paper 5.3.2), `box` and `cylinder` (held in the air by a scripted hand
that releases them on command, for hand-over grasping).

World frame ENU, floor at z = 0. Objects are free rigid bodies measured by the (simulated) motion capture.
The hand is a MuJoCo mocap body welded to the object; `release` deactivates the weld, `grab` re-welds the
object where it is.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim_bridge.collision import WORLD_CONAFFINITY, WORLD_CONTYPE

SCENES = ("empty", "plate", "hatch", "box", "cylinder")


@dataclass(frozen=True)
class SceneOptions:
    """Scene parameters. `object_position` is the ENU position of the plate centre (on its frame) or of the
    held object's centre; None = the scene's default."""
    object_position: tuple[float, float, float] | None = None
    plate_friction_force: float = 3.5  # N, sliding friction of the 1 kg plate (paper 5.3)
    plate_mass: float = 1.0
    plate_width: float = 0.8
    plate_thickness: float = 0.05
    frame_height: float = 0.05  # hatch frame rails the plate rests on
    frame_rail_width: float = 0.05
    floor_friction: float = 1.0
    # hatch scene (paper 5.3.2, Fig. 19: "the robot was under the plate"; the paper gives no height): the plate's
    # bottom face this high. Assumption, from our quad, not the paper: it hovers at TKOFF_ALT 1.0 m with its rods at
    # 1.03 m and its fan ducts' tops at ~1.10 m, so 1.2 m leaves it under the 0.05 m rails with ~5 cm to spare.
    hatch_height: float = 1.2
    # rails run along y (the travel, n_1 = -y in tools/sitl/scenario_plate.py), from this far beyond the plate's
    # -y edge (room for the paper's 0.6 m travel and more) ...
    hatch_travel_room: float = 1.0
    # ... to this far beyond its +y edge, where their posts stand clear of the robot's takeoff footprint (the quad
    # in the normal form spans ~0.7 m behind its tail ball)
    hatch_rear_room: float = 1.6
    # box/cylinder and hatch: MuJoCo's elliptic friction cone with impratio 10, its documented setting for grasping
    # (issue 13, _add_held_object; the hatch's ball holds the plate by friction, _add_hatch); False = MuJoCo's
    # defaults (pyramidal, 1), the world these scenes had before
    grasp_elliptic_cone: bool = True

    def __post_init__(self):
        if self.object_position is not None:
            p = tuple(float(v) for v in self.object_position)
            if len(p) != 3 or not all(np.isfinite(p)):
                raise ValueError(f"object position must be 3 finite numbers, got {self.object_position!r}")
        for name in ("plate_friction_force", "plate_mass", "plate_width", "plate_thickness", "frame_height",
                     "frame_rail_width", "floor_friction", "hatch_height", "hatch_travel_room",
                     "hatch_rear_room"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"scene option {name}={v!r} must be a positive number")


@dataclass(frozen=True)
class SceneObject:
    name: str
    body: str
    held: bool  # starts in the hand


@dataclass
class SceneInfo:
    name: str
    objects: tuple[SceneObject, ...] = ()
    hand_body: str | None = None
    hand_weld: str | None = None
    plate_body: str | None = None
    plate_friction: float = 0.0  # Coulomb coefficient of the plate contact
    object_position: tuple[float, float, float] | None = None
    extras: dict = field(default_factory=dict)


DEFAULT_OBJECT_POSITION = {"plate": (1.2, 0.0, 0.0), "hatch": (0.0, -0.75, 0.0), "box": (1.0, 0.0, 1.0), "cylinder": (1.0, 0.0, 1.0)}


def _world_geom(body, gtype, size, pos, friction, name="", rgba=(0.5, 0.5, 0.5, 1)):
    g = body.add_geom()
    g.name, g.type, g.size, g.pos = name, gtype, list(size), list(pos)
    g.contype, g.conaffinity, g.condim = WORLD_CONTYPE, WORLD_CONAFFINITY, 3
    g.friction = [friction, 0.005, 0.0001]
    g.rgba = list(rgba)
    return g


def add_scene(spec: mujoco.MjSpec, scene: str, options: SceneOptions | None = None) -> SceneInfo:
    """Add floor, light and the scene's objects to `spec`; returns what the simulator needs to address them."""
    if scene not in SCENES:
        raise ValueError(f"unknown scene '{scene}'; known scenes: {', '.join(SCENES)}")
    o = options or SceneOptions()
    wb = spec.worldbody
    floor = _world_geom(wb, mujoco.mjtGeom.mjGEOM_PLANE, [10.0, 10.0, 0.1], [0, 0, 0], o.floor_friction, "floor",
                        rgba=(0.35, 0.4, 0.45, 1))
    floor.group = 0
    light = wb.add_light()
    light.pos, light.dir = [0, 0, 4], [0, 0, -1]
    cam = wb.add_camera()
    cam.name, cam.pos = "overview", [2.8, -2.8, 2.2]
    cam.mode = mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY
    cam.targetbody = spec.worldbody.first_body().name if spec.worldbody.first_body() is not None else "world"
    if scene == "empty":
        return SceneInfo("empty")
    pos = tuple(o.object_position) if o.object_position is not None else DEFAULT_OBJECT_POSITION[scene]
    if scene == "plate":
        return _add_plate(spec, o, pos)
    if scene == "hatch":
        return _add_hatch(spec, o, pos)
    return _add_held_object(spec, scene, pos, o.grasp_elliptic_cone)


def _add_plate(spec, o: SceneOptions, pos) -> SceneInfo:
    wb = spec.worldbody
    g = 9.80665 if spec.option.gravity[2] == 0 else -spec.option.gravity[2]
    mu = o.plate_friction_force / (o.plate_mass * g)
    half, h, w = 0.5 * o.plate_width, o.frame_height, o.frame_rail_width
    cx, cy, z0 = pos
    # the hatch frame: four rails under the plate's edges (the plate rests on them, paper 5.3)
    for k, (dx, dy, sx, sy) in enumerate([(half - w / 2, 0, w / 2, half), (-(half - w / 2), 0, w / 2, half),
                                          (0, half - w / 2, half - w, w / 2), (0, -(half - w / 2), half - w, w / 2)]):
        _world_geom(wb, mujoco.mjtGeom.mjGEOM_BOX, [sx, sy, h / 2], [cx + dx, cy + dy, z0 + h / 2], mu,
                    f"hatch_frame{k}", rgba=(0.05, 0.05, 0.05, 1))
    # the plate slides onto the floor (friction floor_friction): its own friction governs all its contacts
    # (priority), so it slides with mu * m * g everywhere
    return _add_plate_body(spec, o, (cx, cy, z0 + h + o.plate_thickness / 2), mu, "plate", pos, priority=1)


def _add_hatch(spec, o: SceneOptions, pos) -> SceneInfo:
    """Paper 5.3.2 (Fig. 19): the 1 kg, 0.8 m hatch plate resting at its two edges parallel to the travel (y) on
    two raised black frames, open underneath ("there was no rail under the plate", sec. 5.3), its bottom face at
    `hatch_height`. Each frame: a rail (frame_rail_width wide, frame_height tall, its top at hatch_height) on two
    posts at its ends. `pos` = the plate centre's (x, y) and the floor height z under it."""
    wb = spec.worldbody
    g = 9.80665 if spec.option.gravity[2] == 0 else -spec.option.gravity[2]
    mu = o.plate_friction_force / (o.plate_mass * g)
    half, h, w, top = 0.5 * o.plate_width, o.frame_height, o.frame_rail_width, o.hatch_height
    if top <= h:
        raise ValueError(f"hatch height {top} m must exceed the rail height {h} m")
    cx, cy, z0 = pos
    y0, y1 = cy - half - o.hatch_travel_room, cy + half + o.hatch_rear_room
    black = (0.05, 0.05, 0.05, 1)
    for k, side in enumerate((1.0, -1.0)):
        x = cx + side * (half - w / 2)
        _world_geom(wb, mujoco.mjtGeom.mjGEOM_BOX, [w / 2, (y1 - y0) / 2, h / 2], [x, (y0 + y1) / 2, z0 + top - h / 2],
                    mu, f"hatch_rail{k}", rgba=black)
        post_h = top - h
        for j, y in enumerate((y0 + w / 2, y1 - w / 2)):
            _world_geom(wb, mujoco.mjtGeom.mjGEOM_BOX, [w / 2, w / 2, post_h / 2], [x, y, z0 + post_h / 2], mu,
                        f"hatch_post{k}{j}", rgba=black)
    # no priority here: the plate touches only the rails (both mu: the paper's 3.5 N) and the end effector, whose
    # contact takes the larger coefficient, the robot's (MuJoCo's default 1.0 for its geoms, sim_bridge/model.py;
    # the paper gives none, its sponge balls were "designed with the aim of obtaining sufficient friction", sec. 5).
    # With the plate's priority the ball would pull on its bottom face with the plate's 0.36, below what moving
    # it takes under f_eta (sec. 5.3.2); the side push (normal to the edge) does not depend on it.
    # the ball holds the plate by friction alone (the pull of sec. 5.3.2) for the whole move: with MuJoCo's default
    # pyramidal cone and impratio 1 its soft friction creeps under that sustained tangential load (the ball slid
    # 5 cm off the plate's edge at |f_t| / f_n = 0.4, below mu = 1); the elliptic cone with impratio 10 is MuJoCo's
    # documented setting for such holds (as for the grasp scenes, _add_held_object), the slide limit unchanged
    if o.grasp_elliptic_cone:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0
    return _add_plate_body(spec, o, (cx, cy, z0 + top + o.plate_thickness / 2), mu, "hatch", pos, priority=0)


def _add_plate_body(spec, o: SceneOptions, centre, mu: float, scene: str, pos, priority: int) -> SceneInfo:
    plate = spec.worldbody.add_body()
    plate.name = "plate"
    plate.pos = list(centre)
    fj = plate.add_freejoint()
    fj.name = "plate_free"
    geom = plate.add_geom()
    geom.name, geom.type = "plate", mujoco.mjtGeom.mjGEOM_BOX
    geom.size = [0.5 * o.plate_width, 0.5 * o.plate_width, o.plate_thickness / 2]
    geom.mass = o.plate_mass
    geom.contype, geom.conaffinity, geom.condim = WORLD_CONTYPE, WORLD_CONAFFINITY, 3
    geom.friction = [mu, 0.005, 0.0001]
    geom.priority = priority
    geom.rgba = [0.75, 0.6, 0.3, 1]
    return SceneInfo(scene, (SceneObject("plate", "plate", False),), plate_body="plate", plate_friction=mu,
                     object_position=pos)


def _add_held_object(spec, scene: str, pos, elliptic_cone: bool = True) -> SceneInfo:
    wb = spec.worldbody
    obj = wb.add_body()
    obj.name = scene
    obj.pos = list(pos)
    fj = obj.add_freejoint()
    fj.name = f"{scene}_free"
    geom = obj.add_geom()
    geom.name = scene
    if scene == "box":  # paper 5.4: 0.32 kg, 0.2 m wide
        geom.type, geom.size, geom.mass = mujoco.mjtGeom.mjGEOM_BOX, [0.1, 0.1, 0.1], 0.32
        geom.rgba = [0.8, 0.3, 0.2, 1]
    else:  # paper 5.4: 1.0 kg, 0.125 m diameter
        geom.type, geom.size, geom.mass = mujoco.mjtGeom.mjGEOM_CYLINDER, [0.0625, 0.125, 0], 1.0
        geom.rgba = [0.2, 0.7, 0.3, 1]
    geom.contype, geom.conaffinity = WORLD_CONTYPE, WORLD_CONAFFINITY
    geom.condim = 4  # torsional friction helps a two-point squeeze grasp
    geom.friction = [1.0, 0.01, 0.0001]
    hand = wb.add_body()
    hand.name, hand.mocap, hand.pos = "hand", True, list(pos)
    eq = spec.add_equality()
    eq.name, eq.type, eq.objtype = "hand_grip", mujoco.mjtEq.mjEQ_WELD, mujoco.mjtObj.mjOBJ_BODY
    eq.name1, eq.name2 = "hand", scene
    # anchor 0, relpose = identity: the object is held at the hand's pose
    eq.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1] + [0.0] * (len(eq.data) - 11)
    eq.active = True
    # MuJoCo's soft friction creeps under a sustained tangential load: with the default pyramidal cone and impratio 1
    # the 0.32 kg box slid out of a 6 N two-ball grip (mu = 1, capacity 12 N) at ~1 cm/s (SITL, issue 13). An
    # elliptic cone with impratio 10 is MuJoCo's documented setting for grasping (friction as stiff as the normal
    # constraint; the slide limit mu * f_n is unchanged), so a hold below the limit holds
    if elliptic_cone:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0
    return SceneInfo(scene, (SceneObject(scene, scene, True),), hand_body="hand", hand_weld="hand_grip",
                     object_position=pos)
