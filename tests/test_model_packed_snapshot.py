"""snapshot_kernel.snapshot_update_packed (RobotModel.update's kernel, issue 11 item 4: two buffers instead of 36
array arguments) against snapshot_update on separate arrays, its previous form: bit for bit on every output and
on the skip decision, on random poses of every robot description, with payloads attached in between."""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.model.robot_model import RobotModel
from flightstack.model.snapshot_kernel import BUF_ARRAYS, snapshot_update
from params.frames import rot_from_rpy
from params.robot_description import MassBody, Payload, load_description

ROBOTS = sorted(str(p) for p in (Path(__file__).resolve().parents[1] / "params" / "robots").glob("*.yaml"))


def _separate(model):
    """snapshot_update's arguments as separate arrays (copies of the model's), its previous form."""
    a = model.arrays
    outs = [getattr(model, k).copy() for k in BUF_ARRAYS]
    consts = (a.link_length, a.joint_offset, a.link_mass, a.link_com, a.link_inertia, a.joint_mass, a.joint_com,
              a.joint_inertia, a.extra_link, a.extra_mass, a.extra_com, a.extra_inertia, a.gimbal, a.roll_inertia,
              a.pitch_inertia, a.total_mass)
    return outs, model._last_valid.copy(), consts


def _check(model, ref, q, phi, theta, R):
    outs, valid, consts = ref
    got = model.update(q, phi, theta, R)
    assert got is model
    r = snapshot_update(q, phi, theta, R, outs[-1], valid, *consts, *outs[:-1])
    assert r >= 0
    for name, b in zip(BUF_ARRAYS, outs):
        a = getattr(model, name)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert bool(valid[0]) == bool(model._last_valid[0])


def _pose(model, rng, scale=1.0):
    n = model.n
    return (rng.uniform(-1.6, 1.6, model.desc.n_joints) * scale, rng.uniform(-1.2, 1.2, n) * scale,
            rng.uniform(-1.6, 1.6, n) * scale, rot_from_rpy(*rng.uniform(-0.8, 0.8, 3)))


@pytest.mark.parametrize("path", ROBOTS)
def test_packed_update_is_snapshot_update_bit_for_bit(path):
    desc = load_description(path)
    model = RobotModel(desc)
    rng = np.random.default_rng(11)
    ref = _separate(model)
    pose = _pose(model, rng)
    for k in range(150):
        if k % 3 == 1:
            pose = tuple(x.copy() for x in pose)        # the same bits again: both skip
        elif k % 50 == 25:                               # a grasped object: the description's arrays change
            model.attach_payload(Payload(f"p{k}", desc.n_links - 1, MassBody(
                0.3, (0.4, 0.01, -0.02), (1e-3, 2e-3, 3e-3, 1e-4, 0.0, -2e-4))))
            ref = _separate(model)
        else:
            pose = _pose(model, rng)
        _check(model, ref, *pose)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(1e-3, 1e3), st.sampled_from(ROBOTS))
def test_packed_update_bit_for_bit_at_any_scale(seed, scale, path):
    model = RobotModel(load_description(path))
    _check(model, _separate(model), *_pose(model, np.random.default_rng(seed), scale))


def test_model_arrays_are_views_of_the_kernels_buffer():
    """Every array the kernel writes is the model's attribute itself (consumers read them after update)."""
    model = RobotModel(load_description())
    for name in BUF_ARRAYS:
        a = getattr(model, name)
        assert np.shares_memory(a, model._buf) and a.flags.c_contiguous and a.dtype == np.float64
    before = model.cog_root
    model.update(model.q + 0.1, model.phi, model.theta)
    assert model.cog_root is before and model._snap_args[34] is model.cog_root
