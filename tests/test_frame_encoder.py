"""The bridge's frame encoder (sim_bridge/codec.py: one struct per every-period message, constant parts packed
once) byte for byte against its previous form (every message through the shared packer, params/mavlink/wire.py),
kept here as the oracle: over flights of the realistic (period kernel) and ideal worlds (objects, battery,
stuck-servo errors, free-running flag, sequence wraps) and over random frames (hypothesis: zeros that truncate a
payload, NaN, signed zeros, out-of-range values that must fail the same way)."""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from params.mavlink import dragon as mavlink
from params.mavlink.wire import Packer
from sim_bridge.codec import (
    _NAN_COV,
    BRIDGE_COMPID,
    BRIDGE_SYSID,
    IMU_FIELDS,
    MAX_SERVOS,
    FrameEncoder,
    pose_covariance,
)
from sim_bridge.link_types import (
    ObjectPoseSample,
    PoseSample,
    WireBatteryState,
    WireGroundTruth,
    WireImuSample,
    WireSensorFrame,
    WireServoStates,
)
from sim_bridge.profiles import load_profile
from sim_bridge.simulator import SimConfig, Simulator

NAN = math.nan


class PackerFrameEncoder:
    """The frame encoder as it was before (sim_bridge/codec.py at 037eaba): every message through Packer.pack."""

    def __init__(self, position_sigma=1e-3, attitude_sigma=1e-3):
        self.packer = Packer(BRIDGE_SYSID, BRIDGE_COMPID)
        self.pose_cov = pose_covariance(position_sigma, attitude_sigma)

    def encode(self, f, lockstep=None):
        pack, us = self.packer.pack, lambda t: int(round(t * 1e6))
        pad = lambda v, n, fill: v + [fill] * (n - len(v))
        out = []
        for s in f.imu:
            a, g = s.accel, s.gyro
            out.append(pack(mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, (us(s.time_s), a[0], a[1], a[2], g[0], g[1], g[2],
                                                                 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, IMU_FIELDS)))
        for p in f.mocap:
            pos = p.position
            out.append(pack(mavlink.MAVLINK_MSG_ID_ODOMETRY,
                            (us(p.time_s), mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, pos[0], pos[1],
                             pos[2], p.q, NAN, NAN, NAN, NAN, NAN, NAN, self.pose_cov, _NAN_COV, 0,
                             mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)))
        sv = f.servo
        n = len(sv.position)
        out.append(pack(mavlink.MAVLINK_MSG_ID_DRAGON_SERVO_STATE,
                        (us(sv.time_s), n, pad(sv.position.tolist(), MAX_SERVOS, 0),
                         pad(sv.velocity.tolist(), MAX_SERVOS, 0.0), pad(sv.load.tolist(), MAX_SERVOS, 0),
                         pad(sv.error.tolist(), MAX_SERVOS, 0))))
        if f.battery is not None:
            b = f.battery
            mv = min(int(round(b.voltage * 1000.0)), 65534)
            out.append(pack(mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
                            (0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767,
                             [mv] + [65535] * 9, min(int(round(b.current * 100)), 32767), -1, -1,
                             b.remaining_percent)))
        for o in f.objects:
            p = o.pose
            out.append(pack(mavlink.MAVLINK_MSG_ID_DRAGON_OBJECT_POSE,
                            (us(p.time_s), o.object_id, o.name.encode()[:16], p.position, p.q)))
        t = f.truth
        out.append(pack(mavlink.MAVLINK_MSG_ID_DRAGON_GROUND_TRUTH,
                        (f.time_usec, t.root_position, t.root_q, t.cog_position, t.cog_velocity, t.root_rates)))
        out.append(pack(mavlink.MAVLINK_MSG_ID_DRAGON_SIM_FRAME,
                        (f.time_usec, f.seq, int(round(f.period_s * 1e6)),
                         int(f.lockstep if lockstep is None else lockstep))))
        return b"".join(out)


def _fly(sim, frames, rng, oracle, ours, lockstep=None):
    frame = sim.last_frame
    for k in range(frames):
        assert ours.encode(frame, lockstep) == oracle.encode(frame, lockstep), k
        q = sim.backend.servo_angles() + rng.normal(0, 0.05, sim.n_servos)
        frame = sim.step(sim.command_from_physical(rng.uniform(0.5, 0.7, sim.n_fans), q))
    assert ours.packer.seq == oracle.packer.seq


