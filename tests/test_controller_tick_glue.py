"""Controller.cog_state's one-call common tick (snapshot_kernel.cog_state_still, issue 11 item 4) against its
previous form, the Python stillness test and cog_state_into on separate arrays: the same CogState bits and the same
choice between the still and the moving path, on random states and joint rates (NaN, still, moving, none)."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st

from flightstack.control.controller import CogState, Controller
from flightstack.model.robot_model import RobotModel
from flightstack.model.snapshot_kernel import cog_state_into
from flightstack.parameters import ParameterRegistry
from params.frames import rot_from_rpy
from params.robot_description import load_description

DESC = load_description()


def previous_cog_state(ctl, root_position, root_velocity, R_world_root, omega_root, joint_rates=None):
    """Controller.cog_state at 037eaba."""
    m = ctl.model
    v_root = np.asarray(root_velocity, float)
    R = np.asarray(R_world_root, float)
    if joint_rates is not None and max(map(abs, np.asarray(joint_rates[0], float).tolist()), default=0.0) > 5e-3:
        qd, phid, thetad = (np.asarray(x, float) for x in joint_rates)
        h = 0.01
        rate_model = RobotModel(m.desc)
        rate_model.update(m.q + h * qd, m.phi + h * phid, m.theta + h * thetad)
        v_root = v_root + R @ ((rate_model.cog_root - m.cog_root) / h)
    out = CogState(np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(3))
    cog_state_into(np.asarray(root_position, float), v_root, R, np.asarray(omega_root, float), m.cog_root,
                   m.R_des, out.position, out.velocity, out.R, out.omega)
    return out


def _rates(rng, kind, n_joints, n_links):
    if kind == "none":
        return None
    qd = {"still": rng.uniform(-4e-3, 4e-3, n_joints), "moving": rng.uniform(-0.5, 0.5, n_joints),
          "edge": np.full(n_joints, 5e-3)}.get(kind)
    if kind in ("nan_first", "nan_later"):
        qd = rng.uniform(-0.02, 0.02, n_joints)
        qd[0 if kind == "nan_first" else n_joints - 1] = math.nan
    return qd, rng.uniform(-0.3, 0.3, n_links), rng.uniform(-0.3, 0.3, n_links)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2 ** 32 - 1),
       st.sampled_from(["none", "still", "moving", "edge", "nan_first", "nan_later"]))
def test_cog_state_is_the_previous_form_bit_for_bit(seed, kind):
    rng = np.random.default_rng(seed)
    ctl = Controller(DESC, ParameterRegistry())
    n = DESC.n_links
    ctl.update_model(rng.uniform(-1.5, 1.5, DESC.n_joints), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n),
                     tuple(rng.uniform(-0.5, 0.5, 3)))
    args = (rng.normal(0, 2, 3), rng.normal(0, 1, 3), rot_from_rpy(*rng.uniform(-3, 3, 3)), rng.normal(0, 2, 3),
            _rates(rng, kind, DESC.n_joints, n))
    got, ref = ctl.cog_state(*args), previous_cog_state(ctl, *args)
    for name in ("position", "velocity", "R", "omega"):
        a, b = getattr(got, name), getattr(ref, name)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert got.R.flags.c_contiguous


def test_cog_state_takes_sequences_and_keeps_each_state_its_own():
    ctl = Controller(DESC, ParameterRegistry())
    a = ctl.cog_state([0.1, 0.2, 1.0], (0.0, 0.1, 0.0), np.eye(3).tolist(), [0.0, 0.0, 0.3])
    b = previous_cog_state(ctl, [0.1, 0.2, 1.0], (0.0, 0.1, 0.0), np.eye(3).tolist(), [0.0, 0.0, 0.3])
    keep = a.position.copy()
    ctl.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    assert a.position.tobytes() == keep.tobytes() == b.position.tobytes()
    assert a.R.tobytes() == b.R.tobytes() and a.omega.tobytes() == b.omega.tobytes()
