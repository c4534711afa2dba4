"""The Dynamixel Protocol 2.0 driver (hal/dynamixel_bus.py, vendor dynamixel-sdk) against the emulated bus
(sim_bridge/hil/dynamixel.py, written independently from the e-Manual): packets byte-exact against the e-Manual's
documented examples, CRC and byte stuffing of both sides against each other, and the driver over a pty against the
emulator: goals, states, torque enable, a silent servo, corrupted status packets, a hardware error status."""
import struct

import dynamixel_sdk as dxl
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hal.dynamixel_bus import SERVO_ERROR_HARDWARE, SERVO_ERROR_NO_ANSWER, DynamixelBus
from hal.interface import HalOpenError
from sim_bridge.hil import dynamixel as emu

H = bytes.fromhex
# ROBOTIS e-Manual, "DYNAMIXEL Protocol 2.0", instruction and status examples (ID 1, an X-series servo)
PING = H("FF FF FD 00 01 03 00 01 19 4E")
PING_STATUS = H("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")            # model 1030, firmware 38
READ = H("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")                     # Present Position (132), 4 bytes
READ_STATUS = H("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")           # = 166
WRITE = H("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")              # Goal Position (116) = 512
WRITE_STATUS = H("FF FF FD 00 01 04 00 55 00 A1 0C")
SYNC_WRITE = H("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")   # ID1 150, ID2 170
SYNC_READ = H("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA")         # Present Position of ID 1, 2
SYNC_READ_STATUS_2 = H("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE")    # ID 2: 2079


class CapturePort(dxl.PortHandler):
    """A PortHandler that records what the SDK writes (no device)."""

    def __init__(self):
        super().__init__("capture")
        self.written = b""
        self.is_open = True

    def clearPort(self):
        pass

    def writePort(self, packet):
        self.written += bytes(packet)
        return len(packet)


def sdk_bytes(call) -> bytes:
    port, ph = CapturePort(), dxl.PacketHandler(2.0)
    port.tx_time_per_byte = 0.01
    call(ph, port)
    return port.written


def test_the_emulator_encodes_the_documented_examples_byte_exact():
    assert emu.packet(1, emu.INST_PING) == PING
    assert emu.status_packet(1, 0, bytes([0x06, 0x04, 0x26])) == PING_STATUS
    assert emu.packet(1, emu.INST_READ, struct.pack("<HH", 132, 4)) == READ
    assert emu.status_packet(1, 0, struct.pack("<i", 166)) == READ_STATUS
    assert emu.packet(1, emu.INST_WRITE, struct.pack("<Hi", 116, 512)) == WRITE
    assert emu.status_packet(1, 0) == WRITE_STATUS
    assert emu.packet(emu.BROADCAST_ID, emu.INST_SYNC_WRITE, struct.pack("<HHBiBi", 116, 4, 1, 150, 2, 170)) \
        == SYNC_WRITE
    assert emu.packet(emu.BROADCAST_ID, emu.INST_SYNC_READ, struct.pack("<HHBB", 132, 4, 1, 2)) == SYNC_READ
    assert emu.status_packet(2, 0, struct.pack("<i", 2079)) == SYNC_READ_STATUS_2


def test_the_vendor_sdk_sends_the_documented_examples_byte_exact():
    assert sdk_bytes(lambda ph, p: ph.txPacket(p, [0] * 4 + [1, 3, 0, dxl.INST_PING] + [0, 0])) == PING
    assert sdk_bytes(lambda ph, p: ph.readTx(p, 1, 132, 4)) == READ
    assert sdk_bytes(lambda ph, p: ph.writeTxOnly(p, 1, 116, 4, list(struct.pack("<i", 512)))) == WRITE
    assert sdk_bytes(lambda ph, p: ph.syncWriteTxOnly(p, 116, 4, [1, 150, 0, 0, 0, 2, 170, 0, 0, 0], 10)) \
        == SYNC_WRITE
    assert sdk_bytes(lambda ph, p: ph.syncReadTx(p, 132, 4, [1, 2], 2, False)) == SYNC_READ


def test_the_emulator_parses_and_answers_the_documented_examples():
    bus = emu.EmulatedBus([1, 2])
    try:
        bus.servos[1].set_present(166, 0, 0)
        bus.servos[2].set_present(2079, 0, 0)
        bus.servos[1].table[0:2] = struct.pack("<H", 1030)
        bus.servos[1].table[6] = 38
        parser = emu.PacketParser()
        answers = {}
        for name, pkt in (("ping", PING), ("read", READ), ("write", WRITE), ("sync_read", SYNC_READ)):
            (sid, inst, params), = parser.feed(pkt)
            answers[name] = [p for _, p in bus.handle_packet(sid, inst, params)]
        assert answers["ping"] == [PING_STATUS]
        assert answers["read"] == [READ_STATUS]
        assert answers["write"] == [WRITE_STATUS] and bus.servos[1].goal_position() == 512
        assert answers["sync_read"] == [READ_STATUS, SYNC_READ_STATUS_2]
        (sid, inst, params), = parser.feed(SYNC_WRITE)
        assert bus.handle_packet(sid, inst, params) == []           # a broadcast write has no status
        assert (bus.servos[1].goal_position(), bus.servos[2].goal_position()) == (150, 170)
    finally:
        bus.close()


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=1, max_size=80))
def test_crc_agrees_with_the_vendor_sdk_and_the_bitwise_definition(data):
    sdk = dxl.PacketHandler(2.0).updateCRC(0, list(data), len(data))
    assert emu.crc16(data) == emu.crc16_bitwise(data) == sdk


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0xFF, 0xFD, 0x00, 0x01]), min_size=1, max_size=40))
def test_byte_stuffing_agrees_with_the_vendor_sdk_and_round_trips(params):
    body = bytes([0x03]) + bytes(params)                 # WRITE + params full of FF FF FD patterns
    pkt = list(emu.HEADER + bytes([1]) + struct.pack("<H", len(body) + 2) + body + b"\0\0")
    sdk = dxl.PacketHandler(2.0).addStuffing(pkt)
    n = struct.unpack("<H", bytes(sdk[5:7]))[0]
    assert bytes(sdk[7:7 + n - 2]) == emu.stuff(body)
    assert emu.unstuff(emu.stuff(body)) == body
    # a stuffed packet parses back to the original parameters
    (sid, inst, got), = emu.PacketParser().feed(emu.packet(1, 0x03, bytes(params)))
    assert (sid, inst, got) == (1, 0x03, bytes(params))


