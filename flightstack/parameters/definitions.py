"""The flight parameters of DRAGON and their defaults.

Defaults are the paper's Table 2 (section 5.1) where it gives a value, else the JSK lab's quad configuration
(reference jsk_dragon.md section 1.5) or a stated engineering choice. Ranges are "sane" bounds: wide enough for tuning
and other chain lengths, narrow enough to refuse typos (the P/I/D ranges follow the lab's dynamic-reconfigure bounds
P [0, 50], I [0, 20], D [0, 50]). The tuple order is the MAVLink param_index order: append new parameters at the end
of their group and never reorder lightly (ground stations cache by index).
"""
from __future__ import annotations

from .paramdef import ParamDef

P = ParamDef

# group prefix -> one-line description (the parameter reference page uses these headings)
GROUPS: dict[str, str] = {
    "LOOP": "Fixed-rate control loop",
    "CTRL": "Controller selection",
    "POS": "Position control, eq (23): K_f gains, integrator clamps and output limits",
    "ATT": "Attitude control, eq (26): K_tau gains, integrator clamps and output limits",
    "ALLOC": "Two-stage allocation (section 3.3) and the iterative SR-inverse of Alg. 1",
    "SING": "Singularity avoidance of the first-stage allocation (section 3.6.2, eqs 82-86)",
    "GRASP": "Whole-body grasping (section 4, eqs 92-102, Alg. 2)",
    "OBS": "External wrench observer, eq (104)",
    "MANIP": "Grasp-less manipulation planning (Appendix E, eqs 170-173)",
    "FS": "Failsafes",
    "TKOFF": "Takeoff",
    "LAND": "Landing",
    "JOINT": "Joint motion",
    "ARM": "Arming checks",
    "EST": "State estimation",
    "TELEM": "Telemetry streams to the ground station",
}

_PID_NOTE = "(lab range P [0, 50], I [0, 20], D [0, 50])"

