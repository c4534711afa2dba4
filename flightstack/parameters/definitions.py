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
    "FS": "Failsafes (actions: 0 report only, 1 hold, 2 land, 3 force-land, 4 disarm; docs/failsafes.md)",
    "FENCE": "Geofence box around home",
    "TKOFF": "Takeoff",
    "LAND": "Landing",
    "JOINT": "Joint motion",
    "ARM": "Arming checks",
    "EST": "State estimation",
    "TELEM": "Telemetry streams to the ground station",
    "SYSID": "Ground station identity: who may command the vehicle (ArduPilot's SYSID_MYGCS / SYSID_ENFORCE)",
    "LINK": "GCS link security: MAVLink 2 signing",
    "ESC": "ESC driver: module thrust to duty (hal/esc.py, the lab's pwmConversion)",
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
    P("ALLOC_ITER_MAX", 10, 1, 100, "", "Cap on the Gauss-Newton steps of every allocation stage: stage 1 (rough, "
      "eqs 46-61), stage 2 (refined, eqs 62-69), the conventional allocation (eqs 31-32) and the fixed-roll re-solves "
      "of the singularity avoidance (eqs 87-89).", False, "int"),
    P("ALLOC_TOL", 1e-6, 1e-12, 1e-2, "", "Convergence tolerance of every allocation stage: an absolute bound on the "
      "wrench residual ||w - Q(theta, phi) lambda|| (N and Nm in one 6-vector norm); a stage stops when its residual "
      "is at or below it, or after ALLOC_ITER_MAX steps."),
    P("ALLOC_SR_ENABLE", 1, 0, 1, "", "1 = refine the stage-2 allocation with the iterative SR-inverse of Alg. 1 "
      "(eq 75); 0 = use eqs (62)-(63) as they are.", False, "int"),
    P("ALLOC_SR_DLAM", 1.5, 0.01, 30, "N", "Delta-lambda of Alg. 1 (Table 2; lab sr_inverse_thrust_diff_thresh): "
      "Alg. 1 runs when the stage-2 thrust gap ||lambda_des - lambda_tr_des||_inf exceeds it, and stops halving "
      "eps_sr before the gap passes twice it."),
    P("ALLOC_SR_DW", 0.05, 1e-4, 10, "", "Delta-w of Alg. 1 (Table 2): eps_sr is halved while the wrench error "
      "||(w_des - w_tr_des) - Q~'(F~ - F~_tr)|| of eq 75's command exceeds it; N and Nm in one 6-vector norm, the "
      "paper's w (the lab's sr_inverse_acc_diff_thresh 0.05 bounds an acceleration instead, m/s^2 and rad/s^2)."),
    P("ALLOC_SR_EPS0", 1.0, 1e-3, 100, "", "Initial SR-inverse rate epsilon_sr of Alg. 1 (halved each iteration; "
      "the paper starts at 1)."),
    P("ALLOC_SR_ITER", 10, 1, 50, "", "Maximum number of epsilon_sr candidates Alg. 1 evaluates (eps0, eps0/2, ...).",
      False, "int"),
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
    P("GRASP_W1", 4.0, 1e-3, 1e3, "", "Weight W_1 = w1 * E (3N_r x 3N_r) of the thrust force term of eq (92), Table 2; "
      "read by the internal-wrench plan of eq (93)."),
    P("GRASP_W2", 1.0, 1e-3, 1e3, "", "Weight W_2 = w2 * E (one per joint angle, E_6x6 for the quad) of the joint torque term "
      "of eq (92), Table 2."),
    P("GRASP_F_MAX", 30.0, 0.0, 100, "N", "f-bar of eq (101): bound on the lateral internal thrust force "
      "[f_in_x, f_in_y] of each rotor in the level {CoG} frame, Table 2 (sec. 5.4.1 evaluates 10 N); used by the "
      "maximum contact force of eqs (100)-(102), dragon analyze grasp-force."),
    P("GRASP_TAU_MAX", 7.0, 0.0, 20, "Nm", "tau_max of eq (102): joint torque bound for grasping, Table 2 (the "
      "joint servo limit of Table 1)."),
    P("GRASP_FC_REF", 10.0, 0.0, 100, "N", "f_c^ref: norm of the desired contact force f_c1 = -f_c2 = f_c^ref n_c (eq 91) "
      "substituted into eq (90) (sec. 5.4.2: 10 N)."),
    P("GRASP_T_MAX", 1.0, 0.05, 10, "s", "t_max of Alg. 2: duration of the grasped-object mass estimation, "
      "Table 2."),
    # ---- observer, eq (104)
    P("OBS_KW_F", 5.0, 0.0, 100, "1/s", "Force gains K_w(1:3) of the momentum observer eq (104), Table 2."),
    P("OBS_KW_T", 2.5, 0.0, 100, "1/s", "Torque gains K_w(4:6) of the momentum observer eq (104), Table 2."),
    P("OBS_RATE_HZ", 100, 1, 1000, "Hz", "Update rate of the external wrench observer (lab "
      "wrench_estimate_update_rate); at most LOOP_RATE_HZ.", True, "int"),
    # ---- manipulation, Appendix E
    P("MANIP_ER_MAX", 0.32, 0.0, 2.0, "m", "e-bar_r of eq (170): saturation of the object position error e_r along "
      "the travel direction n_1 (eq 171); the largest end-effector displacement per planning step along n_1, "
      "Table 2."),
    P("MANIP_EPSI_MAX", 0.5, 0.0, 3.2, "rad", "e-bar_psi of eq (170): saturation of the object yaw error e_psi "
      "(eq 172), Table 2."),
    P("MANIP_K_PSI", 1.0, 0.0, 10, "m/rad", "k_psi of eq (170): gain from the saturated object yaw error to the "
      "end-effector displacement along n_2 per planning step, Table 2."),
    P("MANIP_W1", 0.001, 1e-6, 1e3, "", "Weight W_1 = w1 * E (12 x 12 for the quad: root translation, root "
      "rotation, joints) of the configuration change term of eq (173), Table 2."),
    P("MANIP_W2", 1.0, 1e-6, 1e3, "", "Weight W_2 = w2 * E (3 x 3) of the end-effector position error term of "
      "eq (173), Table 2."),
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
    P("EST_MOCAP_DELAY", 0.004, 0.0, 0.2, "s", "Motion-capture latency compensated by the estimator: the mean "
      "capture-to-arrival delay of a relay that stamps on arrival (OptiTrack 2.8 ms + 1.2 ms relay: the SITL "
      "realistic profile); 0 for the ideal profile, whose mocap stamps are capture times (the lab compensates "
      "none); dragon sitl leaves it at 4 ms with --profile ideal (set 0 for a latency-exact estimator: the six-link "
      "transform's marginal stability rests on the 4 ms prediction, see the flight branch report)."),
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
    # ---- missions (appended)
    P("MIS_ACC_RAD", 0.15, 0.02, 5.0, "m", "Default waypoint acceptance radius of the CoG (a mission item's own radius, "
      "NAV_WAYPOINT param2 > 0, wins)."),
    P("MIS_SPEED", 0.3, 0.05, 2.0, "m/s", "Default horizontal cruise speed of the mission setpoint between "
      "waypoints (MAV_CMD_DO_CHANGE_SPEED changes it for the rest of the mission)."),
    # ---- manipulation, appended (Appendix E, eq 177 and the planning step)
    P("MANIP_F_FRIC", 3.5, 0.0, 50, "N", "f_fric of eq (177): sliding friction force of the manipulated object "
      "(sec. 5.3: 3.5 N for the 1 kg hatch plate)."),
    P("MANIP_F_ETA", 0.0, 0.0, 50, "N", "|f_eta| of eq (177): contact normal force that keeps the end effector on "
      "the object (sec. 5.3: 0 for the side contact, 5 N = half the plate weight for the bottom contact)."),
    P("MANIP_RATE_HZ", 10.0, 1.0, 50, "Hz", "Whole-body planning rate: one QP of eqs (173)-(174) per step of "
      "1/rate; the joint and root speed bounds act per step. The lab's differential-kinematics replans every "
      "0.4 s (reference jsk_dragon.md 6.2)."),
    P("MANIP_ROOT_VMAX", 0.1, 0.0, 2.0, "m/s", "Bound on each component of the planned root translation per second "
      "(quasi-static assumption of Appendix E; the lab's flap manipulation moves 0.08 m/s); 0 = unbounded."),
    P("MANIP_ROOT_WMAX", 0.31, 0.0, 3.2, "rad/s", "Bound on each component of the planned root rotation per second "
      "(the joint speed of Table 1, quasi-static assumption); 0 = unbounded."),
    # ---- ground station identity and link security (appended)
    P("SYSID_MYGCS", 255, 1, 255, "", "System id of the ground station that may command the vehicle (ArduPilot's "
      "SYSID_MYGCS; MAVProxy, QGroundControl and our tools use 255). It keeps its telemetry slot however many "
      "other peers talk to the vehicle.", False, "int"),
    P("SYSID_ENFORCE", 1, 0, 1, "", "1: commands (COMMAND_LONG/INT, SET_MODE, setpoints, transform requests), "
      "PARAM_SET and SETUP_SIGNING are accepted only from system id SYSID_MYGCS; others get a DENIED ACK or "
      "PARAM_ERROR and change nothing. 0: from any system id.", False, "int"),
    P("LINK_SIGN_REQ", 1, 0, 1, "", "With a signing key set (--key FILE or SETUP_SIGNING): 1 refuses every "
      "unsigned or wrongly signed packet except HEARTBEAT, RADIO and RADIO_STATUS; 0 also accepts unsigned "
      "packets (a transition mode; wrongly signed ones are still refused). Without a key nothing is signed and "
      "this does nothing.", False, "int"),
    # ---- failsafes (appended; issue 15). Actions: 0 report only, 1 hold, 2 land, 3 force-land, 4 disarm
    P("FS_RATE_MAX", 6.0, 0.5, 30, "rad/s", "Loss of control: body rate beyond which (or tilt beyond FS_TILT_MAX) "
      "for FS_LOC_T the loss-of-control failsafe acts (PX4 failure detector's attitude trigger)."),
    P("FS_LOC_T", 0.1, 0.0, 2.0, "s", "Loss of control: how long the tilt or rate bound must be exceeded."),
    P("FS_LOC_ACT", 3, 0, 4, "", "Loss-of-control action (lab spinal: force-landing at MAX_TILT_ANGLE 1.0 rad).",
      False, "int"),
    P("FS_CRASH_T", 1.0, 0.1, 5.0, "s", "Fly-away guard: landing or force-landing with the tilt beyond FS_TILT_MAX "
      "or the speed beyond FS_VEL_MAX for this long disarms (ArduPilot crash check: 1 s)."),
    P("FS_VEL_MAX", 3.0, 0.5, 20, "m/s", "Fly-away guard: estimated CoG speed treated as runaway (see FS_CRASH_T)."),
    P("FS_THR_LOSS_N", 4.0, 0.5, 30, "N", "Rotor thrust loss: unexplained thrust deficit of one module (fit of the "
      "unexplained wrench to that module's column of Q) that counts as a loss."),
    P("FS_THR_LOSS_T", 0.15, 0.0, 2.0, "s", "Rotor thrust loss: how long the deficit must persist."),
    P("FS_THR_LOSS_ACT", 2, 0, 4, "", "Rotor thrust loss action (after the allocation degrades the module).",
      False, "int"),
    P("FS_GCS_ENABLE", 0, 0, 1, "", "1 = GCS-loss failsafe on (acts only after a GCS heartbeat was heard; off "
      "by default as ArduPilot's FS_GCS_ENABLE: one-shot tools such as `dragon gcs arm` are GCSs that leave).",
      False, "int"),
    P("FS_GCS_TIMEOUT", 5.0, 0.5, 120, "s", "GCS heartbeat silence that triggers the GCS-loss failsafe (ArduPilot "
      "default 5 s)."),
    P("FS_GCS_ACT", 2, 0, 4, "", "GCS-loss action.", False, "int"),
    P("FS_BATT_CRT_V", 19.8, 0.0, 60, "V", "Battery voltage below which the critical battery failsafe acts (6S at "
      "3.3 V/cell, the pack's empty voltage); 0 disables."),
    P("FS_BATT_T", 1.0, 0.0, 30, "s", "Battery: how long the voltage must stay below a threshold (ArduPilot "
      "BATT_LOW_TIMER); the failsafe latches until disarm."),
    P("FS_BATT_LOW_ACT", 2, 0, 4, "", "Low battery (FS_BATT_MIN_V) action.", False, "int"),
    P("FS_BATT_CRT_ACT", 3, 0, 4, "", "Critical battery (FS_BATT_CRT_V) action.", False, "int"),
    P("FS_IMU_TMO", 0.1, 0.01, 2.0, "s", "IMU silence that triggers the sensor-loss failsafe."),
    P("FS_SERVO_TMO", 0.3, 0.02, 5.0, "s", "Servo-bus silence (no servo state newer than this) that triggers the "
      "sensor-loss failsafe."),
    P("FS_SENS_ACT", 3, 0, 4, "", "Sensor-loss (IMU, servo bus) action.", False, "int"),
    P("FS_SERVO_ERR", 0.2, 0.02, 3.0, "rad", "Stuck servo: joint tracking error |q_meas - q_cmd| beyond which (or a "
      "servo error flag, or torque beyond FS_SERVO_TQ of max_torque) the servo failsafe acts after FS_SERVO_T."),
    P("FS_SERVO_TQ", 0.95, 0.1, 1.0, "", "Overloaded servo: fraction of the joint servo's max_torque."),
    P("FS_SERVO_T", 0.5, 0.0, 5.0, "s", "Stuck or overloaded servo: how long the condition must persist."),
    P("FS_SERVO_ACT", 2, 0, 4, "", "Stuck or overloaded servo action.", False, "int"),
    P("FS_TKOFF_TMO", 5.0, 0.5, 60, "s", "Takeoff without progress: TAKEOFF for this long without the CoG rising "
      "FS_TKOFF_DZ above its best height so far and without the commanded total thrust rising 2 % of the weight "
      "above its best (the climb's integrators lifting a robot heavier than its model are progress) aborts the "
      "takeoff."),
    P("FS_TKOFF_DZ", 0.05, 0.005, 1.0, "m", "Takeoff progress step (see FS_TKOFF_TMO)."),
    P("FS_TKOFF_ACT", 2, 0, 4, "", "Takeoff-abort action (land: a robot still on the ground disarms at once).",
      False, "int"),
    P("FS_FLAND_SPEED", 0.5, 0.05, 2.0, "m/s", "Force-landing descent rate: velocity-only descent, no position "
      "feedback (lab z force_landing_descending_rate 0.5)."),
    P("FENCE_ENABLE", 0, 0, 1, "", "1 = geofence box around home on (ArduPilot FENCE_ENABLE).", False, "int"),
    P("FENCE_XY_MAX", 3.0, 0.1, 100, "m", "Geofence: largest |x| and |y| of the CoG from home."),
    P("FENCE_ALT_MAX", 2.5, 0.1, 100, "m", "Geofence: largest CoG height above home (ArduPilot FENCE_ALT_MAX)."),
    P("FENCE_ACTION", 2, 0, 4, "", "Geofence breach action.", False, "int"),
    P("SING_LOCK_ANGLE", 0.3, 0.0, 1.0, "rad", "Gimbal lock: a rotor whose hover pitch (eq 53) is within this angle of "
      "+-pi/2 has an undefined roll (eq 52); the proposed allocation then fixes that roll where f'_min/tau'_min of "
      "eqs 77-81 are best and offsets another rotor for eq 86 (lab gimbal_lock_threshold). 0 = off."),
    # ---- hold targets (appended)
    P("HOLD_SPEED", 0.3, 0.05, 2.0, "m/s", "Speed limit of the reference's straight move to a new hold target "
      "(MAV_CMD_DO_REPOSITION, SET_POSITION_TARGET_LOCAL_NED): a new target is never applied as a step."),
    P("HOLD_ACC", 0.3, 0.05, 5.0, "m/s^2", "Acceleration (and braking) limit of the reference's move to a new hold "
      "target; its velocity and acceleration are fed forward."),
    P("ATT_MODE_RATIO", 3.0, 0.0, 10.0, "", "The attitude loop's natural frequency sqrt(ATT_KP_*) is kept at most "
      "1/ATT_MODE_RATIO of the pose's slowest joint-compliance mode (two chain parts swinging on a joint servo's "
      "stiffness): the attitude gains are scaled (K_p s^2, K_d s, K_i s^2) on long or heavy chains "
      "(the quad keeps Table 2's gains). 0 = off."),
    P("ATT_TORQUE_OBS_K", 2.5, 0.0, 20.0, "1/s", "Rate of the momentum-based observer of the unmodelled torque (a CoG "
      "offset, a mass distribution unlike the description), fed forward in the air; the lab's external wrench "
      "observer uses 2.5 for its torque (jsk_dragon.md 6.1). 0 = off (the attitude integrator alone, K_tau,p / "
      "K_tau,i = 50 s)."),
    # ---- issue 14: the manipulate sequence (approach, contact, move; flightstack/runtime/manipulate_sequence.py)
    P("MANIP_OBJ_FB", 1, 0, 1, "", "1 = end-effector feedback from the object pose (eqs 171-172, Appendix E); 0 = "
      "the previous planning (Zhao et al. 2020, Table 3): the object taken as rigidly ahead of the end effector at "
      "its goal yaw.", False, "int"),
    P("MANIP_PLATE_W", 0.8, 0.05, 5.0, "m", "Width of the manipulated plate along its own x (sec. 5.3: 0.8 m; a "
      "parameter assumed known in planning)."),
    P("MANIP_PLATE_D", 0.8, 0.05, 5.0, "m", "Depth of the manipulated plate along its own y."),
    P("MANIP_PLATE_T", 0.05, 0.005, 1.0, "m", "Thickness of the manipulated plate (sec. 5.3.1: 0.05 m)."),
    P("MANIP_STANDOFF", 0.15, 0.02, 1.0, "m", "Approach: the end effector first goes this far from the contact "
      "point, back along the touched face's normal, then closes in."),
    P("MANIP_APP_SPEED", 0.1, 0.01, 0.5, "m/s", "Approach and back-off: end-effector speed asked of the planner "
      "towards the pre-contact and contact points (the planner's joint and root bounds may make it slower)."),
    P("MANIP_EE_SPEED", 0.05, 0.005, 0.5, "m/s", "Move: end-effector speed asked of the planner while it moves the "
      "plate (eq 169's target is cut to this much a step: quasi-static motion, sec. 5.3)."),
    P("MANIP_DONE_ER", 0.02, 0.002, 0.5, "m", "The move is done when |e_r| (eq 171) stays below this for 1 s."),
    P("MANIP_LOST_DIST", 0.1, 0.01, 1.0, "m", "Contact lost: the measured end-effector ball this far from the "
      "plate's surface (mocap pose and MANIP_PLATE_*), or the plate this far off its height at contact (fallen off "
      "its support) ..."),
    P("MANIP_LOST_S", 0.5, 0.05, 10.0, "s", "... for this long while moving the plate aborts the manipulation "
      "(hover in place)."),
    P("MANIP_TMO", 120.0, 5.0, 1000.0, "s", "A manipulation (approach and move) not done after this long aborts."),
    P("MANIP_ROOT_ZMIN", 0.5, 0.0, 5.0, "m", "The planner keeps the root link this high above the takeoff point's "
      "CoG (a linear bound of eq 174): the end effector reaches down by the joints, the body stays clear of the "
      "floor and the object."),
    P("MANIP_OBJ_TMO", 0.5, 0.05, 10.0, "s", "The object's mocap pose older than this aborts the manipulation (and "
      "refuses to start one)."),
    # ---- issue 11 item 3 (flight branch): a CoG offset's torque scales with the weight, not with the inertia
    P("ATT_OBS_COG_MAX", 0.1, 0.0, 1.0, "m", "Largest CoG offset whose torque the torque observer may cancel: its "
      "roll/pitch estimate is clamped at m g times this (at least ATT_I_MAX I, the yaw clamp). 0.1 m is 3x the 3 cm "
      "offset a robot must take off with (issue 11) and a quarter of the quad's link."),
    # ---- the grasp sequence (issue 13, runtime/grasp_sequence.py)
    P("GRASP_CLOSE_RATE", 0.1, 0.005, 0.31, "rad/s", "Speed at which the first and last yaw joints close on the object "
      "from the open form (slowly: the contact torque must be seen before the squeeze grows; the lab's "
      "grasping_motion closes at 0.02 rad/s, Table 1's joint limit is 0.31)."),
    P("GRASP_CONTACT_TQ", 1.8, 0.1, 7.0, "Nm", "Contact: the inner yaw joint's servo torque (the quad's q2_yaw) "
      "reaching this while closing (lab contact_torque_thresh)."),
    P("GRASP_TIMEOUT", 20.0, 1.0, 300, "s", "Closing without contact this long (or the joints closed fully): the "
      "object is out of reach, the form reopens."),
    P("GRASP_SLIP_GAP", 0.015, 0.002, 0.2, "m", "Contact lost: the two end effectors closer than at contact by this "
      "much (nothing holds them apart any more): the internal wrench is removed at once and the payload dropped."),
    P("GRASP_METHOD", 0, 0, 1, "", "0 = thrust-assisted grasp (the internal wrench of eq 93 is applied), 1 = joint-only "
      "(no internal wrench; the planned torques are still reported), for the comparison of sec. 5.4.", False, "int"),
    P("GRASP_SERVO_FRAC", 0.85, 0.1, 0.95, "", "While holding, the yaw servos are commanded the contact angles plus "
      "tau / kp (tau the planned joint torque of eq 90, kp the servo stiffness of the description), tau limited to "
      "this fraction of the servo's max torque (below the overload failsafe's FS_SERVO_TQ): the bound of eq 102, "
      "met by scaling the whole plan (eqs 90-93 are linear in f_c)."),
    P("GRASP_FC_RAMP", 0.0, 0.0, 5.0, "s", "The contact force of the plan (and with it the internal wrench and the "
      "servo offsets) ramps from 0 to f_c^ref over this time after the contact (0 = a step)."),
    # ---- issue 14 (plate3): the bottom contact (sec. 5.3.2), runtime/manipulate_sequence.py
    P("MANIP_EDGE_MRG", 0.05, 0.0, 1.0, "m", "Bottom contact: the ball touches the plate's bottom face this far "
      "inside its leading edge (sec. 5.3.2: \"close to the edge\"; then f_eta = half the plate's weight carries "
      "its leading end)."),
    P("MANIP_LIFT", 0.01, 0.0, 0.05, "m", "Bottom contact, while moving: the ball's height target this far above "
      "the plate's bottom face at contact, so the ball lifts the leading end off its frames and the plate rests on "
      "its trailing end (sec. 5.3.2: f_eta \"to reduce the contact area between the plate and the black frames\"); "
      "the pressing force is then the plate's own, not the height integrators' (0 = hold the contact height)."),
    P("MANIP_OBJ_MASS", 1.0, 0.01, 50.0, "kg", "Mass of the manipulated object (sec. 5.3: the plate, 1 kg): from "
      "below the friction of eq 177 is MANIP_F_FRIC scaled by the normal load left on the frames, "
      "(m g - f_eta) / (m g) (feedback.unloaded_friction)."),
    P("MANIP_CEIL_GAP", 0.1, 0.0, 1.0, "m", "Bottom contact: no link's rod axis is planned higher than this below "
      "the plate's bottom face (a linear bound of eq 174), the end effector's link excepted: the body stays "
      "clear of the frames the plate rests on (the hatch scene's 0.05 m rails, a 0.03 m rod radius and 0.02 m)."),
    # ---- issue 11 item 3 (cogxf): the joint motion's own momentum (flightstack/model/momentum.py)
    P("ATT_JOINT_FF", 1, 0, 1, "", "1 = while a joint trajectory runs (transform), on any chain (also one whose "
      "attitude gains ATT_MODE_RATIO scales), feed forward the torque "
      "dh/dt that holds the root still against the links' own angular momentum h about the CoG (from the model and "
      "the trajectory's planned joint rates and accelerations), and count h in the torque observer's momentum "
      "balance; 0 = the quasi-static model alone (eqs 19-21).", False, "int"),
    P("ATT_COG_TRACK", 1, 0, 1, "", "1 = during a transform (on any chain, as ATT_JOINT_FF), the roll/pitch torque the observer has learned is read "
      "as a CoG offset spread over the links by mass, each share fixed in its own link frame, and the torque change "
      "that offset makes as the links turn is fed forward (control/cog_offset.py); 0 = the learned torque stays a "
      "constant of the {CoG} frame and the observer relearns it at its own rate.", False, "int"),
    # ---- issue 13 (grasp3): the held squeeze follows the plan
    P("GRASP_TQ_TRACK_T", 0.2, 0.0, 5.0, "s", "While holding, the yaw servos' hold angles are corrected so that the "
      "torque each servo reports reaches the planned one, with this time constant (0 = off: the contact angles plus "
      "tau / kp only). The grasp is a closed chain: once it squeezes, the contacts and links give and the joints "
      "close further, so the bare offsets press with ~60 % of the plan (SITL, issue 13)."),
    # ---- issue 13 (grasp5): the board's accelerometer filter, modelled by the root estimator
    P("EST_ACC_LPF_HZ", 5.7, 0.0, 1000.0, "Hz", "3 dB cutoff of the first-order low-pass the flight-controller "
      "board applies to its accelerometer (the lab's ICM-20948 DLPF, jsk icm_20948.cpp setAccelLpf(6): 5.7 Hz, a "
      "28 ms lag); the root estimator takes each sample back through that filter's inverse before integrating it "
      "(its velocity above the mocap correction's ~1 Hz is the accelerometer's: the wrench observer's momentum and "
      "Alg. 2's mass). 0 = the samples are unfiltered; dragon sitl sets the simulated board's value (0 with "
      "--profile ideal, whose IMU has no filter). Read when the flight stack starts.", True),
    P("GRASP_OBS_REBASE", 1, 0, 1, "", "1 = when Alg. 2 puts the grasped object into the model (or re-weighs it), "
      "what the attitude torque observer has learned of the object's torque since the contact beyond the share the "
      "model still lacks (read from the update rate through the wrench observer's lag, (dm/dt) / OBS_KW_F) is taken "
      "out of the observer, at most the whole modelled torque, so that torque is not compensated twice while the "
      "observer unlearns its copy (Controller.model_mass_moved); 0 = the observer unlearns it at its own rate.",
      False, "int"),
    # ---- issue 12 (cmp12): stage 2 with a bounded force change (beyond the paper), docs/gyro_bands.md sec. 6
    P("ALLOC_S2_GAIN", 3.0, 0.0, 100.0, "", "Beyond the paper: stage 2 (eqs 62-69, rolls fixed) realises the D "
      "terms w_des - w_tr with at most this many times the rotor-force change the free map of eq 49 (every gimbal "
      "angle free) needs for them; along wrench directions where the fixed-roll map would need more (poorly "
      "conditioned poses: mid-transformation, the rhombus) only that share is realised "
      "(allocation.conditioned_increment). 0 = the paper's stage 2 (all of w_des). 3 (with ALLOC_S2_JOINT 300 and "
      "ATT_JOINT_FF_S2): above the sqrt 2 the normal form needs, so there stage 2 stays the paper's; 1.5 withheld so "
      "much in the rhombus that its slow motion was under-damped (0.1-1 Hz 3-4x the conventional's, its tail above "
      "the conventional's 1-3 Hz power on 4 of 5 seeds); with 5 transform's seed 4 "
      "was 6 % above it (docs/gyro_bands.md sec. 6, 8)."),
    # ---- issue 13 (lead): the velocity the wrench observer's momentum is made of, filtered as the lab's stack does
    P("OBS_VEL_LPF_HZ", 10.0, 0.0, 1000.0, "Hz", "Cutoff of the first-order low-pass applied to the CoG velocity "
      "and rate that make the wrench observer's momentum P = M v (eqs 103-104): the lab's Dragon IMU plugin exports "
      "a 10 Hz-cutoff filtered CoG velocity and omega for its observer (StateEstimation.yaml: imu sample 200, "
      "cutoff 10). P enters eq 104 unfiltered through K_w, so the velocity's white noise (mocap, quantised servo "
      "rates) reaches the force estimate at K_w m and Alg. 2's running maximum keeps its peaks. 0 = unfiltered."),
    # ---- issue 12 (s2joint): a joint-load-aware stage-2 increment (beyond the paper), docs/gyro_bands.md sec. 7
    P("ALLOC_S2_JOINT", 300.0, 0.0, 1.0e6, "1/m^2", "Beyond the paper: weight mu of the joint torques in stage 2's "
      "increment. Of the (lambda, theta) changes with the rolls fixed that realise the D terms (the 2N - 6 "
      "dimensional family of eq 69's map), stage 2 takes the one minimising ||dF||^2 + mu ||tau_int||^2, tau_int "
      "the joint torques the rotor-force change induces beyond what the sub-chain past each joint needs to follow "
      "the rigid-body acceleration (joint_load.joint_aware_increment): such torques deflect the compliant joint "
      "servos. 0 = eq 65's minimum-norm increment, bit for bit. 300: with ALLOC_S2_GAIN 3 the rhombus's yaw-joint "
      "mode (root z, 2.2 Hz) is excited as little as by the conventional method (docs/gyro_bands.md sec. 8)."),
    P("ALLOC_S2_JBOUND", 0, 0, 1, "", "Beyond the paper, with ALLOC_S2_JOINT > 0 and ALLOC_S2_GAIN > 0: 1 = "
      "the bound of ALLOC_S2_GAIN compares the cost ||dF||^2 + mu ||tau_int||^2 stage 2 needs for the D terms "
      "with the least cost of the free map of eq 49 (so D terms that the fixed rolls can only realise by loading "
      "the joints are withheld too; joint_load.joint_aware_conditioned_increment); 0 = the bound on the force "
      "alone (allocation.conditioned_increment), then the joint-aware increment of that share.", False, "int"),
    # ---- issue 12 (lead): the joint-reaction feed-forward realised by stage 2, with the D terms (beyond the paper)
    P("ATT_JOINT_FF_S2", 1, 0, 1, "", "With ATT_JOINT_FF and the proposed method: 1 = the joint-reaction torque "
      "dh/dt enters w_des only, not the truncated wrench w_tr of eq 44, so stage 2 realises it with the D terms "
      "(pitch and thrust, eqs 62-69) and stage 1's rolls do not: it follows the joint acceleration, as fast as the "
      "D terms, and the roll servos would realise it late (the reason for the two stages, sec. 3.3); 0 = in w_tr "
      "too, realised by stage 1 (docs/gyro_bands.md sec. 8).", False, "int"),
    # ---- issue 12 (lead): the yaw rate the controller feeds back, low-passed as the lab's Dragon IMU plugin does
    P("EST_YAW_LPF_HZ", 0.0, 0.0, 1000.0, "Hz", "Cutoff of the second-order Butterworth low-pass applied to the "
      "gyro's z rate in the angular velocity the root estimator gives the controller (its D terms, the CoG rate and "
      "velocity); roll and pitch stay raw, the attitude filter integrates the raw rate. The lab's Dragon IMU plugin "
      "does the same (jsk robots/dragon/src/sensor/imu.cpp: a 2nd-order IIR on the gyro, only its yaw used, "
      "StateEstimation.yaml sample 200 Hz, cutoff 10 Hz). 0 = unfiltered (default: in SITL, 10 Hz and 20 Hz put "
      "the filter's lag into the rhombus's 2.2 Hz yaw-joint mode and lift the 1-3 Hz gyro band; docs/gyro_bands.md "
      "sec. 9). Read when the flight stack starts.", True),
    P("EST_RP_LPF_HZ", 0.0, 0.0, 1000.0, "Hz", "Cutoff of the same low-pass on the gyro's x and y rates in the "
      "angular velocity the root estimator gives the controller (the roll and pitch D terms). 0 = unfiltered, as "
      "the lab's stack keeps them (in SITL 30 Hz raised the 30-50 Hz gyro band: docs/gyro_bands.md sec. 9). Read "
      "when the flight stack starts.", True),
    # ---- lead: the ESC map's battery-voltage compensation without the firmware's table switch
    P("ESC_V_BLEND", 1, 0, 1, "", "1 = the ESC driver blends, linearly in battery voltage, the duty of the reference "
      "table nearest the voltage with that of the table on the voltage's other side (hal/esc.py "
      "blend_references; at a reference voltage the table alone). 0 = the nearest table alone, as the lab's spinal "
      "firmware does (jsk_dragon.md 2.4): its duty jumps where the voltage crosses the midpoint of two reference "
      "voltages (24.7 V: ~2 % of the thrust, a 5.5 cm sag in a SITL hover). Read when the flight stack starts.",
      True, "int"),
    # ---- lead: the torque observer from the lift-off pivot (issue 11 item 3)
    P("TKOFF_PIVOT_TILT", 0.03, 0.0, 0.5, "rad", "In TAKEOFF, before the CoG is AIRBORNE_HEIGHT (5 cm) up: a tilt "
      "of the {CoG} frame beyond this from its resting attitude is the robot pivoting on the floor (a CoG offset "
      "lifts the light side first), and the torque observer (ATT_TORQUE_OBS_K) starts learning the tipping torque "
      "then rather than at AIRBORNE_HEIGHT. 0 = the observer starts airborne only. 0.03 rad is ~15x the motion capture's "
      "attitude noise (1.9 mrad in the realistic SITL profile) and ~1/10 of the lift-off tilt it removes "
      "(docs/six_link.md)."),
    # ---- lead: a takeoff that rolls the robot over the edge it stands on
    P("TKOFF_TIP_TILT", 0.7, 0.0, 1.5, "rad", "In TAKEOFF, once the robot pivots on the floor (TKOFF_PIVOT_TILT) "
      "and until that tilt has come back within TKOFF_PIVOT_TILT: a tilt from its resting attitude beyond this "
      "aborts the takeoff by disarming (STATUSTEXT EMERGENCY 'Failsafe: takeoff tipping over ...'), so that the "
      "robot falls back onto the floor instead of rolling over with its rotors on. 0 = off. 0.7 rad is above the "
      "largest pivot measured to recover (0.56 rad: the three-link robot with its CoG 3 cm off) and below "
      "FS_TILT_MAX (docs/six_link.md sec. 6)."),
    # ---- lead: a whole-body plan that tilts the robot into the loss-of-control failsafe
    P("MANIP_TILT_MAX", 0.8, 0.0, 1.5, "rad", "A manipulation whose whole-body plan would tilt the {CoG} frame "
      "beyond this aborts (STATUSTEXT 'Manipulate: aborted, the plan would tilt the robot ...'; the robot hovers "
      "where it is). 0 = no bound. The quad's plate-side push tilts it 0.60 rad; a three-link robot stretching "
      "after the plate rolled past 1 rad into FS_TILT_MAX. 0.8 rad lies between the two."),
    # ---- lead: a takeoff that stalls near the floor and tips over
    P("TKOFF_TIP_ALT", 0.3, 0.0, 2.0, "m", "In TAKEOFF, while the CoG is less than this above home: a tilt from the "
      "resting attitude beyond TKOFF_TIP_TILT aborts the takeoff by disarming, as for a pivot on the floor "
      "(STATUSTEXT EMERGENCY 'Failsafe: takeoff tipping over (.. rad from rest, .. m up), disarming'). Down here a "
      "disarm is a drop of at most this height (2.4 m/s at 0.3 m), and a robot going over with its rotors on "
      "strikes the floor with them; higher up the loss-of-control failsafe force-lands (FS_TILT_MAX). PX4 disarms "
      "on an attitude failure in its takeoff window (COM_LKDOWN_TKO) the same way. 0 = the floor pivot only. A "
      "five-link robot 20 % heavier than its description, CoG 3 cm off, stalls at 0.1-0.2 m and its tilt grows "
      "to 1 rad (docs/six_link.md sec. 7)."),
    # ---- lead: a pose the rotors cannot hold, refused before takeoff
    P("ARM_CTRL_CHECK", 1, 0, 1, "", "1 = arming is refused (PreArm 'pose below the controllability bounds') while "
      "the pose on the ground guarantees less than SING_TAU_MIN / SING_F_MIN (eqs 82-83), with the gimbal rolls "
      "free (eqs 77-81) or as the allocation commands them after singularity avoidance. Such a robot cannot hold "
      "its attitude against a CoG error of millimetres: a two-link chain (tau_min 0.085 Nm, every rotor force "
      "near the line through both gimbals) crashed in every SITL flight, ideal world included. The robots of "
      "params/robots guarantee 0.19-0.55 Nm in their normal pose. 0 = the in-flight ALLOC warning only.",
      False, "int"),
    P("DISARM_DELAY", 10.0, 0.0, 127.0, "s", "Armed on the ground (IDLE, rotors at idle) this long without a "
      "takeoff, mission or other command that leaves IDLE: the vehicle disarms itself and says so (PX4 "
      "COM_DISARM_PRFLT and ArduPilot DISARM_DELAY, both 10 s: a forgotten armed robot is a hazard). 0 = never."),
    P("FS_GIMBAL_ERR", 0.2, 0.0, 3.2, "rad", "Stuck gimbal servo: in flight, a gimbal roll or pitch that is still (its "
      "reported rate below 0.5 rad/s) yet further than this from the angle commanded on the tick before, for "
      "FS_SERVO_T, is the servo failsafe (FS_SERVO_ACT, "
      "'servo of gimbal N roll stuck'). Healthy realistic SITL flights stay within 0.17 rad, never beyond 0.1 rad "
      "for more than 0.02 s (quad, hex, tri transform; the rhombus with either method); a gimbal servo frozen "
      "during the quad's transform is 0.7-1.1 rad off for 1.5-18 s, and the robot tilts 0.26 rad. 0 = off."),
    P("XFORM_CHECK", 1, 0, 1, "", "1 = a transform is refused ('Transform: the rotors cannot hold ...') when the "
      "hover allocation within the description's gimbal and thrust limits leaves more than 2 % of the weight "
      "unmet at the target pose or a quarter, half or three quarters of the way there "
      "(flightstack/control/pose_feasibility.py): a quad whose gimbals pitch at most 0.5 rad fell out of its "
      "'transformed' pose (links pitched 0.6 rad) in silence. 0 = transform anyway.", False, "int"),
)
