"""Random hover-like allocation cases shared by the control tests and the benchmark."""
import numpy as np

from flightstack.model.robot_model import RobotModel
from params.frames import rot_from_rpy


def random_case(desc, rng, model=None, wrench_scale=1.0):
    """A random joint configuration within limits (|q| <= 1.5, yaws biased to bend the chain), a random level-ish
    body attitude and a hover-like truncated wrench w_tr plus a D-term perturbation for w_des."""
    model = model or RobotModel(desc)
    q = rng.uniform(-1.2, 1.2, desc.n_joints)
    rpy = rng.uniform(-0.3, 0.3, 3)
    model.update(q, np.zeros(desc.n_links), np.zeros(desc.n_links), rot_from_rpy(*rpy))
    mg = model.mass * desc.gravity
    w_tr = np.r_[rng.normal(0, 2.0, 2) * wrench_scale, mg + rng.normal(0, 3.0) * wrench_scale,
                 rng.normal(0, 0.3, 3) * wrench_scale]
    w_des = w_tr + np.r_[rng.normal(0, 1.0, 3), rng.normal(0, 0.1, 3)] * wrench_scale
    return model, w_tr, w_des
