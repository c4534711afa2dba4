"""The bridge's actuator-command decoding (sim_bridge/codec.py): the one-packet fast path (`command_packet` +
`command_from_packet`, the lockstep's usual TCP read) against the general path it stands in for (the shared
StreamDecoder + `command_from_message`), and `command_from_message` against its previous form (ActuatorCommand's
constructor + validate), kept here as the oracle: the same command (fields, dtypes, read-only arrays, validated
once) or the same error, over random packets (hypothesis: truncated payloads, out-of-range and NaN duties,
wrong sizes, bad armed flags, corrupted, cut or concatenated bytes)."""
import numpy as np
import pytest
from hypothesis import given, strategies as st

from params.mavlink import dragon as mavlink
from params.mavlink.wire import StreamDecoder
from sim_bridge.codec import MAX_ESCS, MAX_SERVOS, command_from_message, command_from_packet, command_packet
from sim_bridge.link_types import ActuatorCommand

N_FANS, N_SERVOS = 8, 14


def previous_command_from_message(msg, n_fans, n_servos):
    """command_from_message as it was before (sim_bridge/codec.py at 037eaba)."""
    if msg.n_esc != n_fans or msg.n_servo != n_servos:
        raise ValueError(f"actuator command has n_esc={msg.n_esc}, n_servo={msg.n_servo}; this robot needs "
                         f"{n_fans} ESCs and {n_servos} servos")
    duty = np.array(msg.esc_duty[:n_fans], dtype=float)
    target = np.array(msg.servo_target[:n_servos], dtype=np.int64)
    duty.flags.writeable = target.flags.writeable = False
    cmd = ActuatorCommand(int(msg.frame_seq), int(msg.time_usec), bool(msg.armed), duty, target,
                          int(msg.servo_torque_enable))
    cmd.validate(n_fans, n_servos)
    if msg.armed not in (0, 1):
        raise ValueError(f"armed must be 0 or 1, got {msg.armed}")
    return cmd


def _outcome(fn, *args):
    try:
        return fn(*args)
    except ValueError as e:
        return f"ValueError: {e}"


def _same(a, b):
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    assert vars(a).keys() == vars(b).keys()
    for k, v in vars(a).items():
        w = getattr(b, k)
        if isinstance(v, np.ndarray):
            assert v.dtype == w.dtype and v.tobytes() == w.tobytes()
            assert v.flags.writeable == w.flags.writeable and (v.base is None) == (w.base is None)
        else:
            assert type(v) is type(w) and v == w, k


_duty = st.one_of(st.floats(0.0, 1.0, width=32), st.floats(width=32), st.sampled_from([0.0, -0.0, 1.0]))


@st.composite
def _packets(draw):
    mav = mavlink.MAVLink(None, draw(st.integers(1, 255)), draw(st.integers(0, 255)))
    mav.seq = draw(st.integers(0, 255))
    n_esc = draw(st.sampled_from([N_FANS, N_FANS, N_FANS, 4, 0, MAX_ESCS]))
    n_servo = draw(st.sampled_from([N_SERVOS, N_SERVOS, N_SERVOS, 10, 0, MAX_SERVOS]))
    duty = draw(st.lists(_duty, min_size=MAX_ESCS, max_size=MAX_ESCS))
    target = draw(st.lists(st.one_of(st.just(0), st.integers(-32768, 32767)), min_size=MAX_SERVOS,
                           max_size=MAX_SERVOS))
    if draw(st.booleans()):  # trailing zeros: a truncated payload
        cut = draw(st.integers(0, MAX_SERVOS))
        target[cut:] = [0] * (MAX_SERVOS - cut)
    msg = mav.dragon_actuator_command_encode(draw(st.integers(0, 2**64 - 1)), draw(st.integers(0, 2**32 - 1)),
                                             n_esc, n_servo, draw(st.sampled_from([0, 1, 1, 2, 255])),
                                             draw(st.integers(0, 2**32 - 1)), duty, target)
    return msg.pack(mav)


@given(_packets())
def test_one_packet_fast_path_gives_what_the_stream_decoder_path_gives(packet):
    fields = command_packet(packet)
    assert fields is not None
    msgs = StreamDecoder().feed(packet)
    assert len(msgs) == 1
    slow = _outcome(command_from_message, msgs[0], N_FANS, N_SERVOS)
    _same(_outcome(command_from_packet, fields, N_FANS, N_SERVOS), slow)
    _same(slow, _outcome(previous_command_from_message, msgs[0], N_FANS, N_SERVOS))
    assert fields[1] == msgs[0].frame_seq


@given(_packets(), st.integers(0, 200), st.integers(0, 255), st.sampled_from(["flip", "cut", "extra", "twice"]))
def test_anything_but_exactly_one_valid_packet_is_left_to_the_stream_decoder(packet, pos, byte, how):
    if how == "flip":
        pos %= len(packet)
        bad = packet[:pos] + bytes((packet[pos] ^ (byte or 1),)) + packet[pos + 1:]
        if command_packet(bad) is not None:  # a corrupted packet accepted must be one the decoder accepts too
            msgs = StreamDecoder().feed(bad)
            assert len(msgs) == 1 and msgs[0].get_type() == "DRAGON_ACTUATOR_COMMAND"
            _same(_outcome(command_from_packet, command_packet(bad), N_FANS, N_SERVOS),
                  _outcome(command_from_message, msgs[0], N_FANS, N_SERVOS))
        return
    bad = {"cut": packet[:pos % len(packet)], "extra": packet + bytes((byte,)), "twice": packet + packet}[how]
    assert command_packet(bad) is None


def test_other_messages_and_v1_packets_are_not_taken():
    mav = mavlink.MAVLink(None, 1, 1)
    assert command_packet(mav.command_long_encode(1, 220, 31010, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)) is None
    v1 = mavlink.MAVLink(None, 1, 1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    hb = v1.heartbeat_encode(0, 0, 0, 0, 0)
    assert command_packet(hb.pack(v1)) is None
    assert command_packet(b"") is None and command_packet(b"\xfd" * 20) is None


def test_the_server_takes_a_lone_command_read_through_the_fast_path():
    from sim_bridge.server import BridgeServer
    from sim_bridge.simulator import Simulator
    sim = Simulator(scene="empty")
    server = BridgeServer(sim, port=0, lockstep=True, control_port=None, log=lambda m: None)
    mav = mavlink.MAVLink(None, 1, 1)
    tgt = [int(c) for c in sim.scales.to_counts(sim.backend.servo_angles())]
    packet = mav.dragon_actuator_command_encode(sim.last_frame.time_usec, sim.frame_seq, sim.n_fans, sim.n_servos,
                                                1, 0xFFFFFFFF, [0.3] * sim.n_fans + [0.0] * 8,
                                                tgt + [0] * (MAX_SERVOS - len(tgt))).pack(mav)
    fields = command_packet(packet)
    server._actuator_command(fields[1], fields, command_from_packet)
    assert server._answered and server.stats.commands == 1
    expected = command_from_message(StreamDecoder().feed(packet)[0], sim.n_fans, sim.n_servos)
    _same(server._command, expected)
    sim.step(server._command)  # validated once: the simulator takes it as it is
    bad = bytearray(packet)
    bad[12] ^= 0xFF  # the CRC fails: not the fast path's
    assert command_packet(bytes(bad)) is None
    with pytest.raises(ValueError, match="ESC duties"):
        command_from_packet(fields[:3] + (2.0,) + fields[4:], sim.n_fans, sim.n_servos)