# ---------------------------------------------------------------------------------------- driver <-> emulator
N = 6
SCALE = [0.00076699] * 2 + [0.001534] * 4


@pytest.fixture()
def bus():
    b = emu.EmulatedBus(range(11, 11 + N))
    for k, s in enumerate(b.servos.values()):
        s.set_present(2000 + k, -5 + k, 30 - k)
    b.start()
    # a generous packet timeout (41 ms): the emulator thread shares a loaded machine with these tests; a late
    # packet would be a timeout here, not the fault under test
    d = DynamixelBus(b.path, range(11, 11 + N), SCALE, latency_ms=20.0)
    d.open()
    yield b, d
    d.close()
    b.close()


def test_driver_writes_goals_and_torque_and_reads_the_states(bus):
    b, d = bus
    goals = [16645119, 2047, -1, 3000, 4095, 0]          # 16645119 = FF FF FD 00: stuffed on the wire
    d.cycle(goals, 0b101101)
    assert [s.goal_position() for s in b.servos.values()] == goals
    assert [s.torque_enabled() for s in b.servos.values()] == [True, False, True, True, False, True]
    assert d.position.tolist() == [2000 + k for k in range(N)]
    assert d.current.tolist() == [30 - k for k in range(N)]
    unit = 0.229 * 2 * np.pi / 60 / (2 * np.pi / 4096)
    np.testing.assert_allclose(d.velocity(), [(-5 + k) * unit * s for k, s in enumerate(SCALE)])
    assert d.error_flags().tolist() == [0] * N and d.faults() == []
    b.servos[12].set_present(0x00FDFFFF, 0, 0)             # a status packet that needs stuffing
    d.cycle(goals, 0b101101)
    assert d.position[1] == 0x00FDFFFF
    assert b.servos[11].writes == 3                        # torque once (unchanged the second time), goals twice


def test_a_servo_whose_torque_comes_on_gets_its_goal_first(bus):
    """Torque on again after a limp spell (MAV_CMD_DRAGON_SERVO_TORQUE): the goal of the same cycle (the present
    angle the commander followed) is written before the torque byte, so the servo never drives to an older goal."""
    b, d = bus
    order = []
    for s in b.servos.values():
        write = s.write
        s.write = lambda address, data, write=write, sid=s.servo_id: (order.append((sid, address)), write(address, data))[1]
    d.cycle([100] * N, 0)                                  # limp
    d.cycle([2000 + k for k in range(N)], 0b111111)        # on again, at the present angles
    assert [s.torque_enabled() for s in b.servos.values()] == [True] * N
    assert [s.goal_position() for s in b.servos.values()] == [2000 + k for k in range(N)]
    for sid in b.servos:
        mine = [a for i, a in order if i == sid]
        assert mine == [emu.ADDR_GOAL_POSITION, emu.ADDR_TORQUE_ENABLE] * 2


def test_a_silent_servo_is_a_fault_after_three_reads_and_the_others_still_read(bus):
    b, d = bus
    d.cycle([2047] * N, None)
    b.servos[13].silent = True
    for k in range(3):
        b.servos[14].set_present(2100 + k, 0, 0)
        d.cycle([2047] * N, None)
        assert d.position[3] == 2100 + k                   # the servo after the silent one
    assert d.error_flags().tolist() == [0, 0, SERVO_ERROR_NO_ANSWER, 0, 0, 0]
    assert d.faults() == ["servo id 13: no valid status for 3 reads"]
    assert d.stats.timeouts >= 3
    b.servos[13].silent = False
    d.cycle([2047] * N, None)
    assert d.faults() == [] and d.error_flags().tolist() == [0] * N


def test_a_corrupted_status_packet_is_counted_and_persistent_corruption_is_a_fault(bus):
    b, d = bus
    b.servos[15].corrupt = True
    d.cycle([2047] * N, None)
    assert d.stats.corrupt == 1 and d.faults() == []       # one bad packet: counted, not yet a fault
    d.cycle([2047] * N, None)
    d.cycle([2047] * N, None)
    assert d.faults() == ["servo id 15: no valid status for 3 reads"]
    assert d.position[5] == 2005                           # the servo after it reads fine


def test_a_hardware_error_status_is_read_and_reported(bus):
    b, d = bus
    b.servos[12].table[emu.ADDR_HARDWARE_ERROR] = 0x20      # overload: the alert bit of every status packet
    d.cycle([2047] * N, None)
    assert d.error_flags()[1] == SERVO_ERROR_HARDWARE
    assert d.faults() == ["servo id 12: hardware error: overload"]


def test_a_missing_port_fails_at_open_naming_the_bus():
    d = DynamixelBus("/dev/does-not-exist", [1, 2], [0.001, 0.001])
    with pytest.raises(HalOpenError, match="servo bus: cannot open /dev/does-not-exist"):
        d.open()
