"""Grasp-less plate manipulation (paper Appendix E, sec. 5.3): end-effector position feedback from the object pose
(eqs 169-172), whole-body differential-kinematics planning as one QP per step (eqs 173-176), the external wrench at the
end-effector contact (eq 177) and the approach planned from the object pose. Pure functions over the model snapshot;
the commander calls them at its planning rate (MANIP_RATE_HZ)."""
