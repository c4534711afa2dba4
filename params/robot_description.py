"""Robot description: load and validate `params/robots/*.yaml` into typed, immutable objects.

Both the controller model (`flightstack.model`) and the simulator (`sim_bridge`) are built from these
objects, so this module imports nothing of the project. Loading is atomic: a description with a missing
key, an unknown key, a wrong type or an out-of-range value raises `DescriptionError` naming the file, the
key path, the value and what is allowed, and nothing is returned.
"""
from __future__ import annotations

import ast
import copy
import math
import operator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from params.yaml_load import safe_load as yaml_safe_load

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"
DEFAULT_ROBOT = ROBOTS_DIR / "dragon_quad.yaml"


class DescriptionError(ValueError):
    """A robot description that cannot be used; the message names file, key, value and what is allowed."""


# --------------------------------------------------------------------------------------------- typed objects
@dataclass(frozen=True)
class MassBody:
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]  # ixx iyy izz ixy ixz iyz about com

    def inertia_matrix(self):
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))


@dataclass(frozen=True)
class Fans:
    count: int
    mass: float
    offset_y: float
    inertia: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Gimbal:
    position: tuple[float, float, float]
    pitch_offset: float
    roll_module: MassBody
    pitch_module: MassBody
    fans: Fans
    roll_limit: tuple[float, float]
    pitch_limit: tuple[float, float]

    @property
    def roll_inertia_eq15(self) -> float:
        """I_phi = 2 m_rotor l^2 (eq 15), l = distance of a fan from the roll axis."""
        l2 = self.fans.offset_y ** 2 + self.pitch_offset ** 2
        return self.fans.count * self.fans.mass * l2


@dataclass(frozen=True)
class Link:
    name: str
    length: float
    body: MassBody
    gimbal: Gimbal


@dataclass(frozen=True)
class Joint:
    name: str
    offset: float
    inter_joint: MassBody
    pitch_limit: tuple[float, float]
    yaw_limit: tuple[float, float]


@dataclass(frozen=True)
class EndEffector:
    name: str
    link: int
    position: tuple[float, float, float]
    radius: float
    mass: float


@dataclass(frozen=True)
class Payload:
    name: str
    link: int
    body: MassBody


@dataclass(frozen=True)
class Site:
    link: int
    position: tuple[float, float, float]


@dataclass(frozen=True)
class Rotor:
    thrust_min: float
    thrust_max: float
    time_constant: float
    drag_torque_ratio: float


@dataclass(frozen=True)
class JointServo:
    max_torque: float
    max_speed: float
    servo_speed_limit: float
    kp: float
    kd: float
    armature: float
    damping: float
    count_scale: float
    count_zero: int
    torque_scale: float


@dataclass(frozen=True)
class GimbalServo:
    kp_roll: float
    kd_roll: float
    kp_pitch: float
    kd_pitch: float
    delay: float
    max_torque: float
    max_speed: float
    armature: float
    count_scale: float
    count_zero: int
    torque_scale: float


@dataclass(frozen=True)
class EscReference:
    voltage: float
    max_thrust: float  # N per fan at max duty
    poly: tuple[float, ...]  # pwm% = sum c_j (0.1 F_e)^j


@dataclass(frozen=True)
class Esc:
    duty_min: float
    duty_max: float
    duty_idle: float
    references: tuple[EscReference, ...]


@dataclass(frozen=True)
class Battery:
    cells: int
    cell_full_v: float
    cell_empty_v: float
    capacity_ah: float
    internal_resistance: float
    current_per_thrust: float


@dataclass(frozen=True)
class Pose:
    name: str
    q: tuple[float, ...]
    body_rpy: tuple[float, float, float]