@pytest.mark.parametrize("robot", ["quad", "hex", "tri"])
def test_realistic_flight_frames_are_byte_identical(robot):
    from params.robot_description import load_description
    sim = Simulator(load_description(f"params/robots/dragon_{robot}.yaml"), "box", SimConfig(profile=load_profile("realistic")), seed=5,
                    compiled=True)
    _fly(sim, 60, np.random.default_rng(1), PackerFrameEncoder(2e-3, 1e-3), FrameEncoder(2e-3, 1e-3))


def test_ideal_world_frames_with_faults_and_free_running_flag_are_byte_identical():
    # stuck servos (error 1), objects in the box scene, the battery every 10th frame, the server's flag override
    sim = Simulator(scene="box", config=SimConfig(stuck_servos=(0, 5)), seed=2)
    rng = np.random.default_rng(2)
    oracle, ours = PackerFrameEncoder(), FrameEncoder()
    _fly(sim, 40, rng, oracle, ours, lockstep=False)
    _fly(sim, 30, rng, oracle, ours)  # > 256 packets in all: the sequence number wraps


_f32 = st.one_of(st.floats(width=32, allow_nan=True), st.sampled_from([0.0, -0.0]))


@st.composite
def _frames(draw):
    n = draw(st.integers(0, MAX_SERVOS))
    t = draw(st.floats(0.0, 1e6))
    vec = lambda k: tuple(draw(st.lists(_f32, min_size=k, max_size=k)))
    imu = tuple(WireImuSample(draw(st.floats(0.0, 1e6)), vec(3), vec(3)) for _ in range(draw(st.integers(0, 3))))
    mocap = tuple(PoseSample(draw(st.floats(0.0, 1e6)), vec(3), vec(4)) for _ in range(draw(st.integers(0, 2))))
    ints = lambda lo, hi, dtype: np.array(draw(st.lists(st.one_of(st.just(0), st.integers(lo, hi)),
                                                        min_size=n, max_size=n)), dtype=dtype)
    servo = WireServoStates(draw(st.floats(0.0, 1e6)), ints(-32768, 32767, np.int16),
                            np.array(draw(st.lists(_f32, min_size=n, max_size=n)), dtype=float),
                            ints(-32768, 32767, np.int16), ints(0, 2, np.uint8))
    battery = draw(st.one_of(st.none(), st.builds(WireBatteryState, st.just(t), st.floats(0.0, 60.0),
                                                  st.floats(0.0, 300.0), st.integers(0, 100))))
    objects = tuple(ObjectPoseSample(k, draw(st.sampled_from(["box", "plate", "a_very_long_object_name"])),
                                     PoseSample(t, vec(3), vec(4))) for k in range(draw(st.integers(0, 2))))
    truth = WireGroundTruth(t, vec(3), vec(4), vec(3), vec(3), vec(3))
    return WireSensorFrame(draw(st.integers(0, 2**32 - 1)), t, draw(st.sampled_from([0.01, 0.0025, 0.02])),
                           draw(st.booleans()), imu, mocap, servo, battery, objects, truth)


@given(_frames(), st.integers(0, 255), st.sampled_from([None, True, False]))
def test_random_frames_are_byte_identical(frame, seq, lockstep):
    oracle, ours = PackerFrameEncoder(3e-3, 2e-3), FrameEncoder(3e-3, 2e-3)
    oracle.packer.seq = ours.packer.seq = seq
    assert ours.encode(frame, lockstep) == oracle.encode(frame, lockstep)
    assert ours.packer.seq == oracle.packer.seq


@pytest.mark.parametrize("bad", ["accel", "truth", "time"])
def test_values_that_do_not_fit_fail_as_before(bad):
    """A value a field cannot hold raises the packer's error in both forms (no partial or wrong bytes)."""
    servo = WireServoStates(0.0, np.zeros(2, np.int16), np.zeros(2), np.zeros(2, np.int16), np.zeros(2, np.uint8))
    accel = (1e39, 0.0, 0.0) if bad == "accel" else (0.0, 0.0, 9.8)
    truth = WireGroundTruth(0.0, (0.0, 0.0, 1e40 if bad == "truth" else 1.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 3,
                            (0.0,) * 3, (0.0,) * 3)
    t = -1.0 if bad == "time" else 0.5
    frame = WireSensorFrame(1, 0.5, 0.01, True, (WireImuSample(t, (0.0,) * 3, accel),), (), servo, None, (), truth)
    errors = []
    for enc in (PackerFrameEncoder(), FrameEncoder()):
        with pytest.raises(Exception) as e:
            enc.encode(frame)
        errors.append(type(e.value))
    assert errors[0] is errors[1]