DEFINITIONS: tuple[ParamDef, ...] = (
    # ---- loop
    P("LOOP_RATE_HZ", 100, 20, 1000, "Hz", "Control loop rate; all controller, allocation and observer updates run "
      "on this tick (the lab's PC control loop runs 40 Hz, its wrench observer 100 Hz).", True, "int"),
    # ---- controller selection
    P("CTRL_METHOD", 0, 0, 1, "", "Control method: 0 = proposed splitted two-stage control (sections 3.2-3.3), "
      "1 = conventional method of Zhao et al. 2021 (vectoring angles phi used in the D terms).", True, "int"),
    # ---- position, K_f of eq (23); gains act on e_r and give an acceleration that is multiplied by m_Sigma
    P("POS_KP_X", 3.6, 0, 50, "1/s^2", f"K_f,p x of eq (23), Table 2 {_PID_NOTE}."),
    P("POS_KP_Y", 3.6, 0, 50, "1/s^2", "K_f,p y of eq (23), Table 2."),
    P("POS_KP_Z", 2.8, 0, 50, "1/s^2", "K_f,p z of eq (23), Table 2."),
    P("POS_KI_X", 0.03, 0, 20, "1/s^3", "K_f,i x of eq (23), Table 2."),
    P("POS_KI_Y", 0.03, 0, 20, "1/s^3", "K_f,i y of eq (23), Table 2."),
    P("POS_KI_Z", 1.2, 0, 20, "1/s^3", "K_f,i z of eq (23), Table 2; the z integrator also carries the hover "
      "thrust error of the model."),
    P("POS_KD_X", 4.0, 0, 50, "1/s", "K_f,d x of eq (23), Table 2."),
    P("POS_KD_Y", 4.0, 0, 50, "1/s", "K_f,d y of eq (23), Table 2."),
    P("POS_KD_Z", 2.8, 0, 50, "1/s", "K_f,d z of eq (23), Table 2."),
    P("POS_I_MAX_XY", 10.0, 0, 50, "m/s^2", "Clamp on each x/y component of the integral term K_f,i * int(e_r) of "
      "eq (23) (lab xy limit_i)."),
    P("POS_I_MAX_Z", 20.0, 0, 50, "m/s^2", "Clamp on the z integral term K_f,i * int(e_r) of eq (23) (lab z "
      "limit_i)."),
    P("POS_ACC_MAX_XY", 10.0, 0, 50, "m/s^2", "Clamp on each x/y component of the PID sum of eq (23) before "
      "multiplication by m_Sigma (lab xy limit_sum)."),
    P("POS_ACC_MAX_Z", 20.0, 0, 50, "m/s^2", "Clamp on the z component of the PID sum of eq (23) (lab z "
      "limit_sum)."),
    P("POS_ERR_MAX", 1.0, 0.01, 10, "m", "Clamp on each component of the position error e_r entering the P term "
      "of eq (23) (lab z limit_err_p)."),
    # ---- attitude, K_tau of eq (26); gains give an angular acceleration that is multiplied by I_Sigma
    P("ATT_KP_R", 15.0, 0, 50, "1/s^2", f"K_tau,p roll of eq (26), Table 2 {_PID_NOTE}."),
    P("ATT_KP_P", 15.0, 0, 50, "1/s^2", "K_tau,p pitch of eq (26), Table 2."),
    P("ATT_KP_Y", 10.0, 0, 50, "1/s^2", "K_tau,p yaw of eq (26), Table 2."),
    P("ATT_KI_R", 0.3, 0, 20, "1/s^3", "K_tau,i roll of eq (26), Table 2."),
    P("ATT_KI_P", 0.3, 0, 20, "1/s^3", "K_tau,i pitch of eq (26), Table 2."),
    P("ATT_KI_Y", 0.1, 0, 20, "1/s^3", "K_tau,i yaw of eq (26), Table 2 (the lab's YAML uses 0.3)."),
    P("ATT_KD_R", 5.0, 0, 50, "1/s", "K_tau,d roll of eq (26), Table 2 (lab note: 7 diverges at takeoff)."),
    P("ATT_KD_P", 5.0, 0, 50, "1/s", "K_tau,d pitch of eq (26), Table 2."),
    P("ATT_KD_Y", 5.0, 0, 50, "1/s", "K_tau,d yaw of eq (26), Table 2."),
    P("ATT_I_MAX", 10.0, 0, 100, "rad/s^2", "Clamp on each component of the integral term K_tau,i * int(e_R) of "
      "eq (26) (lab roll_pitch/yaw limit_i)."),
    P("ATT_ACC_MAX", 10.0, 0, 100, "rad/s^2", "Clamp on each component of the PID sum of eq (26) before "
      "multiplication by I_Sigma (lab limit_sum)."),
    P("ATT_ERR_MAX", 0.4, 0.05, 3.2, "rad", "Clamp on each component of the rotation error e_R entering the P term "
      "of eq (26) (lab yaw limit_err_p)."),
    P("ATT_SLEW_RATE", 0.2, 0.01, 2.0, "rad/s", "Rate limit of the desired body attitude while transforming to a "
      "pose with a different body_rpy (quasi-static transformation)."),
    # ---- allocation, section 3.3 and Alg. 1
    P("ALLOC_ITER_MAX", 10, 1, 100, "", "Iteration cap of the stage-1 (rough) allocation fixed point, eqs (46)-(61).",
      False, "int"),
    P("ALLOC_TOL", 1e-6, 1e-12, 1e-2, "", "Convergence tolerance of the stage-1 allocation iteration (relative "
      "change of the rotor force vector between iterations)."),
    P("ALLOC_SR_ENABLE", 1, 0, 1, "", "1 = refine the stage-2 allocation with the iterative SR-inverse of Alg. 1 "
      "(eq 75); 0 = use eqs (62)-(63) as they are.", False, "int"),
    P("ALLOC_SR_DLAM", 1.5, 0.01, 30, "N", "Delta-lambda of Alg. 1: bound on ||lambda_des - lambda_tr_des||_inf "
      "(Table 2; lab sr_inverse_thrust_diff_thresh)."),
    P("ALLOC_SR_DW", 0.05, 1e-4, 10, "", "Delta-w of Alg. 1: bound on ||w_des - w_tr_des|| (Table 2; lab "
      "sr_inverse_acc_diff_thresh)."),
    P("ALLOC_SR_EPS0", 1.0, 1e-3, 100, "", "Initial SR-inverse rate epsilon_sr of Alg. 1 (halved each iteration; "
      "the paper starts at 1)."),
    P("ALLOC_SR_ITER", 10, 1, 50, "", "Maximum number of epsilon_sr halvings in Alg. 1.", False, "int"),
    # ---- singularity avoidance, section 3.6.2
    P("SING_ENABLE", 1, 0, 1, "", "1 = enforce the controllability bounds (82)-(83) by the roll offset of eq (86); "
      "0 = plain first-stage allocation.", False, "int"),
    P("SING_DPHI", 0.5, 0.0, 1.5, "rad", "Delta-phi of eq (86): roll offset of the N_r/2-th rotor from vertical "
      "(Table 2; lab fixed_gimbal_roll_offset)."),
    P("SING_DPHI_MAX", 1.0, 0.0, 1.5, "rad", "Largest Delta-phi the enlargement of step 3 (after eq 89) may reach "
      "before giving up on (82)-(83)."),
    P("SING_F_MIN", 0.2, 0.0, 30, "N", "f-underbar of eq (82): lower bound of the guaranteed minimum lateral "
      "control force f'_min(phi) of V'_F (eq 77)."),
    P("SING_TAU_MIN", 0.15, 0.0, 5.0, "Nm", "tau-underbar of eq (83): lower bound of the guaranteed minimum control "
      "torque tau'_min(phi) of V'_T (eq 78) (lab fctmin_thresh)."),
    P("SING_PHI_RATE", 0.8, 0.01, 10, "rad/s", "Ramp rate of the roll offset of eq (86) when it is switched on or "
      "off (lab gimbal_roll_change_thresh 0.02 rad per cycle at 40 Hz)."),
    P("SING_HYST_TICKS", 10, 0, 1000, "ticks", "Consecutive ticks (82)-(83) must be violated or satisfied before the "
      "offset of eq (86) switches (lab lock_status_change_threshold).", False, "int"),
    # ---- grasping, section 4
    P("GRASP_W1", 4.0, 1e-3, 1e3, "", "Weight W_1 = w1 * E of the thrust force term of eq (92), Table 2."),
    P("GRASP_W2", 1.0, 1e-3, 1e3, "", "Weight W_2 = w2 * E of the joint torque term of eq (92), Table 2."),
    P("GRASP_F_MAX", 30.0, 0.0, 100, "N", "f-bar of eq (101): bound on the lateral internal thrust force "
      "[f_in_x, f_in_y] of each rotor, Table 2."),
    P("GRASP_TAU_MAX", 7.0, 0.0, 20, "Nm", "tau_max of eq (102): joint torque bound for grasping, Table 2 (the "
      "joint servo limit of Table 1)."),
    P("GRASP_FC_REF", 10.0, 0.0, 100, "N", "f_c^ref: norm of the desired contact force substituted into eq (90)."),
    P("GRASP_T_MAX", 1.0, 0.05, 10, "s", "t_max of Alg. 2: duration of the grasped-object mass estimation, "
      "Table 2."),
    # ---- observer, eq (104)
    P("OBS_KW_F", 5.0, 0.0, 100, "1/s", "Force gains K_w(1:3) of the momentum observer eq (104), Table 2."),
    P("OBS_KW_T", 2.5, 0.0, 100, "1/s", "Torque gains K_w(4:6) of the momentum observer eq (104), Table 2."),
    P("OBS_RATE_HZ", 100, 1, 1000, "Hz", "Update rate of the external wrench observer (lab "
      "wrench_estimate_update_rate); at most LOOP_RATE_HZ.", True, "int"),
    # ---- manipulation, Appendix E
    P("MANIP_ER_MAX", 0.32, 0.0, 2.0, "m", "e-bar_r of eq (170): saturation of the object position error, "
      "Table 2."),
    P("MANIP_EPSI_MAX", 0.5, 0.0, 3.2, "rad", "e-bar_psi of eq (170): saturation of the object yaw error, Table 2."),
    P("MANIP_K_PSI", 1.0, 0.0, 10, "m/rad", "k_psi of eq (170): gain from saturated yaw error to end-effector "
      "displacement, Table 2."),
    P("MANIP_W1", 0.001, 1e-6, 1e3, "", "Weight W_1 = w1 * E of the configuration change term of eq (173), "
      "Table 2."),
    P("MANIP_W2", 1.0, 1e-6, 1e3, "", "Weight W_2 = w2 * E of the end-effector error term of eq (173), Table 2."),
    # ---- failsafes
    P("FS_MOCAP_TMO", 0.5, 0.05, 5.0, "s", "Motion-capture silence after which the failsafe lands (lab mocap "
      "health_timeout)."),
    P("FS_BATT_MIN_V", 20.4, 0.0, 60, "V", "Battery voltage below which the failsafe lands (6S at 3.4 V/cell); "
      "0 disables."),
    P("FS_TILT_MAX", 1.0, 0.1, 3.2, "rad", "Body tilt beyond which the failsafe cuts to force-landing (spinal "
      "MAX_TILT_ANGLE)."),
    # ---- takeoff / landing
    P("TKOFF_ALT", 1.0, 0.2, 5.0, "m", "Takeoff target height of the CoG above the start position."),
    P("TKOFF_SPEED", 0.3, 0.05, 2.0, "m/s", "Climb rate of the takeoff setpoint ramp."),
    P("LAND_SPEED", 0.3, 0.05, 2.0, "m/s", "Descent rate of the landing setpoint ramp (lab force-landing uses "
      "0.5)."),
    # ---- joints
    P("JOINT_SPEED_MAX", 0.31, 0.01, 1.0, "rad/s", "Joint trajectory speed limit during transformation (Table 1; "
      "keeps the quasi-static assumption)."),
    # ---- arming
    P("ARM_BATT_MIN_V", 22.2, 0.0, 60, "V", "Battery voltage required to arm (6S at 3.7 V/cell); 0 disables."),
    P("ARM_JOINT_TOL", 0.05, 0.001, 0.5, "rad", "Largest joint angle deviation from the commanded pose allowed at "
      "arming."),
    # ---- estimation
    P("EST_MOCAP_DELAY", 0.0, 0.0, 0.2, "s", "Motion-capture latency compensated by the estimator (the lab "
      "compensates none)."),
    # ---- telemetry
    P("TELEM_RATE_HZ", 10.0, 0.0, 100, "Hz", "Default rate of the attitude/position/servo streams to the ground "
      "station: ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ACTUATOR_OUTPUT_STATUS, DRAGON_JOINT_STATUS "
      "(0 = off; SET_MESSAGE_INTERVAL overrides per message)."),
    P("TELEM_STAT_HZ", 2.0, 0.0, 50, "Hz", "Rate of the controller/allocation/grasp status messages of the DRAGON "
      "dialect: DRAGON_CONTROL_STATUS, DRAGON_WRENCH_ESTIMATE, DRAGON_GRASP_STATUS, DRAGON_MANIPULATION_STATUS, "
      "and of the controllability figures they carry (0 = off; SET_MESSAGE_INTERVAL overrides per message)."),
    # ---- loop timing (appended: the MAVLink indices of the parameters above stay as they were)
    P("LOOP_SPIN_US", 100000, 300, 100000, "us", "Real-time loop: how long before each deadline it stops sleeping "
      "and busy-waits. The default waits busily through all the idle time: one core is fully used, but the CPU "
      "never idles, so ticks start on time with warm caches (on this VM a sleeping loop's ticks take ~3x longer "
      "and overrun now and then at 400 Hz). Smaller values sleep first and free the core; 300 is the shortest "
      "tail that still removes the sleep's wake-up lateness. Not used in lockstep SITL.", True, "int"),
    # ---- hold targets (appended)
    P("HOLD_SPEED", 0.3, 0.05, 2.0, "m/s", "Speed limit of the reference's straight move to a new hold target "
      "(MAV_CMD_DO_REPOSITION, SET_POSITION_TARGET_LOCAL_NED): a new target is never applied as a step."),
    P("HOLD_ACC", 0.3, 0.05, 5.0, "m/s^2", "Acceleration (and braking) limit of the reference's move to a new hold "
      "target; its velocity and acceleration are fed forward."),
    P("ATT_MODE_RATIO", 3.0, 0.0, 10.0, "", "The attitude loop's natural frequency sqrt(ATT_KP_*) is kept at most "
      "1/ATT_MODE_RATIO of the pose's slowest joint-compliance mode (two chain parts swinging on a joint servo's "
      "stiffness): the attitude gains are scaled in frequency (K_p s^2, K_i s^3, K_d s) on long or heavy chains "
      "(the quad keeps Table 2's gains). 0 = off."),
    P("ATT_TORQUE_OBS_K", 2.5, 0.0, 20.0, "1/s", "Rate of the momentum-based observer of the unmodelled torque (a CoG "
      "offset, a mass distribution unlike the description), fed forward in the air; the lab's external wrench "
      "observer uses 2.5 for its torque (jsk_dragon.md 6.1). 0 = off (the attitude integrator alone, K_tau,p / "
      "K_tau,i = 50 s)."),
)