@dataclass(frozen=True)
class RobotDescription:
    name: str
    source: str
    gravity: float
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    end_effectors: tuple[EndEffector, ...]
    payloads: tuple[Payload, ...]
    flight_controller: Site
    mocap: Site
    rotor: Rotor
    joint_servo: JointServo
    gimbal_servo: GimbalServo
    esc: Esc
    battery: Battery
    poses: dict[str, Pose] = field(hash=False, compare=False)

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def n_rotors(self) -> int:
        return len(self.links)

    @property
    def n_joints(self) -> int:
        """Number of joint angles: two (pitch, yaw) per inter-link joint."""
        return 2 * len(self.joints)

    @property
    def total_mass(self) -> float:
        m = sum(l.body.mass + l.gimbal.roll_module.mass + l.gimbal.pitch_module.mass
                + l.gimbal.fans.count * l.gimbal.fans.mass for l in self.links)
        m += sum(j.inter_joint.mass for j in self.joints)
        m += sum(e.mass for e in self.end_effectors) + sum(p.body.mass for p in self.payloads)
        return m

    def pose(self, name: str) -> Pose:
        try:
            return self.poses[name]
        except KeyError:
            known = ", ".join(sorted(self.poses))
            raise DescriptionError(f"unknown pose '{name}'; known poses: {known}") from None

    def with_payload(self, payload: Payload) -> "RobotDescription":
        if any(p.name == payload.name for p in self.payloads):
            raise DescriptionError(f"payload '{payload.name}' is already attached")
        _check_link_index(payload.link, self.n_links, f"payload '{payload.name}'")
        return replace(self, payloads=self.payloads + (payload,))

    def without_payload(self, name: str) -> "RobotDescription":
        if not any(p.name == name for p in self.payloads):
            raise DescriptionError(f"no payload named '{name}' is attached")
        return replace(self, payloads=tuple(p for p in self.payloads if p.name != name))


def _check_link_index(idx: int, n: int, what: str) -> None:
    if not -n <= idx < n:
        raise DescriptionError(f"{what}: link index {idx} out of range for {n} links")


# ----------------------------------------------------------------------------------------------- parsing
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def _eval_number_expr(text: str) -> float:
    """Evaluate a tiny arithmetic expression such as 'pi/2' or '-pi/4' (numbers, pi, + - * /)."""
    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        raise ValueError(text)
    return ev(ast.parse(text.strip(), mode="eval"))


class _Reader:
    """Walks a mapping with a key path for error messages, and rejects unknown keys."""

    def __init__(self, source: str, data: Any, path: str = ""):
        self.source, self.data, self.path = source, data, path

    def _err(self, key: str, value: Any, allowed: str) -> DescriptionError:
        where = f"{self.path}.{key}" if self.path else key
        return DescriptionError(f"{self.source}: key '{where}': value {value!r} is invalid; allowed: {allowed}")

    def mapping(self) -> dict:
        if not isinstance(self.data, dict):
            raise DescriptionError(f"{self.source}: key '{self.path or '<top>'}': value {self.data!r} is invalid; "
                                   f"allowed: a mapping")
        return self.data

    def check_keys(self, allowed: set[str]) -> None:
        extra = sorted(set(self.mapping()) - allowed)
        if extra:
            raise self._err(extra[0], self.data[extra[0]], "one of the known keys: " + ", ".join(sorted(allowed)))

    def raw(self, key: str) -> Any:
        d = self.mapping()
        if key not in d:
            where = f"{self.path}.{key}" if self.path else key
            raise DescriptionError(f"{self.source}: key '{where}' is missing")
        return d[key]

    def sub(self, key: str) -> "_Reader":
        return _Reader(self.source, self.raw(key), f"{self.path}.{key}" if self.path else key)

    def number(self, key: str, lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False) -> float:
        v = self.raw(key)
        x = _as_number(v)
        allowed = f"a number in {'(' if lo_open else '['}{lo}, {hi}]"
        if x is None or not math.isfinite(x) or x > hi or x < lo or (lo_open and x <= lo):
            raise self._err(key, v, allowed)
        return x

    def integer(self, key: str, lo: int, hi: int) -> int:
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self._err(key, v, f"an integer in [{lo}, {hi}]")
        return v

    def string(self, key: str) -> str:
        v = self.raw(key)
        if not isinstance(v, str) or not v:
            raise self._err(key, v, "a non-empty string")
        return v

    def vector(self, key: str, n: int | None = None, lo: float = -math.inf, hi: float = math.inf) -> tuple[float, ...]:
        v = self.raw(key)
        if not isinstance(v, list) or (n is not None and len(v) != n):
            raise self._err(key, v, f"a list of {n if n is not None else 'some'} numbers")
        out = []
        for e in v:
            x = _as_number(e)
            if x is None or not math.isfinite(x) or not lo <= x <= hi:
                raise self._err(key, v, f"a list of numbers in [{lo}, {hi}]")
            out.append(x)
        return tuple(out)

    def limits(self, key: str) -> tuple[float, float]:
        lo, hi = self.vector(key, 2, -2 * math.pi, 2 * math.pi)
        if lo >= hi:
            raise self._err(key, [lo, hi], "[lower, upper] with lower < upper, in [-2 pi, 2 pi]")
        return lo, hi


