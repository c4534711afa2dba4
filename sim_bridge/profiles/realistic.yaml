# The realistic simulation profile: the simulated DRAGON differs from its description as a built robot does.
# Every figure is {value, source}; spreads are drawn per seed (the simulator's SeedSequence), so the same seed
# gives the same robot. Units are SI unless the name says otherwise. Loaded and validated by
# sim_bridge/profiles.py (unknown or missing keys, values out of range and empty sources are errors).
name: realistic

body:   # per body of the chain (links, inter-joints, gimbal roll and pitch modules), drawn independently
  mass_sigma:
    value: 0.03
    source: "assumed; scale of the description gap: the lab's URDF sums to 7.94 kg (jsk_dragon.md 1.6) against Table 1's 7.6 kg (4.5 %)"
  com_sigma_m:
    value: 0.004
    source: "assumed; the lab's fc frame sits 4 mm off the link axis (jsk_dragon.md 1.6, v1 fc (0.316, -0.004, 0.043)): cables and boards are placed by hand"
  inertia_sigma:
    value: 0.05
    source: "assumed; CAD inertias of a hand-wired module (no published identification)"

rotor:
  thrust_coeff_sigma:
    value: 0.03
    source: "assumed manufacturing spread of nominally identical 70 mm EDF units (no datasheet figure)"
  time_constant_s:
    value: 0.00949
    source: "jsk_dragon.md 1.7: Simulation.yaml rotor_damping_rate 0.1 per 1 ms step: tau = -1 ms / ln(0.9)"
  drag_torque_ratio_m:
    value: 0.01
    source: "momentum theory, 70 mm EDF: P = F^1.5 / sqrt(2 rho A) = 325 W at 10 N, omega = 3100 rad/s (below): Q/F = P/(omega F) = 0.010 m"
  drag_ratio_sigma:
    value: 0.1
    source: "assumed spread of a fan's drag-to-thrust ratio; with the thrust spread it leaves the counter-rotating pair a residual yaw torque"
  max_speed_hz:
    value: 638.0
    source: "2100 Kv EDF motor (jsk_dragon.md 5.2, #497) at 22.8 V (paper section 5.1, LiHV pack) and 0.8 of no-load speed under load (assumed): 38300 rpm"
  esc_curve:
    value: 1.0
    source: "1 (0 = off) = the ESC's thrust follows the description's bench tables interpolated in battery voltage, not the firmware's nearest-table (V_ref/V)^1.5 fit (jsk_dragon.md 2.4; up to ~2 % apart between the tables; the flight stack's default ESC_V_BLEND 1 blend of the tables' duties comes within 0.08 %)"
  force_noise_n:
    value: 0.1
    source: "jsk_dragon.md 1.7: Simulation.yaml rotor_force_noise 0.1 N"

imu:    # the spinal board's ICM-20948 (jsk spinal driver sensors/imu/drivers/icm20948), published at 200 Hz
  rate_hz:
    value: 200.0
    source: "jsk_dragon.md 3.2: spinal publishes imu at 200 Hz (IMU_PUB_INTERVAL 5 ms); the flight stack never sees the chip's 1.1 kHz"
  gyro_noise_density:
    value: 2.618e-4
    source: "ICM-20948 datasheet DS-000189, gyroscope rate noise density 0.015 dps/sqrt(Hz)"
  accel_noise_density:
    value: 2.256e-3
    source: "ICM-20948 datasheet DS-000189, accelerometer noise density 230 ug/sqrt(Hz)"
  gyro_lpf_hz:
    value: 51.2
    source: "jsk icm_20948.cpp gyroInit: setGyroLpf(3); ICM-20948 datasheet GYRO_DLPFCFG=3: 51.2 Hz 3 dB bandwidth"
  accel_lpf_hz:
    value: 5.7
    source: "jsk icm_20948.cpp accInit: setAccelLpf(6); ICM-20948 datasheet ACCEL_DLPFCFG=6: 5.7 Hz 3 dB bandwidth"
  gyro_bias_sigma:
    value: 0.005
    source: "residual after spinal's start-up gyro calibration: ICM-20948 ZRO temperature drift 0.05 dps/C (datasheet) over ~6 C board warm-up (assumed)"
  accel_bias_sigma:
    value: 0.05
    source: "residual of the stored accelerometer calibration: ICM-20948 zero-g temperature drift 0.80 mg/C (datasheet) over ~6 C warm-up (assumed)"
  gyro_random_walk:
    value: 2.0e-5
    source: "not in the datasheet; assumed consumer-MEMS gyro bias random walk (rad/s^2/sqrt(Hz)), as used in VIO configurations"
  accel_random_walk:
    value: 4.0e-4
    source: "not in the datasheet; assumed consumer-MEMS accelerometer bias random walk (m/s^3/sqrt(Hz))"
  rotor_mass_kg:
    value: 0.02
    source: "assumed rotating mass of a 70 mm EDF rotor (vibration source below)"
  balance_grade_mm_s:
    value: 6.3
    source: "ISO 1940-1 balance quality grade G6.3 (fans): e omega = 6.3 mm/s; imbalance force m_r e omega^2 on the rigid body"
  gyro_vibration_ratio:
    value: 0.05
    source: "assumed rocking: rad/s of gyro vibration per m/s^2 of board vibration (the arm to the fans ~0.3 m, divided by the frame's mode)"

