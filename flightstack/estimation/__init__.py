"""Root-link state estimation from motion capture and the IMU (imports `hal` types and `params`).

    RootStateEstimator(desc=None, *, mocap_latency=0.0, latency_compensation=True, history=0.3,
                       max_imu_rate=1000.0, accel_noise, accel_bias_walk, mocap_position_noise, attitude_gain,
                       gyro_bias_gain, gate, attitude_gate, max_rejects, mocap_timeout=0.1, imu_timeout=0.05, ...,
                       accel_lpf_hz=0.0)
        .step(frame: hal.SensorFrame) -> RootState       one tick: the frame's IMU samples, then its mocap
        .predict(ImuSample) -> status, .update(MocapSample) -> status, .process(imu_list, mocap_list)
        .state(now=None) -> RootState, .reset(), .imu_counts / .mocap_counts (per status, STATUS_NAMES)
    RootState(t, initialized, imu_healthy, mocap_healthy, healthy, out): immutable; .position ENU, .velocity ENU,
              .rotation 3x3 FLU->ENU, .quaternion, .angular_velocity FLU, .position_std, .velocity_std,
              .gyro_bias, .accel_bias are views of `out` (replay.state_output's layout)

The state is that of the root link {L_1} origin; the CoG state follows from it by the model's forward
kinematics (flightstack.model). Mocap samples are fused at their capture time (stamp - mocap_latency) by
replaying the IMU history; accelerometer samples are taken back through the board's DLPF (accel_lpf_hz) first;
see `kernels` for the equations.
"""
from .estimator import STATUS_NAMES, RootState, RootStateEstimator

__all__ = ["RootState", "RootStateEstimator", "STATUS_NAMES"]