def _as_number(v: Any) -> float | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):
        try:
            return _eval_number_expr(v)
        except (ValueError, SyntaxError, ZeroDivisionError):
            return None
    return None


def _merge(defaults: dict, override: dict) -> dict:
    out = copy.deepcopy(defaults)
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _mass_body(r: _Reader) -> MassBody:
    r.check_keys({"mass", "com", "inertia"})
    inertia = r.vector("inertia", 6)
    if min(inertia[:3]) < 0:
        raise r._err("inertia", list(inertia), "non-negative principal moments ixx, iyy, izz")
    return MassBody(r.number("mass", 0.0, 100.0), r.vector("com", 3, -5, 5), inertia)


def _gimbal(r: _Reader) -> Gimbal:
    r.check_keys({"position", "pitch_offset", "roll_module", "pitch_module", "fans", "roll_limit", "pitch_limit"})
    f = r.sub("fans")
    f.check_keys({"count", "mass", "offset_y", "inertia"})
    fans = Fans(f.integer("count", 1, 8), f.number("mass", 0.0, 10.0, lo_open=True),
                f.number("offset_y", 0.0, 1.0), f.vector("inertia", 6))
    return Gimbal(r.vector("position", 3, -5, 5), r.number("pitch_offset", -1.0, 1.0),
                  _mass_body(r.sub("roll_module")), _mass_body(r.sub("pitch_module")), fans,
                  r.limits("roll_limit"), r.limits("pitch_limit"))


TOP_KEYS = {"name", "format_version", "gravity", "link_defaults", "links", "joint_defaults", "joints",
            "end_effectors", "payloads", "flight_controller", "mocap", "rotor", "joint_servo", "gimbal_servo",
            "esc", "battery", "poses"}


