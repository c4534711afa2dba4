"""Singularity avoidance while the pose moves: the Delta-phi found while slewing into the rhombus is kept (its sign
cannot change without ramping through the singular rolls themselves), and when it misses the bounds in the final
pose that is flagged for the STATUSTEXT, never silent: tau'_min 0.131 Nm < 0.15 here, where a fresh search in the
final pose finds 0.158 with the other sign (test_analyze_volume)."""
import numpy as np

from flightstack.control import two_stage as ts
from flightstack.model.robot_model import RobotModel

from .test_control_allocation import run
from .test_control_strategies import QUAD, default_cfg, hover


def test_slew_into_the_rhombus_keeps_a_ramped_offset_and_flags_the_unmet_bound():
    cfg = default_cfg(ALLOC_SR_ENABLE=0)
    step = cfg[ts.CFG_SING_STEP]
    pose = QUAD.pose("rhombus")
    sing = np.zeros(ts.N_SING)
    phi, theta = np.zeros(4), np.zeros(4)
    slew, settle = 900, 200         # the commander's 0.2 rad/s attitude slew at 100 Hz: ~8 s to the rhombus
    offsets, infos = [], []
    for k in range(slew + settle):
        m = RobotModel(QUAD).update(pose.q, phi, theta)
        m.set_pose_attitude(tuple(np.array(pose.body_rpy) * min(1.0, k / slew)))
        w = hover(m)
        _, phi, theta, _, _, info = run(ts.METHOD_PROPOSED, m, w, w, phi0=phi, theta0=theta, cfg=cfg, sing=sing)
        offsets.append(info[ts.INFO_SING_OFFSET])
        infos.append(info.copy())
    assert np.max(np.abs(np.diff(offsets))) <= step + 1e-12          # the offset never jumps
    assert infos[0][ts.INFO_BOUND_UNMET] == 0.0                       # the normal form meets the bounds
    final = infos[-1]
    assert int(final[ts.INFO_BRANCH]) & ts.BRANCH_SINGULARITY
    assert final[ts.INFO_TAU_FIXED] > 5 * final[ts.INFO_TAU_FIXED_TR]  # still far above the plain rolls' 0.017
    assert final[ts.INFO_TAU_FIXED] < cfg[ts.CFG_SING_TAU_MIN]
    assert final[ts.INFO_BOUND_UNMET] == 1.0                           # ... and said so
    assert final[ts.INFO_RESIDUAL] < 1e-6
