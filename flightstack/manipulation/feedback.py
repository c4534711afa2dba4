"""End-effector position feedback from the object pose (eqs 169-172) and the contact wrench of eq 177.

The object moves in SE(2) on its support surface (a hatch plate on its frame): position r_obj in the horizontal
plane and yaw psi_obj about the world z, as the motion capture sees it. n_1 is the travel direction (horizontal,
unit), n_2 = n_1 x e_z the orthogonal one in the plane.

Why n_2 = n_1 x e_z: the end effector pushes the object at a point behind its centre along -n_1. Moving that
point by +d along n_2 = n_1 x e_z turns the push force F n_1 into a yaw moment
(d n_2) x (F n_1) = d F (n_1 x e_z) x n_1 = +d F e_z, so a positive k_psi with e_psi > 0 (yaw must grow) turns the
object the right way: eq 170's sign holds with k_psi >= 0. A pull from below (approach.py, bottom) holds the
object ahead of its centre by friction: the object trails the pull, so moving the ball along +d n_2 turns it the
other way, and its n_2 is e_z x n_1 (approach.plan_approach sets it).
"""
from __future__ import annotations

import numpy as np

E_Z = np.array([0.0, 0.0, 1.0])
_MIN_STEP = 1e-9       # m: below this |Delta r| the travel direction of eq 177 is undefined