def description_from_dict(data: Any, source: str = "<dict>") -> RobotDescription:
    """Validate a parsed description mapping; raises DescriptionError, never returns a partial object."""
    top = _Reader(source, data)
    top.check_keys(TOP_KEYS)
    top.integer("format_version", 1, 1)

    link_defaults = top.raw("link_defaults") if "link_defaults" in top.mapping() else {}
    links_raw = top.raw("links")
    if not isinstance(links_raw, list) or len(links_raw) < 2:
        raise top._err("links", links_raw, "a list of at least 2 links")
    links = []
    for i, lr in enumerate(links_raw):
        if not isinstance(lr, dict):
            raise top._err(f"links[{i}]", lr, "a mapping")
        r = _Reader(source, _merge(link_defaults, lr), f"links[{i}]")
        r.check_keys({"name", "length", "mass", "com", "inertia", "gimbal"})
        body = MassBody(r.number("mass", 0.0, 100.0), r.vector("com", 3, -5, 5), r.vector("inertia", 6))
        links.append(Link(r.string("name"), r.number("length", 0.0, 5.0, lo_open=True), body, _gimbal(r.sub("gimbal"))))

    joint_defaults = top.raw("joint_defaults") if "joint_defaults" in top.mapping() else {}
    joints_raw = top.raw("joints")
    if not isinstance(joints_raw, list) or len(joints_raw) != len(links) - 1:
        raise top._err("joints", joints_raw, f"a list of exactly {len(links) - 1} joints (one fewer than links)")
    joints = []
    for i, jr in enumerate(joints_raw):
        if not isinstance(jr, dict):
            raise top._err(f"joints[{i}]", jr, "a mapping")
        r = _Reader(source, _merge(joint_defaults, jr), f"joints[{i}]")
        r.check_keys({"name", "offset", "inter_joint", "pitch_limit", "yaw_limit"})
        joints.append(Joint(r.string("name"), r.number("offset", 0.0, 1.0), _mass_body(r.sub("inter_joint")),
                            r.limits("pitch_limit"), r.limits("yaw_limit")))

    n = len(links)
    ees = []
    ee_raw = top.raw("end_effectors")
    if not isinstance(ee_raw, list):
        raise top._err("end_effectors", ee_raw, "a list")
    for i, er in enumerate(ee_raw):
        r = _Reader(source, er, f"end_effectors[{i}]")
        r.check_keys({"name", "link", "position", "radius", "mass"})
        li = r.integer("link", -n, n - 1)
        ees.append(EndEffector(r.string("name"), li % n, r.vector("position", 3, -5, 5), r.number("radius", 0.0, 1.0),
                               r.number("mass", 0.0, 10.0)))

    payloads = []
    pl_raw = top.raw("payloads") if "payloads" in top.mapping() else []
    if not isinstance(pl_raw, list):
        raise top._err("payloads", pl_raw, "a list")
    for i, pr in enumerate(pl_raw):
        r = _Reader(source, pr, f"payloads[{i}]")
        r.check_keys({"name", "link", "mass", "com", "inertia"})
        body = MassBody(r.number("mass", 0.0, 100.0), r.vector("com", 3, -5, 5), r.vector("inertia", 6))
        payloads.append(Payload(r.string("name"), r.integer("link", -n, n - 1) % n, body))

    def site(key: str) -> Site:
        r = top.sub(key)
        r.check_keys({"link", "position"})
        return Site(r.integer("link", -n, n - 1) % n, r.vector("position", 3, -5, 5))

    r = top.sub("rotor")
    r.check_keys({"thrust_min", "thrust_max", "time_constant", "drag_torque_ratio"})
    rotor = Rotor(r.number("thrust_min", 0.0, 1000.0), r.number("thrust_max", 0.0, 1000.0, lo_open=True),
                  r.number("time_constant", 0.0, 1.0), r.number("drag_torque_ratio", -1.0, 1.0))
    if rotor.thrust_min >= rotor.thrust_max:
        raise r._err("thrust_min", rotor.thrust_min, f"less than thrust_max ({rotor.thrust_max})")

    r = top.sub("joint_servo")
    r.check_keys({"max_torque", "max_speed", "servo_speed_limit", "kp", "kd", "armature", "damping",
                  "count_scale", "count_zero", "torque_scale"})
    joint_servo = JointServo(r.number("max_torque", 0, 1000, True), r.number("max_speed", 0, 100, True),
                             r.number("servo_speed_limit", 0, 100, True), r.number("kp", 0, 1e5, True),
                             r.number("kd", 0, 1e4), r.number("armature", 0, 10), r.number("damping", 0, 100),
                             r.number("count_scale", 0, 1, True), r.integer("count_zero", 0, 65535),
                             r.number("torque_scale", 0, 10, True))
    r = top.sub("gimbal_servo")
    r.check_keys({"kp_roll", "kd_roll", "kp_pitch", "kd_pitch", "delay", "max_torque", "max_speed", "armature",
                  "count_scale", "count_zero", "torque_scale"})
    gimbal_servo = GimbalServo(r.number("kp_roll", 0, 1e5, True), r.number("kd_roll", 0, 1e4),
                               r.number("kp_pitch", 0, 1e5, True), r.number("kd_pitch", 0, 1e4),
                               r.number("delay", 0, 1), r.number("max_torque", 0, 1000, True),
                               r.number("max_speed", 0, 1000, True), r.number("armature", 0, 10),
                               r.number("count_scale", 0, 1, True), r.integer("count_zero", 0, 65535),
                               r.number("torque_scale", 0, 10, True))

    r = top.sub("esc")
    r.check_keys({"duty_min", "duty_max", "duty_idle", "references"})
    refs_raw = r.raw("references")
    if not isinstance(refs_raw, list) or not refs_raw:
        raise r._err("references", refs_raw, "a non-empty list of {voltage, max_thrust, poly}")
    refs = []
    for i, rr in enumerate(refs_raw):
        e = _Reader(source, rr, f"esc.references[{i}]")
        e.check_keys({"voltage", "max_thrust", "poly"})
        refs.append(EscReference(e.number("voltage", 1, 100), e.number("max_thrust", 0, 1000, True), e.vector("poly")))
        if not 1 <= len(refs[-1].poly) <= 8:
            raise e._err("poly", list(refs[-1].poly), "1 to 8 polynomial coefficients")
    esc = Esc(r.number("duty_min", 0, 1), r.number("duty_max", 0, 1), r.number("duty_idle", 0, 1), tuple(refs))
    if not esc.duty_idle <= esc.duty_min < esc.duty_max:
        raise r._err("duty_min", esc.duty_min, "duty_idle <= duty_min < duty_max")
    # one fan count for every module: the ESC driver splits a module's thrust over its fans, the same for all
    counts = [link.gimbal.fans.count for link in links]
    for i, count in enumerate(counts):
        if count != counts[0]:
            raise _Reader(source, {}, f"links[{i}].gimbal.fans")._err(
                "count", count, f"the same fan count in every link ({counts[0]}, as links[0]): a module's thrust is "
                                "split over its fans by one ESC map")
    # thrust_max a module's fans can give: at the best reference (full duty), count x max_thrust per fan
    best = max(ref.max_thrust for ref in esc.references)
    if rotor.thrust_max > counts[0] * best + 1e-9:
        raise top.sub("rotor")._err("thrust_max", rotor.thrust_max,
                                    f"at most what a module's {counts[0]} fan(s) give at full duty, "
                                    f"{counts[0] * best:g} N ({counts[0]} x esc.references max_thrust {best:g} N)")

    r = top.sub("battery")
    r.check_keys({"cells", "cell_full_v", "cell_empty_v", "capacity_ah", "internal_resistance", "current_per_thrust"})
    battery = Battery(r.integer("cells", 1, 24), r.number("cell_full_v", 1, 10), r.number("cell_empty_v", 1, 10),
                      r.number("capacity_ah", 0, 1000, True), r.number("internal_resistance", 0, 10),
                      r.number("current_per_thrust", 0, 100))

    poses = {}
    pr = top.sub("poses")
    for name in pr.mapping():
        p = pr.sub(name)
        p.check_keys({"q", "body_rpy"})
        q = p.vector("q", 2 * len(joints), -2 * math.pi, 2 * math.pi)
        rpy = p.vector("body_rpy", 3, -2 * math.pi, 2 * math.pi) if "body_rpy" in p.mapping() else (0.0, 0.0, 0.0)
        for k, (j, qv) in enumerate(zip([jj for jj in joints for _ in (0, 1)], q)):
            lo, hi = j.pitch_limit if k % 2 == 0 else j.yaw_limit
            if not lo <= qv <= hi:
                raise p._err("q", list(q), f"joint angles within the joint limits ({j.name}: [{lo}, {hi}])")
        poses[str(name)] = Pose(str(name), q, rpy)

    return RobotDescription(top.string("name"), source, top.number("gravity", 0.0, 100.0), tuple(links),
                            tuple(joints), tuple(ees), tuple(payloads), site("flight_controller"), site("mocap"),
                            rotor, joint_servo, gimbal_servo, esc, battery, poses)


