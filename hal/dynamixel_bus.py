"""Dynamixel Protocol 2.0 servo bus driver (joints and gimbals) through the vendor's dynamixel-sdk over pyserial.

One bus cycle (`cycle`): a SYNC WRITE of the goal positions of every servo (no status), then the torque-enable
bytes when they changed (SYNC WRITE of address 64), then a SYNC READ of Present Current, Present Velocity and
Present Position (X-series addresses 126..135, one status packet per servo, read one by one so that a servo that
stays silent or sends a corrupted packet costs only its own slot). A status packet's alert bit (error bit 7) says
the servo's Hardware Error Status is non-zero; that servo's address 70 is then read (one READ) to report it.

Units: counts as the robot description defines them (count = count_zero + angle / count_scale, the servo's
position register), velocity in the X-series unit 0.229 rev/min at the horn, scaled by the description's pulley
(count_scale / (2 pi / 4096)), current register -> torque with the description's torque_scale (N m per unit;
jsk_dragon.md: the lab's Servo.yaml torque_scale 0.0106).

Faults never raise out of `cycle`: a timeout or a corrupted packet is counted per servo; a servo that missed
`fault_after` reads in a row is reported "not answering" (and its error flag set in ServoStates); a hardware error
status is reported with its bits. Only opening the port raises (HalOpenError naming the bus and the port).
"""
from __future__ import annotations

import math
import select
import struct
import time
from dataclasses import dataclass, field

import dynamixel_sdk as dxl
import numpy as np

from .interface import HalOpenError

ADDR_TORQUE_ENABLE, ADDR_HARDWARE_ERROR, ADDR_GOAL_POSITION = 64, 70, 116
ADDR_PRESENT_CURRENT, PRESENT_LENGTH = 126, 10          # current (2) + velocity (4) + position (4)
VELOCITY_UNIT_RPM = 0.229
COUNTS_PER_REV = 4096
SERVO_ERROR_NO_ANSWER, SERVO_ERROR_HARDWARE = 4, 8      # ServoStates.error bits beside 1 stuck, 2 overload
HARDWARE_ERROR_BITS = {0x01: "input voltage", 0x04: "overheating", 0x08: "motor encoder", 0x10: "electrical shock",
                       0x20: "overload"}


class BusPort(dxl.PortHandler):
    """The SDK's PortHandler with two changes for a control loop: the packet timeout assumes the USB latency
    timer `latency_ms` (the SDK assumes FTDI's default 16 ms, i.e. 34 ms before a silent servo is given up; the
    lab's adapters run at 1 ms), and a read with nothing waiting blocks in select for up to 0.5 ms instead of
    spinning (the SDK's receive loop polls; spinning would hold the GIL against the control loop)."""

    def __init__(self, port_name: str, latency_ms: float = 1.0):
        super().__init__(port_name)
        self.latency_ms = float(latency_ms)

    def setPacketTimeout(self, packet_length):
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + 1.0

    def readPort(self, length):
        if self.ser.in_waiting == 0:
            select.select([self.ser.fileno()], [], [], 0.0005)
        return self.ser.read(length)


@dataclass
class ServoBusStats:
    cycles: int = 0
    bytes_tx: int = 0
    bytes_rx: int = 0
    timeouts: int = 0          # status packets that did not come
    corrupt: int = 0           # status packets that failed their CRC or framing
    tx_errors: int = 0
    round_trip_us: list = field(default_factory=list)   # sync read instruction -> last status, per cycle