def _vec(v, n: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite numbers, got {v!r}")
    return a


def _scalar(v, name: str, nonneg: bool = False) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {v!r}") from None
    if not np.isfinite(x) or (nonneg and x < 0):
        raise ValueError(f"{name} must be a finite number{' >= 0' if nonneg else ''}, got {v!r}")
    return x


def wrap_angle(a: float) -> float:
    """a wrapped into [-pi, pi)."""
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


def saturate(value: float, limit: float) -> float:
    """sat(value, limit) of eq 170: value clipped to [-limit, limit] (limit >= 0)."""
    limit = _scalar(limit, "saturation limit", nonneg=True)
    return float(np.clip(_scalar(value, "saturated value"), -limit, limit))


def object_pose_from_mocap(position, quaternion_wxyz) -> tuple[np.ndarray, float]:
    """(r_obj [x, y], psi_obj) of the object from its motion-capture pose (ENU position, quaternion w, x, y, z):
    psi is the yaw of the body x axis projected on the horizontal plane (the object lies flat, SE(2))."""
    p = _vec(position, 3, "object position")
    q = _vec(quaternion_wxyz, 4, "object quaternion (w, x, y, z)")
    nq = np.linalg.norm(q)
    if not nq > 1e-9:
        raise ValueError("object quaternion has zero norm")
    w, x, y, z = q / nq
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return p[:2].copy(), float(psi)


def travel_directions(r_obj, r_obj_des) -> tuple[np.ndarray, np.ndarray]:
    """(n_1, n_2) of eq 170 as 3-vectors: n_1 the horizontal unit vector from the object towards its goal,
    n_2 = n_1 x e_z. Fixed when the manipulation starts (the paper's Fig. 26)."""
    d = _vec(r_obj_des, 2, "object goal position") - _vec(r_obj, 2, "object position")
    norm = np.linalg.norm(d)
    if not norm > 1e-6:
        raise ValueError("the object is already at its goal position: no travel direction n_1")
    n1 = np.array([d[0] / norm, d[1] / norm, 0.0])
    return n1, np.cross(n1, E_Z)


def position_error(r_obj_des, r_obj, n1) -> float:
    """e_r(t) = (r_obj^des - r_obj(t)) . n_1 (eq 171), in the horizontal plane."""
    d = _vec(r_obj_des, 2, "object goal position") - _vec(r_obj, 2, "object position")
    n = _vec(n1, 3, "n_1")
    return float(d[0] * n[0] + d[1] * n[1])


def yaw_error(psi_obj_des, psi_obj) -> float:
    """e_psi(t) = psi_obj^des - psi_obj(t) (eq 172), wrapped into [-pi, pi)."""
    return wrap_angle(_scalar(psi_obj_des, "object goal yaw") - _scalar(psi_obj, "object yaw"))


def end_effector_step(e_r: float, e_psi: float, n1, n2, e_r_max: float, e_psi_max: float, k_psi: float) -> np.ndarray:
    """Delta r(t) = n_1 sat(e_r, e-bar_r) + n_2 k_psi sat(e_psi, e-bar_psi) (eq 170), a world 3-vector."""
    k = _scalar(k_psi, "k_psi", nonneg=True)
    return (_vec(n1, 3, "n_1") * saturate(e_r, e_r_max)
            + _vec(n2, 3, "n_2") * k * saturate(e_psi, e_psi_max))


def end_effector_target(r_ee, delta_r) -> np.ndarray:
    """r_ee(t+1) = r_ee(t) + Delta r(t) (eq 169)."""
    return _vec(r_ee, 3, "end-effector position") + _vec(delta_r, 3, "Delta r")


def object_feedback(r_obj, psi_obj, r_obj_des, psi_obj_des, n1, n2, cfg) -> tuple[np.ndarray, float, float]:
    """Eqs 170-172 in one call: (Delta r, e_r, e_psi) from the measured object pose and its goal, with the gains and
    saturations of `cfg` (a ManipulationConfig: e_r_max, e_psi_max, k_psi of Table 2)."""
    e_r = position_error(r_obj_des, r_obj, n1)
    e_psi = yaw_error(psi_obj_des, psi_obj)
    return end_effector_step(e_r, e_psi, n1, n2, cfg.e_r_max, cfg.e_psi_max, cfg.k_psi), e_r, e_psi


def unloaded_friction(f_fric: float, object_mass: float, gravity: float, lift: float) -> float:
    """The sliding friction of eq 177 when the end effector carries `lift` N of the object's weight (sec. 5.3.2:
    f_eta pressed up from below): Coulomb friction scales with the normal load left on the support,
    f_fric (m g - lift) / (m g), never below 0 (f_fric is measured with the whole weight on it, sec. 5.3; Appendix E
    estimates the friction "feed-forwardly" from the friction coefficient and the object mass)."""
    f = _scalar(f_fric, "f_fric", nonneg=True)
    w = _scalar(object_mass, "object mass", nonneg=True) * _scalar(gravity, "gravity", nonneg=True)
    up = _scalar(lift, "lift", nonneg=True)
    if not w > 0:
        raise ValueError("the object's weight must be positive")
    return f * max(0.0, 1.0 - up / w)


def contact_force(delta_r, f_fric: float, f_eta) -> np.ndarray:
    """f_ee(t) = -f_fric Delta r / |Delta r| + f_eta (eq 177): the force the object exerts ON the end effector
    (world frame) while it slides at constant velocity along Delta r. f_eta is the contact normal reaction (a world
    3-vector; see approach.ApproachPlan.reaction). When |Delta r| vanishes the object stands still and the sliding
    friction term is dropped (its direction is undefined)."""
    d = _vec(delta_r, 3, "Delta r")
    f = _vec(f_eta, 3, "f_eta").copy()
    norm = np.linalg.norm(d)
    if norm > _MIN_STEP:
        f -= _scalar(f_fric, "f_fric", nonneg=True) * d / norm
    return f


def contact_wrench(model_link: int, point_in_link, delta_r, f_fric: float, f_eta):
    """Eq 177 as the controller takes external wrenches (flightstack.control.external.ExternalWrench, compensated by
    the feed-forward of eqs 25 and 29): force on the robot at the end-effector point fixed to `model_link`."""
    from flightstack.control.external import ExternalWrench
    f = contact_force(delta_r, f_fric, f_eta)
    p = _vec(point_in_link, 3, "end-effector point")
    return ExternalWrench(int(model_link), tuple(float(v) for v in p), tuple(float(v) for v in f))