mocap:  # OptiTrack (jsk_dragon.md 3.3: mocap_optitrack), relayed to the flight computer
  rate_hz:
    value: 100.0
    source: "jsk_dragon.md 3.3: mocap plugin sample rate 100 Hz"
  latency_s:
    value: 0.0028
    source: "OptiTrack Prime 13 datasheet: 2.8 ms latency"
  jitter_mean_s:
    value: 0.0012
    source: "assumed: network and relay delay, exponential with this mean (stamp on arrival: jsk mocap.yaml time_sync false)"
  position_noise_m:
    value: 0.0002
    source: "jsk_dragon.md 3.3: mocap.yaml pos_noise_sigma 0.0002 (OptiTrack +-0.2 mm class)"
  attitude_noise_rad:
    value: 0.0019
    source: "marker geometry: sqrt(2) 0.2 mm / 0.15 m marker baseline (assumed baseline)"
  dropout_prob:
    value: 0.005
    source: "assumed: a frame lost to occlusion of the root link's markers (0.5 %)"

joint_servo:   # Dynamixel XH430-W350 at 12 V through the 2:1 pulley (7 Nm, 4096/rev: jsk_dragon.md 1.7 Servo.yaml)
  gear_ratio:
    value: 2.0
    source: "jsk_dragon.md 1.7: angle_scale 0.00076699 rad/count = 2 pi / 4096 / 2 (2:1 pulley)"
  stall_torque_nm:
    value: 3.4
    source: "ROBOTIS XH430-W350 e-manual: stall torque 3.4 Nm at 12 V (x2 at the joint = 6.8 Nm, Table 1: 7 Nm)"
  no_load_speed:
    value: 4.82
    source: "ROBOTIS XH430-W350 e-manual: no-load speed 46 rpm at 12 V"
  position_p_gain:
    value: 800.0
    source: "ROBOTIS X-series control table: Position P Gain default 800 (KPP = 800/128)"
  position_d_gain:
    value: 0.0
    source: "ROBOTIS X-series control table: Position D Gain default 0"
  encoder_counts:
    value: 4096.0
    source: "ROBOTIS X-series: 12-bit contactless absolute encoder, 4096 pulses/rev"
  velocity_lsb:
    value: 0.023981
    source: "ROBOTIS X-series Present Velocity unit 0.229 rpm"
  write_latency_s:
    value: 0.005
    source: "assumed: PC -> spinal (rosserial 921600 baud, jsk_dragon.md 3.2) -> Dynamixel sync write"
  read_latency_s:
    value: 0.005
    source: "assumed: Dynamixel sync read on the spinal and its relay to the PC (quantised to the 5 ms IMU grid)"

gimbal_servo:  # Dynamixel XM430-W210 at 12 V, direct drive (3 Nm, 4096/rev: jsk_dragon.md 1.6/1.7)
  gear_ratio:
    value: 1.0
    source: "jsk_dragon.md 1.7: gimbal angle_scale 0.001534 rad/count = 2 pi / 4096 (direct)"
  stall_torque_nm:
    value: 3.0
    source: "ROBOTIS XM430-W210 e-manual: stall torque 3.0 Nm at 12 V (jsk_dragon.md 1.6: gimbal effort 3)"
  no_load_speed:
    value: 8.06
    source: "ROBOTIS XM430-W210 e-manual: no-load speed 77 rpm at 12 V"
  position_p_gain:
    value: 800.0
    source: "ROBOTIS X-series control table: Position P Gain default 800 (KPP = 800/128)"
  position_d_gain:
    value: 0.0
    source: "ROBOTIS X-series control table: Position D Gain default 0"
  encoder_counts:
    value: 4096.0
    source: "ROBOTIS X-series: 12-bit contactless absolute encoder, 4096 pulses/rev"
  velocity_lsb:
    value: 0.023981
    source: "ROBOTIS X-series Present Velocity unit 0.229 rpm"
  write_latency_s:
    value: 0.005
    source: "assumed: PC -> spinal (rosserial 921600 baud, jsk_dragon.md 3.2) -> Dynamixel sync write"
  read_latency_s:
    value: 0.005
    source: "assumed: Dynamixel sync read on the spinal and its relay to the PC (quantised to the 5 ms IMU grid)"

servo_common:
  pwm_limit:
    value: 885.0
    source: "ROBOTIS X-series control table: PWM Limit 885 = 100 % duty (the position loop's output range)"