class DynamixelBus:
    """The servos of one bus in the description's servo order (joints, then roll/pitch per gimbal).

    `ids[i]` is servo i's Dynamixel ID; `count_scale` (rad/count) per servo for the velocity unit."""

    def __init__(self, port: str, ids, count_scale, baud: int = 1_000_000, latency_ms: float = 1.0,
                 fault_after: int = 3):
        self.port_name, self.baud = port, int(baud)
        self.ids = [int(i) for i in ids]
        if len(set(self.ids)) != len(self.ids) or not all(0 <= i <= 252 for i in self.ids):
            raise ValueError(f"servo ids {self.ids}: must be distinct, 0..252")
        self.n = len(self.ids)
        scale = np.asarray(count_scale, dtype=float)
        self.velocity_scale = VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0 * scale / (2.0 * math.pi / COUNTS_PER_REV)
        self.fault_after = int(fault_after)
        self.stats = ServoBusStats()
        self.port = BusPort(port, latency_ms)
        self.ph = dxl.PacketHandler(2.0)
        self.position = np.zeros(self.n, dtype=np.int64)
        self.velocity_raw = np.zeros(self.n, dtype=np.int64)
        self.current = np.zeros(self.n, dtype=np.int64)
        self.hardware_error = np.zeros(self.n, dtype=np.uint8)
        self.missed = np.zeros(self.n, dtype=np.int64)        # consecutive reads missed
        self.answered = np.zeros(self.n, dtype=bool)          # ever answered
        self.last_answer = np.full(self.n, -math.inf)         # monotonic s of each servo's last good status
        self._torque_sent: int | None = None
        self._index = {sid: k for k, sid in enumerate(self.ids)}
        self._read_params = list(self.ids)

    # ------------------------------------------------------------------------------------------ port
    def open(self) -> None:
        """Open the serial port; HalOpenError naming the bus and the port when it cannot be opened."""
        try:
            ok = self.port.openPort() if self.baud == dxl.port_handler.DEFAULT_BAUDRATE else \
                self.port.setBaudRate(self.baud)
        except (OSError, ValueError) as e:   # serial.SerialException is an OSError
            raise HalOpenError(f"servo bus: cannot open {self.port_name}: {e}") from None
        if not ok:
            raise HalOpenError(f"servo bus: cannot open {self.port_name} at {self.baud} baud")

    def close(self) -> None:
        if self.port.is_open:
            try:
                self.port.closePort()
            except OSError:
                pass

    # ------------------------------------------------------------------------------------------ one cycle
    def cycle(self, goal_counts, torque_mask: int | None) -> None:
        """Sync write of the goals, torque enable when it changed, sync read of the states (see module doc)."""
        st = self.stats
        st.cycles += 1
        if goal_counts is not None:
            params = []
            for sid, c in zip(self.ids, goal_counts):
                params += [sid, *struct.pack("<i", int(c))]
            self._sync_write(ADDR_GOAL_POSITION, 4, params)
        # after the goals: a servo whose torque comes on holds the goal just written (the commander's, which
        # follows the measured angle while the servo is limp), not an older one
        if torque_mask is not None and torque_mask != self._torque_sent:
            params = []
            for k, sid in enumerate(self.ids):
                params += [sid, (torque_mask >> k) & 1]
            if self._sync_write(ADDR_TORQUE_ENABLE, 1, params):
                self._torque_sent = torque_mask
        self._sync_read()

    def _sync_write(self, address: int, size: int, params: list) -> bool:
        result = self.ph.syncWriteTxOnly(self.port, address, size, params, len(params))
        self.stats.bytes_tx += 14 + len(params)
        if result != dxl.COMM_SUCCESS:
            self.stats.tx_errors += 1
            return False
        return True

    def _sync_read(self) -> None:
        st, ph, port = self.stats, self.ph, self.port
        t0 = time.perf_counter()
        if ph.syncReadTx(port, ADDR_PRESENT_CURRENT, PRESENT_LENGTH, self._read_params, self.n, False) \
                != dxl.COMM_SUCCESS:
            st.tx_errors += 1
            return
        st.bytes_tx += 14 + self.n
        now = time.monotonic()
        alerts = []
        expected = set(self.ids)
        corrupt = 0
        # the status packets in whatever order they come, each assigned to the ID it carries (the SDK's readRx
        # would discard other servos' packets while it waits for one ID: one silent servo would cost them all)
        while expected:
            port.setPacketTimeout(11 + PRESENT_LENGTH)
            rx, result = ph.rxPacket(port, False)
            if result == dxl.COMM_RX_TIMEOUT:
                break
            if result != dxl.COMM_SUCCESS:
                corrupt += 1
                continue
            sid = rx[4]
            data = rx[9:9 + PRESENT_LENGTH]
            if sid not in expected or rx[7] != 0x55 or len(data) != PRESENT_LENGTH:
                corrupt += 1
                continue
            expected.discard(sid)
            k = self._index[sid]
            st.bytes_rx += 11 + PRESENT_LENGTH
            self.current[k], self.velocity_raw[k], self.position[k] = struct.unpack("<hii", bytes(data))
            self.missed[k] = 0
            self.answered[k] = True
            self.last_answer[k] = now
            if rx[8] & 0x80:                        # alert: the Hardware Error Status is non-zero
                alerts.append(k)
            elif self.hardware_error[k]:
                self.hardware_error[k] = 0
        for sid in expected:
            self.missed[self._index[sid]] += 1
        st.corrupt += corrupt
        st.timeouts += max(0, len(expected) - corrupt)
        port.is_using = False
        st.round_trip_us.append((time.perf_counter() - t0) * 1e6)
        if len(st.round_trip_us) > 20000:
            del st.round_trip_us[:10000]
        for k in alerts:
            value, result, _ = ph.read1ByteTxRx(port, self.ids[k], ADDR_HARDWARE_ERROR)
            st.bytes_tx += 14
            if result == dxl.COMM_SUCCESS:
                st.bytes_rx += 12
                self.hardware_error[k] = value
            else:
                st.timeouts += 1

    # ------------------------------------------------------------------------------------------ results
    def error_flags(self) -> np.ndarray:
        """Per servo: SERVO_ERROR_NO_ANSWER after `fault_after` missed reads, SERVO_ERROR_HARDWARE for a
        non-zero Hardware Error Status (uint8, ServoStates.error)."""
        flags = np.where(self.missed >= self.fault_after, SERVO_ERROR_NO_ANSWER, 0)
        flags |= np.where(self.hardware_error != 0, SERVO_ERROR_HARDWARE, 0)
        return flags.astype(np.uint8)

    def faults(self) -> list[str]:
        """What is wrong (empty: every servo answers, no hardware error): one text for the silent servos, one per
        hardware error (stable texts: each is announced once per change)."""
        out = []
        silent = [sid for k, sid in enumerate(self.ids) if self.missed[k] >= self.fault_after]
        if silent:
            out.append(f"servo id {','.join(map(str, silent))}: no valid status for {self.fault_after} reads")
        for k, sid in enumerate(self.ids):
            if self.hardware_error[k] and self.missed[k] < self.fault_after:
                bits = [name for bit, name in HARDWARE_ERROR_BITS.items() if self.hardware_error[k] & bit]
                out.append(f"servo id {sid}: hardware error: {', '.join(bits) or hex(int(self.hardware_error[k]))}")
        return out

    def velocity(self) -> np.ndarray:
        """rad/s at the joint (the servo's unit, through the pulley)."""
        return self.velocity_raw * self.velocity_scale
