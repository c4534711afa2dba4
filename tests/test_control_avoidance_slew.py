"""Singularity avoidance while the pose moves: the Delta-phi found mid-transformation is searched again when it
misses the bounds in the final pose (failed before: the rhombus reached by a slewing attitude kept tau'_min 0.131
< 0.15 with the offset found on the way)."""
import numpy as np

from flightstack.control import two_stage as ts
from flightstack.model.robot_model import RobotModel

from .test_control_allocation import run
from .test_control_strategies import QUAD, default_cfg, hover


def test_offset_is_searched_again_after_a_slew_into_the_rhombus():
    cfg = default_cfg(ALLOC_SR_ENABLE=0)
    step = cfg[ts.CFG_SING_STEP]
    pose = QUAD.pose("rhombus")
    sing = np.zeros(ts.N_SING)
    phi, theta = np.zeros(4), np.zeros(4)
    slew, settle = 900, 300         # the commander's 0.2 rad/s attitude slew at 100 Hz: ~8 s to the rhombus
    offsets, infos = [], []
    for k in range(slew + settle):
        m = RobotModel(QUAD).update(pose.q, phi, theta)
        m.set_pose_attitude(tuple(np.array(pose.body_rpy) * min(1.0, k / slew)))
        w = hover(m)
        _, phi, theta, _, _, info = run(ts.METHOD_PROPOSED, m, w, w, phi0=phi, theta0=theta, cfg=cfg, sing=sing)
        offsets.append(info[ts.INFO_SING_OFFSET])
        infos.append(info.copy())
    assert np.max(np.abs(np.diff(offsets))) <= step + 1e-12          # the offset never jumps, even its sign change
    final = infos[-1]
    assert final[ts.INFO_TAU_FIXED] >= cfg[ts.CFG_SING_TAU_MIN]
    assert final[ts.INFO_F_FIXED] >= cfg[ts.CFG_SING_F_MIN]
    assert final[ts.INFO_BOUND_UNMET] == 0.0 and final[ts.INFO_RESIDUAL] < 1e-6