MAX_FILE_BYTES = 1 << 20       # the quad's description is ~10 kB


def load_description(path: str | Path | None = None) -> RobotDescription:
    """Load a robot description file (default: the quad of the paper)."""
    p = Path(path) if path is not None else DEFAULT_ROBOT
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise DescriptionError(f"{p}: cannot read: {e.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise DescriptionError(f"{p}: larger than {MAX_FILE_BYTES // 1024} KiB; not a robot description")
    try:
        if b"\0" in raw:
            raise UnicodeDecodeError("utf-8", raw, raw.index(0), raw.index(0) + 1, "NUL byte")
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise DescriptionError(f"{p}: not a text (YAML) robot description ({e.reason} at byte {e.start})") from None
    try:
        data = yaml_safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        raise DescriptionError(f"{p}:{line}: malformed YAML: {getattr(e, 'problem', e)}") from None
    return description_from_dict(data, str(p))


def raw_description(path: str | Path | None = None) -> dict:
    """The parsed YAML mapping (for tools that derive variants, e.g. an N-link chain in tests)."""
    return yaml_safe_load(Path(path or DEFAULT_ROBOT).read_text())


def chain_description(n_links: int, base: str | Path | None = None) -> RobotDescription:
    """An N-link variant of a description: same module repeated, poses 'straight' and 'normal' regenerated."""
    data = raw_description(base)
    proto = data["links"][1] if len(data["links"]) > 1 else data["links"][0]
    data["links"] = [dict(proto, name=f"link{i + 1}") for i in range(n_links)]
    data["joints"] = [{"name": f"joint{i + 1}"} for i in range(n_links - 1)]
    data["poses"] = {"straight": {"q": [0.0] * (2 * (n_links - 1))},
                     "normal": {"q": [0.0, 2 * math.pi / n_links] * (n_links - 1)}}
    return description_from_dict(data, f"<{n_links}-link chain>")


def description_to_dict(desc: RobotDescription) -> dict:
    """The explicit mapping form of a description (no *_defaults); description_from_dict of it gives it back."""
    def body(b: MassBody) -> dict:
        return {"mass": b.mass, "com": list(b.com), "inertia": list(b.inertia)}

    def link(l: Link) -> dict:
        g = l.gimbal
        return {"name": l.name, "length": l.length, "mass": l.body.mass, "com": list(l.body.com),
                "inertia": list(l.body.inertia),
                "gimbal": {"position": list(g.position), "pitch_offset": g.pitch_offset,
                           "roll_module": body(g.roll_module), "pitch_module": body(g.pitch_module),
                           "fans": {"count": g.fans.count, "mass": g.fans.mass, "offset_y": g.fans.offset_y,
                                    "inertia": list(g.fans.inertia)},
                           "roll_limit": list(g.roll_limit), "pitch_limit": list(g.pitch_limit)}}

    def dc(obj) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in obj.__dict__.items()}

    return {
        "name": desc.name, "format_version": 1, "gravity": desc.gravity,
        "links": [link(l) for l in desc.links],
        "joints": [{"name": j.name, "offset": j.offset, "inter_joint": body(j.inter_joint),
                    "pitch_limit": list(j.pitch_limit), "yaw_limit": list(j.yaw_limit)} for j in desc.joints],
        "end_effectors": [dc(e) for e in desc.end_effectors],
        "payloads": [{"name": p.name, "link": p.link, **body(p.body)} for p in desc.payloads],
        "flight_controller": dc(desc.flight_controller), "mocap": dc(desc.mocap),
        "rotor": dc(desc.rotor), "joint_servo": dc(desc.joint_servo), "gimbal_servo": dc(desc.gimbal_servo),
        "esc": {"duty_min": desc.esc.duty_min, "duty_max": desc.esc.duty_max, "duty_idle": desc.esc.duty_idle,
                "references": [dc(r) for r in desc.esc.references]},
        "battery": dc(desc.battery),
        "poses": {n: {"q": list(p.q), "body_rpy": list(p.body_rpy)} for n, p in desc.poses.items()},
    }
