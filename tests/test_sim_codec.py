"""The bridge's frame encoder (shared fast packer) byte for byte against pymavlink's own encode + send, over a
flight's frames (IMU, mocap, servo, battery, object, truth, frame-end messages; running sequence numbers through
a wrap), and its COMMAND_ACK / STATUSTEXT replies; the actuator command decoded from a TCP stream."""
import math

import numpy as np

from params.mavlink import dragon as mavlink
from params.mavlink.wire import StreamDecoder
from params.robot_description import load_description
from sim_bridge.codec import FrameEncoder, command_from_message, encode_command
from sim_bridge.link_types import ActuatorCommand
from sim_bridge.simulator import SimConfig, Simulator


class _Sink:
    def __init__(self):
        self.data = b""

    def write(self, b):
        self.data += b


class PymavlinkFrameEncoder:
    """The protocol's frame messages built and sent by pymavlink (docs/sitl_protocol.md order and units)."""

    def __init__(self, position_sigma, attitude_sigma):
        self.sink = _Sink()
        self.mav = mavlink.MAVLink(self.sink, 1, 220)
        cov = [0.0] * 21
        for k, idx in enumerate((0, 6, 11, 15, 18, 20)):
            cov[idx] = (position_sigma if k < 3 else attitude_sigma) ** 2
        self.cov = cov

    def take(self):
        out, self.sink.data = self.sink.data, b""
        return out

    def send(self, msg):
        self.mav.send(msg)
        return self.take()

    def encode(self, f):
        mav, nan, us = self.mav, math.nan, lambda t: int(round(t * 1e6))
        for s in f.imu:
            mav.send(mav.highres_imu_encode(us(s.time_s), *s.accel, *s.gyro, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                            0x3F))
        for p in f.mocap:
            mav.send(mav.odometry_encode(us(p.time_s), mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                         *p.position, list(p.q), nan, nan, nan, nan, nan, nan, self.cov,
                                         [nan] + [0.0] * 20, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100))
        sv = f.servo
        pad = 24 - len(sv.position)
        mav.send(mav.dragon_servo_state_encode(us(sv.time_s), len(sv.position), list(sv.position) + [0] * pad,
                                               list(sv.velocity) + [0.0] * pad, list(sv.load) + [0] * pad,
                                               list(sv.error) + [0] * pad))
        if f.battery is not None:
            b = f.battery
            mav.send(mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                               32767, [min(round(b.voltage * 1000), 65534)] + [65535] * 9,
                                               min(round(b.current * 100), 32767), -1, -1, b.remaining_percent))
        for o in f.objects:
            mav.send(mav.dragon_object_pose_encode(us(o.pose.time_s), o.object_id, o.name.encode(),
                                                   list(o.pose.position), list(o.pose.q)))
        t = f.truth
        mav.send(mav.dragon_ground_truth_encode(f.time_usec, list(t.root_position), list(t.root_q),
                                                list(t.cog_position), list(t.cog_velocity), list(t.root_rates)))
        mav.send(mav.dragon_sim_frame_encode(f.time_usec, f.seq, round(f.period_s * 1e6), int(f.lockstep)))
        return self.take()


def test_frames_and_replies_are_byte_identical_to_pymavlink():
    desc = load_description()
    sim = Simulator(desc, "box", SimConfig(), seed=3)
    ours, ref = FrameEncoder(2e-3, 1e-3), PymavlinkFrameEncoder(2e-3, 1e-3)
    rng = np.random.default_rng(0)
    frame = sim.last_frame
    long_id = 0
    for k in range(60):  # > 256 packets: the sequence number wraps
        assert ours.encode(frame) == ref.encode(frame), k
        if k % 20 == 7:
            assert ours.ack(31010, 4, 255, 190) == ref.send(ref.mav.command_ack_encode(31010, 4, 0, 0, 255, 190))
            text = "sim event: nothing to release"
            assert ours.statustext(4, text) == ref.send(ref.mav.statustext_encode(4, text.encode()))
            text = "sim event: nothing to release " * 3   # 90 characters: chunks of 50 under one id, in order
            long_id += 1
            assert ours.statustext(4, text) == b"".join(
                ref.send(ref.mav.statustext_encode(4, text[i:i + 50].encode(), long_id, i // 50)) for i in (0, 50))
        q = sim.backend.servo_angles() + rng.normal(0, 0.05, sim.n_servos)
        frame = sim.step(sim.command_from_physical(rng.uniform(0.55, 0.7, sim.n_fans), q))
    assert ours.packer.seq == ref.mav.seq


def test_actuator_commands_decoded_from_a_stream_with_garbage():
    mav = mavlink.MAVLink(None, 1, 1)
    cmds = [ActuatorCommand(k, 10000 * k, k % 2 == 0, np.linspace(0.55, 0.6 + 0.01 * k, 8),
                            np.arange(2000, 2014) + k, 0x3FFF) for k in range(4)]
    stream = b"".join(encode_command(mav, c).pack(mav) + b"\xfd\x05garbage" for c in cmds)
    dec, got = StreamDecoder(), []
    for i in range(0, len(stream), 7):  # arbitrary TCP pieces
        got += [command_from_message(m, 8, 14) for m in dec.feed(stream[i:i + 7])
                if m.get_type() == "DRAGON_ACTUATOR_COMMAND"]
    assert [c.frame_seq for c in got] == [0, 1, 2, 3]
    for a, b in zip(got, cmds):
        np.testing.assert_allclose(a.esc_duty, b.esc_duty, rtol=1e-7)  # float32 on the wire
        assert list(a.servo_target) == list(b.servo_target) and a.armed == b.armed
        assert a.servo_torque_enable == b.servo_torque_enable and a.time_usec == b.time_usec


def test_a_decoded_command_is_immutable_and_validated_once():
    import dataclasses

    import pytest
    mav = mavlink.MAVLink(None, 1, 1)
    cmd = ActuatorCommand(3, 30000, True, np.full(8, 0.6), np.arange(2000, 2014), 0x3FFF)
    got = command_from_message(StreamDecoder().feed(encode_command(mav, cmd).pack(mav))[0], 8, 14)
    with pytest.raises(ValueError):
        got.esc_duty[0] = 2.0  # read-only: what was validated is what the simulator gets
    with pytest.raises(ValueError, match="ESC duties"):  # a modified copy is validated again
        dataclasses.replace(got, esc_duty=np.full(8, 2.0)).validate(8, 14)
    with pytest.raises(ValueError, match="expected 4 ESC"):  # and against another robot's sizes
        got.validate(4, 14)
    mutable = ActuatorCommand(3, 30000, True, np.full(8, 0.6), np.arange(2000, 2014))
    mutable.validate(8, 14)
    mutable.esc_duty[0] = np.nan  # a command with writable arrays is checked every time
    with pytest.raises(ValueError, match="ESC duties"):
        mutable.validate(8, 14)
