"""Grasping with vectored thrust (paper sec. 4): statics and internal-wrench planning (eqs 90-97), the maximum
contact force (eqs 98-102), the momentum-based external wrench observer (eqs 103-104) and the object mass
estimation of Alg. 2 (eq 105). Pure functions over one RobotModel snapshot, callable every tick."""
