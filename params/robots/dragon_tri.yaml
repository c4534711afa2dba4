# DRAGON tri: three links of the quad's module (paper Table 1: link 0.42 m, 30 N per rotor module, 7 Nm joints,
# 0.31 rad/s), segment masses from the quad's split (dragon_quad.yaml: its end links and link2). Not a robot
# of the paper: the shortest chain that is fully actuated (3 modules x thrust + 2 vectoring angles).
# Both the controller model (flightstack.model) and the simulator (sim_bridge) are built from this file.
#
# Frames (paper Fig. 3): {L_i} at the start of link i, x along the rod. Joint i sits at the end of link i:
# pitch about y at x = length, then `joint.offset` further along the inter-joint the yaw axis (z), then {L_i+1}.
# Gimbal: roll phi about {L_i} x at `gimbal.position`; the pitch axis (y of the rolled frame) sits
# `gimbal.pitch_offset` along the rolled z; {F_i} is at the pitch axis, thrust along its +z.
# Inertias are [ixx, iyy, izz, ixy, ixz, iyz] about the segment CoM, in the segment frame. SI units.
name: dragon_tri
format_version: 1
gravity: 9.80665

link_defaults:
  length: 0.42
  mass: 0.85
  com: [0.21, 0.0, -0.01]
  inertia: [0.0016, 0.0125, 0.0125, 0.0, 0.0, 0.0]
  gimbal:
    position: [0.21, 0.0, 0.0]
    pitch_offset: 0.037
    roll_module:   {mass: 0.44, com: [0.0, 0.0, 0.01], inertia: [0.0020, 0.0012, 0.0020, 0.0, 0.0, 0.0]}
    pitch_module:  {mass: 0.11, com: [0.0, 0.0, 0.0], inertia: [0.0004, 0.0002, 0.0004, 0.0, 0.0, 0.0]}
    fans:
      count: 2
      mass: 0.195            # each fan (EDF + duct); m_rotor of eq 15
      offset_y: 0.1115       # fans at y = +-offset_y in {F_i}: l of eq 15
      inertia: [0.00007, 0.00007, 0.00007, 0.0, 0.0, 0.0]
    roll_limit: [-3.14, 3.14]
    pitch_limit: [-3.14, 3.14]

links:
  - {name: link1, mass: 0.76}
  - {name: link2, mass: 1.0}
  - {name: link3, mass: 0.76}

joint_defaults:
  offset: 0.0515
  inter_joint: {mass: 0.127, com: [0.02575, 0.0, 0.0], inertia: [0.00005, 0.00008, 0.00008, 0.0, 0.0, 0.0]}
  pitch_limit: [-1.58, 1.58]
  yaw_limit: [-1.58, 1.58]

joints:
  - {name: joint1}
  - {name: joint2}

# Sponge balls at both chain ends (radius 0.03 m); positions in the frame of the link they are fixed to.
end_effectors:
  - {name: head_ball, link: 0, position: [-0.03, 0.0, 0.0], radius: 0.03, mass: 0.0245}
  - {name: tail_ball, link: -1, position: [0.45, 0.0, 0.0], radius: 0.03, mass: 0.0245}

# Payloads rigidly fixed to a link (a grasped object is added and removed at run time the same way).
payloads: []

# Flight controller board (IMU) and motion-capture body: both on the root link {L_1}.
flight_controller:
  link: 0
  position: [0.10, 0.0, 0.04]
mocap:
  link: 0
  position: [0.0, 0.0, 0.0]

rotor:
  thrust_min: 2.0            # N per module (two fans)
  thrust_max: 30.0           # N per module (Table 1)
  time_constant: 0.01        # s, first-order rotor lag (eq 12)
  drag_torque_ratio: 0.0     # counter-rotating pair: no net drag torque

joint_servo:
  max_torque: 7.0            # Nm (Table 1)
  max_speed: 0.31            # rad/s joint trajectory limit (Table 1, quasi-static assumption)
  servo_speed_limit: 1.0     # rad/s, the servo's own limit
  kp: 60.0                   # Nm/rad
  kd: 2.0                    # Nm s/rad
  armature: 0.02             # kg m^2 reflected rotor inertia
  damping: 0.9
  count_scale: 0.00076699    # rad/count (2:1 pulley)
  count_zero: 2047
  torque_scale: 0.0106       # Nm per load unit

gimbal_servo:
  # eqs 13-14 gains (per unit inertia), identified by a step-response fit of the realistic profile's gimbal servo
  # (Dynamixel XM430-W210: 3.0 Nm stall, 77 rpm, Position P Gain 800; sim_bridge/profiles/realistic.yaml) on this
  # file's nominal gimbal inertias: sim_bridge.servo_id.identify_gimbal_gains (roll w_n 40.0 rad/s, zeta 0.54;
  # pitch w_n 128 rad/s, zeta 1.72). tests/test_sim_realism.py checks that these equal what it returns.
  kp_roll: 1602.8            # k_phi,p of eq 13 (1/s^2)
  kd_roll: 43.15             # k_phi,d of eq 13 (1/s)
  kp_pitch: 16442.0          # k_theta,p of eq 14
  kd_pitch: 442.35           # k_theta,d of eq 14
  delay: 0.01                # s
  max_torque: 3.0            # Nm
  max_speed: 12.5            # rad/s
  armature: 0.0005
  count_scale: 0.001534      # rad/count
  count_zero: 2047
  torque_scale: 0.0106

# ESC thrust -> duty map, per fan (a module's thrust is shared by its two fans). For the reference voltage
# nearest to the battery voltage V: F_e = (V_ref / V)^1.5 * lambda / 2, x = 0.1 * F_e,
# pwm% = sum_j c_j x^j, duty = pwm% / 100 clamped to [duty_min, duty_max].
esc:
  duty_min: 0.55
  duty_max: 0.95
  duty_idle: 0.50
  references:
    - {voltage: 25.2, max_thrust: 16.4, poly: [51.9765, 32.1770, -16.6202, 13.6194, -3.4723]}
    - {voltage: 24.2, max_thrust: 16.1, poly: [51.9765, 32.7766, -17.2454, 14.3950, -3.7384]}
    - {voltage: 23.2, max_thrust: 15.8, poly: [51.9765, 33.3989, -17.9065, 15.2306, -4.0305]}
    - {voltage: 22.2, max_thrust: 15.5, poly: [51.9765, 34.0453, -18.6063, 16.1322, -4.3518]}

battery:
  cells: 6
  cell_full_v: 4.35
  cell_empty_v: 3.3
  capacity_ah: 5.2
  internal_resistance: 0.06  # ohm (the packs of the four modules in parallel; ~1.3 V sag at hover)
  current_per_thrust: 0.097  # A per (N per fan)^1.5, summed over fans

# Named poses: joint angles [q1_pitch, q1_yaw, q2_pitch, q2_yaw, ...] plus the desired body attitude
# (roll/pitch/yaw ZYX of the root link {L_1} relative to the level CoG frame).
poses:
  straight:    {q: [0, 0, 0, 0]}
  normal:      {q: [0, pi/2, 0, pi/2]}
  transformed: {q: [-0.5, pi/2, 0.5, pi/4]}
