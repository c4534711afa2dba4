"""SITL transport: the flight stack's side of the bridge link (docs/sitl_protocol.md).

TCP client of the bridge (MAVLink 2, sysid 1, compid 1). `next_frame` reads until DRAGON_SIM_FRAME and returns
one SensorFrame decoded by the HAL drivers (the frame's fixed message set by one kernel call, hal/sitl_frame.py); `send_command` answers with DRAGON_ACTUATOR_COMMAND. Lockstep and
free-running bridges use the same path (the frame says which). Bad input never raises out of `next_frame`:
bytes that are not a MAVLink packet are skipped until the next start marker, a packet failing its CRC costs
one byte (so a false start cannot swallow the good packets behind it, see `split_packets`), and messages the
drivers reject are counted in `stats` (and in the frame's `rejected`) and dropped.
"""
from __future__ import annotations

import math
import select
import socket
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from params.lockstep_spin import LockstepSpin
from params.mavlink import dragon as mavlink
from params.mavlink.statustext import TextAssembler
from params.mavlink.wire import Packer
from params.robot_description import RobotDescription, load_description

from .battery import BatteryDriver
from .esc import EscDriver
from .imu import ImuDriver
from .interface import ActuatorSetpoint, DeviceHealth, HalDisconnected, HalTimeout
from .mavlink_framing import FramingStats
from .mocap import MocapDriver, decode_object_pose, pose_floats
from .servo import ServoDriver
from .sitl_command import PACKET_MAX, pack_actuator_command
from .sitl_frame import IMU_ID, ODOMETRY_ID, SERVO_ID, DecodedRun, FrameDecoder
from .sitl_wire import field_positions
from .sitl_write import write_command
from .types import GroundTruth, ImuSample, MocapSample, SensorError, SensorFrame, ServoStates

SYSID, COMPID = 1, 1
MAX_ESC, MAX_SERVO = 16, 24
ACTUATOR_COMMAND_ID = mavlink.MAVLINK_MSG_ID_DRAGON_ACTUATOR_COMMAND
SIM_FRAME_ID = mavlink.MAVLINK_MSG_ID_DRAGON_SIM_FRAME


_NDARRAY, _F64 = np.ndarray, np.dtype(np.float64)

SHORT_WAIT_S = 0.002   # waits shorter than this are polled, not left to a blocking wait
SEND_TIMEOUT_S = 1.0   # a send that finds no room in the socket buffer for this long: the link is lost


class SitlTimeout(HalTimeout):
    """No complete frame (or no bridge) within the timeout."""


class SitlDisconnected(HalDisconnected):
    """The bridge closed the link."""


@dataclass
class LinkStats(FramingStats):
    frames: int = 0
    frames_skipped: int = 0     # gaps in frame_seq (free-running bridge, or frames lost)
    rejected: int = 0           # decoded messages the drivers refused
    ignored: int = 0            # valid messages this link does not use (HEARTBEAT, COMMAND_ACK, ...)
    commands_sent: int = 0
    lockstep_blocked: int = 0   # lockstep waits that blocked at once, the machine's CPUs contended (no poll)
    bridge_text: str = ""       # the bridge's last STATUSTEXT (e.g. why it rejected a command)


class SitlTransport:
    """The bridge link, the first backend of the HAL interface (hal.interface.Hal). `desc` (default: the quad)
    sizes the servo, ESC and battery drivers; the drivers are attributes (`imu`, `mocap`, `servo`, `esc`,
    `battery`) so their health and settings can be read and set. `write` converts one SI actuator set with them
    and answers the last frame `next_frame` delivered (`send_command` is the same in wire units)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 4560, desc: RobotDescription | None = None,
                 mocap: MocapDriver | None = None, imu: ImuDriver | None = None):
        self.host, self.port = host, port
        desc = desc if desc is not None else load_description()
        self.imu = imu if imu is not None else ImuDriver()
        self.mocap = mocap if mocap is not None else MocapDriver()
        self.servo = ServoDriver(desc)
        self.esc = EscDriver(desc)
        self.battery = BatteryDriver(desc)
        self.esc_duty = np.zeros(self.esc.n_fans)   # the duties of the last write (telemetry)
        self._duty = np.zeros(self.esc.n_fans)      # write's duty kernel output
        self._command_buf = np.zeros(PACKET_MAX, dtype=np.uint8)   # write's packet (hal/sitl_command.py)
        self._command_view = memoryview(self._command_buf)
        # compile (or load from the cache) write's kernels now, not in the first control tick
        self.esc.duty_into(self._duty, np.zeros(self.esc.n_modules), None, True, False)
        pack_actuator_command(self._command_buf, 0, SYSID, COMPID, 0, 0, 0, False, self._duty, self.servo._counts)
        self._delivered: SensorFrame | None = None  # the last frame next_frame returned: write answers it
        # `dragon fly --timeline` (tools/bench_lockstep.py): perf_counter_ns of every read that brought bytes and of
        # every command sent; None: not recorded
        self.timeline: dict | None = None
        self.stats = LinkStats()
        self._sock: socket.socket | None = None
        self._packer = Packer(SYSID, COMPID)  # our packets, one running sequence number (as pymavlink's)
        # the frame's messages decoded by one kernel call (hal/sitl_frame.py)
        self._decoder = FrameDecoder(lambda: (self.imu, self.servo), self.stats)
        self._pending: deque = deque()
        self._last_seq: int | None = None
        self._servos = None
        self._battery = None
        self._objects: dict = {}
        self._frame_t = 0.0  # time of the last completed frame (the battery message carries no stamp)
        self._texts = TextAssembler()
        self._new_frame()
        M = mavlink
        self._handlers = {
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self._on_imu,
            M.MAVLINK_MSG_ID_ODOMETRY: self._on_mocap,
            M.MAVLINK_MSG_ID_ATT_POS_MOCAP: self._on_mocap,
            M.MAVLINK_MSG_ID_DRAGON_SERVO_STATE: self._on_servo,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self._on_battery,
            M.MAVLINK_MSG_ID_DRAGON_OBJECT_POSE: self._on_object,
            M.MAVLINK_MSG_ID_DRAGON_GROUND_TRUTH: self._on_ground_truth,
            M.MAVLINK_MSG_ID_STATUSTEXT: self._on_statustext,
        }
        self._fast_handlers = self._tuple_handlers()
        # lockstep: how long to poll for the bridge's next frame before blocking. A vCPU that halts while its
        # process blocks comes back with cold caches (this machine: ~40 % more work per frame), and the bridge
        # answers within ~0.5 ms; 0 = always block (the default; the runtime sets it for lockstep)
        self.spin_s = 0.0
        self._spin: LockstepSpin | None = None
        self._esc_pad = [0.0] * MAX_ESC
        self._servo_pad = [0] * MAX_SERVO

    # ------------------------------------------------------------------------------------------ link
    def connect(self, timeout: float = 10.0) -> None:
        """Connect to the bridge, retrying until it listens; SitlTimeout after `timeout` s."""
        self.close()
        deadline = time.monotonic() + timeout
        last = None
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise SitlTimeout(f"no SITL bridge at {self.host}:{self.port} within {timeout} s ({last})")
            try:
                sock = socket.create_connection((self.host, self.port), timeout=min(left, 1.0))
                break
            except OSError as e:
                last = e
                time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # non-blocking for good: a socket timeout costs a mode switch (ioctl) per change and a poll(2) before
        # every send and recv, on the lockstep's path each period; waits are select(2)s (`_wait_readable`)
        sock.setblocking(False)
        self._sock = sock
        # a new connection is a new run of the bridge: its clock may start over
        self._decoder.reset()
        self._pending.clear()
        self._last_seq = None
        self.imu.reset()
        self.mocap.reset()
        self._servos = self._battery = None
        self._objects = {}
        self._frame_t = 0.0
        self._delivered = None
        self._new_frame()

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock = None

    @property
    def connected(self) -> bool:
        return self._sock is not None

    def _read(self, deadline: float) -> None:
        if self._sock is None:
            raise SitlDisconnected("not connected")
        now = time.monotonic()
        if deadline - now <= 0:
            raise SitlTimeout("no complete SITL frame within the timeout")
        try:
            # poll first: for `spin_s`, and always for waits shorter than SHORT_WAIT_S (a blocking wait can
            # come back late: a socket timeout is rounded up to whole milliseconds, a 0.2 ms poll of the
            # real-time loop took 1.3 ms); but a longer lockstep wait on a contended machine blocks at once
            # (params/lockstep_spin.py: a poll there is preempted and delays the bridge)
            if self._spin is not None and deadline - now > SHORT_WAIT_S and self._spin.spin_s() == 0.0:
                self.stats.lockstep_blocked += 1
                data = None
            else:
                data = self._recv_polling(min(deadline, now + max(self.spin_s, SHORT_WAIT_S)))
            if data is None:
                left = deadline - time.monotonic()
                if left <= 0 or not self._wait_readable(left):
                    raise SitlTimeout("no complete SITL frame within the timeout")
                data = self._sock.recv(65536)
        except (socket.timeout, BlockingIOError):
            raise SitlTimeout("no complete SITL frame within the timeout") from None
        except OSError as e:
            self.close()
            raise SitlDisconnected(f"SITL link lost: {e}") from None
        if not data:
            self.close()
            raise SitlDisconnected("the SITL bridge closed the link")
        if self.timeline is not None:
            self.timeline["bytes_in"].append(time.perf_counter_ns())
        self._pending.extend(self._decoder.feed(data))

    def _recv_polling(self, end: float):
        """Poll the socket without blocking until `end` (monotonic s); the bytes, or None when nothing came
        (the caller then blocks for the rest of its timeout). See `spin_s`."""
        sock = self._sock
        now = time.monotonic
        while True:
            try:
                return sock.recv(65536)
            except BlockingIOError:
                if now() >= end:
                    return None

    def next_frame(self, timeout: float = 1.0) -> SensorFrame:
        """Read until DRAGON_SIM_FRAME; returns that frame's sensor data. Messages after it stay queued for the
        next call. Raises SitlTimeout (partial data kept) or SitlDisconnected."""
        deadline = time.monotonic() + timeout
        pending, handlers = self._pending, self._handlers
        fast, decoder = self._fast_handlers, self._decoder
        while True:
            while pending:
                msg = pending.popleft()
                cls = msg.__class__
                if cls is DecodedRun:          # the frame's messages as the kernel's rows (hal/sitl_frame.py)
                    if msg.prm is not decoder.params():    # a driver changed since: its checks, the tuple way
                        pending.extendleft(reversed(msg.wire_tuples()))
                        continue
                    if msg.rows.shape[0]:
                        self._take_rows(msg.rows)
                    if msg.frame is not None:
                        return self._finish_frame_fields(*msg.frame)
                    continue
                if cls is tuple:               # (msg_id, wire tuple) of the frame's fixed set (hal/sitl_wire.py)
                    msg_id, msg = msg
                    if msg_id == SIM_FRAME_ID:
                        return self._finish_frame_fields(*self._frame_fields(msg))
                    handler = fast[msg_id]
                else:
                    msg_id = msg.get_msgId()  # not msg.id: HIGHRES_IMU has a field named id
                    if msg_id == SIM_FRAME_ID:
                        return self._finish_frame(msg)
                    handler = handlers.get(msg_id)
                    if handler is None:
                        self.stats.ignored += 1
                        continue
                try:
                    handler(msg)
                except (SensorError, ValueError, TypeError, IndexError) as e:
                    self.stats.rejected += 1
                    self.stats.last_error = str(e)
                    self._frame_rejected += 1
            self._read(deadline)

    def send_command(self, frame_seq: int, time_usec: int, esc_duty, servo_counts, armed: bool,
                     torque_enable_mask: int) -> None:
        """DRAGON_ACTUATOR_COMMAND answering frame `frame_seq`. ValueError (nothing sent) on duties outside
        [0, 1] or non-finite, counts outside int16, too many outputs, or fields out of their wire range."""
        duty = _floats(esc_duty)
        counts = _ints(servo_counts)
        if len(duty) > MAX_ESC or len(counts) > MAX_SERVO:
            raise ValueError(f"send_command: {len(duty)} ESC / {len(counts)} servo outputs; allowed: "
                             f"<= {MAX_ESC} / <= {MAX_SERVO}")
        for d in duty:
            if not 0.0 <= d <= 1.0:  # also rejects NaN
                raise ValueError(f"send_command: ESC duty {duty}; allowed: finite values in [0, 1]")
        for c in counts:
            if not -32768 <= c <= 32767:
                raise ValueError(f"send_command: servo counts {counts}; allowed: int16")
        if not (0 <= frame_seq < 2 ** 32 and 0 <= time_usec < 2 ** 64 and 0 <= torque_enable_mask < 2 ** 32):
            raise ValueError(f"send_command: frame_seq {frame_seq}, time_usec {time_usec} or torque mask "
                             f"{torque_enable_mask} out of its wire range")
        self._send_command_lists(int(frame_seq), int(time_usec), duty, counts, armed, int(torque_enable_mask))

    def _send_command_lists(self, frame_seq: int, time_usec: int, duty: list, counts: list, armed: bool,
                            mask: int) -> None:
        """The command packed and sent, its values already in their wire ranges (send_command checks them;
        `write`'s drivers produce them so: duties clipped to the description's [duty_min, duty_max] within [0, 1],
        counts clamped to limits the servo driver proved to fit int16)."""
        if self._sock is None:
            raise SitlDisconnected("not connected")
        # the unused outputs are zeros (the wire arrays have a fixed length)
        self._send_bytes(self._packer.pack(ACTUATOR_COMMAND_ID, (
            time_usec, frame_seq, len(duty), len(counts), 1 if armed else 0, mask,
            duty + self._esc_pad[len(duty):], counts + self._servo_pad[len(counts):])))
        self.stats.commands_sent += 1

    # ---------------------------------------------------------------------------------- HAL interface
    def write(self, sp: ActuatorSetpoint) -> None:
        """One SI actuator set -> DRAGON_ACTUATOR_COMMAND answering the last delivered frame: thrust -> duty at the
        battery voltage of that frame (the ESC driver), angles -> counts (the servo driver). ValueError and nothing
        sent when a driver refuses the set; SitlDisconnected before any frame was delivered."""
        frame = self._delivered
        if frame is None:
            raise SitlDisconnected("no frame delivered yet: nothing to answer")
        if not self._write_fast(sp, frame):
            self._write_drivers(sp, frame)

    def _write_fast(self, sp: ActuatorSetpoint, frame: SensorFrame) -> bool:
        """`write` by one kernel call (hal/sitl_write.py) when the set is float64 arrays of the drivers' shapes
        and every value is finite; False (nothing sent, nothing but the kernels' output buffers changed) for
        anything else, which `_write_drivers` then refuses or sends."""
        thrust, q, phi, theta = sp.thrust, sp.joints, sp.gimbal_roll, sp.gimbal_pitch
        esc, servo, sock = self.esc, self.servo, self._sock
        if not (thrust.__class__ is _NDARRAY and q.__class__ is _NDARRAY and phi.__class__ is _NDARRAY
                and theta.__class__ is _NDARRAY and thrust.dtype is _F64 and q.dtype is _F64 and phi.dtype is _F64
                and theta.dtype is _F64 and thrust.shape == (esc.n_modules,) and q.shape == (servo.n_joints,)
                and phi.shape == (servo.n_gimbals,) and theta.shape == (servo.n_gimbals,) and sock is not None
                and esc.n_fans <= MAX_ESC and servo.n_servo <= MAX_SERVO):
            return False
        battery = frame.battery
        try:
            i, vi, j, vj, w = esc.blend_for(battery.voltage if battery is not None else None)
        except ValueError:
            return False
        time_usec = int(round(frame.t * 1e6))
        if not 0 <= time_usec < 2 ** 63:
            return False
        try:
            mask = servo.torque_enable_mask(sp.torque_joints, sp.torque_gimbals) \
                if not (sp.torque_joints and sp.torque_gimbals) else servo.all_enabled_mask
        except ValueError:                    # raised again by the drivers' path, after their conversions
            return False
        e, duty, packer = esc.esc, self._duty, self._packer
        kf = esc.fans_per_module
        n = write_command(thrust, sp.armed, sp.on_ground, vi / kf, *esc._kernel_maps[i], vj / kf, *esc._kernel_maps[j], w,
                          e.duty_min, e.duty_max, kf, e.duty_idle, duty, q, phi, theta, servo.lower, servo.upper,
                          servo.count_zero, servo.count_scale, servo._counts, servo._clamped, self._command_buf,
                          packer.seq, packer.sysid, packer.compid, time_usec, frame.frame_seq, mask)
        if n < 0:
            return False
        servo.clamped = servo._clamped.copy()
        packer.seq = (packer.seq + 1) & 0xFF
        self._send_bytes(self._command_view[:n])
        self.stats.commands_sent += 1
        self.esc_duty = duty.copy()
        return True

    def _write_drivers(self, sp: ActuatorSetpoint, frame: SensorFrame) -> None:
        """`write` through the drivers' calls, each with its checks (the path of anything `_write_fast` leaves)."""
        battery = frame.battery
        duty, servo = self._duty, self.servo
        # the drivers' kernels: duties into self._duty, counts into servo._counts (ValueError on a bad set)
        self.esc.duty_into(duty, sp.thrust, battery.voltage if battery is not None else None, sp.armed, sp.on_ground)
        servo.convert(sp.joints, sp.gimbal_roll, sp.gimbal_pitch)
        mask = servo.torque_enable_mask(sp.torque_joints, sp.torque_gimbals) \
            if not (sp.torque_joints and sp.torque_gimbals) else servo.all_enabled_mask
        if len(duty) > MAX_ESC or servo.n_servo > MAX_SERVO:
            raise ValueError(f"write: {len(duty)} ESC / {servo.n_servo} servo outputs; allowed: "
                             f"<= {MAX_ESC} / <= {MAX_SERVO}")
        time_usec = int(round(frame.t * 1e6))
        if self._sock is None:
            raise SitlDisconnected("not connected")
        if not 0 <= time_usec < 2 ** 63:      # beyond the kernel's int64 (never in a simulation): the shared packer
            self._send_command_lists(frame.frame_seq, time_usec, duty.tolist(), servo._counts.tolist(), sp.armed,
                                     mask)
        else:
            packer = self._packer
            n = pack_actuator_command(self._command_buf, packer.seq, packer.sysid, packer.compid, time_usec,
                                      frame.frame_seq, mask, sp.armed, duty, servo._counts)
            packer.seq = (packer.seq + 1) & 0xFF
            self._send_bytes(self._command_view[:n])
            self.stats.commands_sent += 1
        self.esc_duty = duty.copy()

    def use_lockstep(self, spin_s: float) -> None:
        """A lockstep bridge: poll this long for its next frame before blocking (see `spin_s`), while the machine's
        CPUs are not contended (params/lockstep_spin.py)."""
        self.spin_s = float(spin_s)
        self._spin = LockstepSpin(self.spin_s)

    def split_servo_angles(self, values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.servo.split_angles(values)

    def health(self) -> dict[str, DeviceHealth]:
        """One device: the bridge link (the simulator reports sensor faults inside the frames)."""
        s = self.stats
        ok = self._sock is not None
        return {"sitl": DeviceHealth("sitl", ok, "" if ok else "not connected to the SITL bridge",
                                     errors=s.rejected + s.bad_packets)}

    def figures(self) -> dict:
        return {}

    def send(self, msg) -> None:
        """Send any MAVLink message on the link (e.g. COMMAND_LONG MAV_CMD_DRAGON_SIM_EVENT)."""
        if self._sock is None:
            raise SitlDisconnected("not connected")
        self._send_bytes(self._packer.pack_message(msg))

    def _wait_readable(self, timeout: float) -> bool:
        """Block until the socket has data (or the peer closed it) or `timeout` s passed; whether it is readable."""
        return bool(select.select([self._sock], [], [], timeout)[0])

    def _send_bytes(self, data: bytes) -> None:
        """Send all of `data`: at once on the non-blocking socket as a rule (a command is ~150 bytes), waiting
        for room up to SEND_TIMEOUT_S in all when the bridge stops reading."""
        if self.timeline is not None:
            self.timeline["command_out"].append(time.perf_counter_ns())
        try:
            sent = self._sock.send(data)
        except BlockingIOError:
            sent = 0
        except OSError as e:
            self.close()
            raise SitlDisconnected(f"SITL link lost while sending: {e}") from None
        if sent < len(data):
            self._send_rest(memoryview(data)[sent:])

    def _send_rest(self, view: memoryview) -> None:
        deadline = time.monotonic() + SEND_TIMEOUT_S
        sock = self._sock
        try:
            while view:
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([], [sock], [], left)[1]:
                    raise socket.timeout("timed out")
                try:
                    view = view[sock.send(view):]
                except BlockingIOError:
                    pass
        except OSError as e:
            self.close()
            raise SitlDisconnected(f"SITL link lost while sending: {e}") from None

    # ------------------------------------------------------------------------------------ frame assembly
    def _new_frame(self) -> None:
        self._frame_imu = []
        self._frame_mocap = []
        self._frame_gt = None
        self._frame_rejected = 0

    def _finish_frame(self, msg) -> SensorFrame:
        return self._finish_frame_fields(msg.time_usec, msg.frame_seq, msg.period_us, msg.lockstep)

    def _finish_frame_fields(self, time_usec, seq, period_us, lockstep) -> SensorFrame:
        if self._last_seq is not None and seq > self._last_seq + 1:
            self.stats.frames_skipped += seq - self._last_seq - 1
        self._last_seq = seq
        self.stats.frames += 1
        frame = SensorFrame(time_usec * 1e-6, seq, period_us * 1e-6, bool(lockstep),
                            self._frame_imu, self._frame_mocap, self._servos, self._battery,
                            dict(self._objects), self._frame_gt, self._frame_rejected)
        self._new_frame()
        self._frame_t = frame.t
        self._delivered = frame
        return frame

    def _take_rows(self, rows: np.ndarray) -> None:
        """A DecodedRun's rows (values checked and converted by the kernel) through the drivers' state: stamps
        newer than the last, the mocap health record; the samples' arrays are views of the run's own rows."""
        imu, mocap = self.imu, self.mocap
        for j, (kind, t) in enumerate(rows[:, :2].tolist()):
            try:
                if kind == IMU_ID:
                    imu.accept(t)
                    self._frame_imu.append(ImuSample(t, rows[j, 2:5], rows[j, 5:8]))
                elif kind == ODOMETRY_ID:
                    mocap.accept(t, tuple(rows[j, 2:9].tolist()))
                    self._frame_mocap.append(MocapSample(t, rows[j, 2:5], rows[j, 5:9]))
                elif kind == SERVO_ID:
                    n = self.servo.n_servo
                    self._servos = ServoStates(t, rows[j, 2:2 + n], rows[j, 2 + n:2 + 2 * n],
                                               rows[j, 2 + 2 * n:2 + 3 * n], rows[j, 2 + 3 * n:2 + 4 * n].astype(np.uint8))
                else:                          # DRAGON_GROUND_TRUTH
                    self._frame_gt = GroundTruth(t, rows[j, 2:5], rows[j, 5:9], rows[j, 9:12], rows[j, 12:15],
                                                 rows[j, 15:18])
            except SensorError as e:
                self.stats.rejected += 1
                self.stats.last_error = str(e)
                self._frame_rejected += 1

    def _tuple_handlers(self) -> dict:
        """msg_id -> handler of the message's unpacked wire tuple (the same drivers as `_handlers`, given the
        fields at their wire positions, `field_positions`)."""
        from operator import itemgetter
        M = mavlink
        f = field_positions(M.MAVLINK_MSG_ID_HIGHRES_IMU)
        imu_fields = itemgetter(*(f[k] for k in ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
                                                 "fields_updated", "id")))
        f = field_positions(M.MAVLINK_MSG_ID_ODOMETRY)
        odo_fields = itemgetter(*(f[k] for k in ("time_usec", "frame_id", "child_frame_id", "quality")))
        odo_p, odo_q = itemgetter(f["x"], f["y"], f["z"]), f["q"]
        f = field_positions(M.MAVLINK_MSG_ID_DRAGON_SERVO_STATE)
        servo_fields = itemgetter(*(f[k] for k in ("time_usec", "n_servo", "position", "velocity", "load", "error")))
        f = field_positions(M.MAVLINK_MSG_ID_DRAGON_GROUND_TRUTH)
        gt_fields = itemgetter(*(f[k] for k in ("time_usec", "root_position", "root_q", "cog_position",
                                                "cog_velocity", "root_rates")))
        f = field_positions(SIM_FRAME_ID)
        self._frame_fields = itemgetter(*(f[k] for k in ("time_usec", "frame_seq", "period_us", "lockstep")))
        # the drivers looked up at each call: they are attributes that may be replaced

        def on_imu(t) -> None:
            self._frame_imu.append(self.imu.decode_fields(*imu_fields(t)))

        def on_odometry(t) -> None:
            self._frame_mocap.append(self.mocap.decode_odometry(*odo_fields(t), odo_p(t), t[odo_q]))

        def on_servo(t) -> None:
            self._servos = self.servo.decode_state_fields(*servo_fields(t))

        def on_ground_truth(t) -> None:
            self._frame_gt = ground_truth_from_fields(*gt_fields(t))

        return {M.MAVLINK_MSG_ID_HIGHRES_IMU: on_imu, M.MAVLINK_MSG_ID_ODOMETRY: on_odometry,
                M.MAVLINK_MSG_ID_DRAGON_SERVO_STATE: on_servo, M.MAVLINK_MSG_ID_DRAGON_GROUND_TRUTH: on_ground_truth}

    def _on_imu(self, msg) -> None:
        self._frame_imu.append(self.imu.decode(msg))

    def _on_mocap(self, msg) -> None:
        self._frame_mocap.append(self.mocap.decode(msg))

    def _on_servo(self, msg) -> None:
        self._servos = self.servo.decode_state(msg)

    def _on_battery(self, msg) -> None:
        # stamped with the newest time known on the link: the latest IMU sample of this frame if any
        t = self._frame_imu[-1].t if self._frame_imu else self._frame_t
        self._battery = self.battery.decode(msg, t)

    def _on_object(self, msg) -> None:
        name, pose = decode_object_pose(msg)
        self._objects[name] = pose

    def _on_ground_truth(self, msg) -> None:
        self._frame_gt = decode_ground_truth(msg)

    def _on_statustext(self, msg) -> None:
        text = self._texts.join(msg)          # chunked past 50 characters: the whole text with its last chunk
        if text is not None:
            self.stats.bridge_text = text


def decode_ground_truth(msg) -> GroundTruth:
    """DRAGON_GROUND_TRUTH (NED/FRD) -> GroundTruth (ENU/FLU)."""
    return ground_truth_from_fields(msg.time_usec, msg.root_position, msg.root_q, msg.cog_position, msg.cog_velocity,
                                    msg.root_rates)


def ground_truth_from_fields(time_usec, root_position, root_q, cog, vel, rates) -> GroundTruth:
    """`decode_ground_truth` on the message's fields (sequences for the arrays; the fast path's way)."""
    pose = pose_floats(root_position, root_q, "DRAGON_GROUND_TRUTH")
    if len(cog) != 3 or len(vel) != 3 or len(rates) != 3 or not all(map(math.isfinite, (*cog, *vel, *rates))):
        raise SensorError("DRAGON_GROUND_TRUTH: non-finite CoG position, velocity or rates")
    # params.frames' conversions written out on floats (the tests compare): NED -> ENU (y, x, -z) for the CoG
    # position and velocity, FRD -> FLU (x, -y, -z) for the rates; one array, the five fields views of it
    v = np.array(pose + (float(cog[1]), float(cog[0]), -float(cog[2]), float(vel[1]), float(vel[0]), -float(vel[2]),
                         float(rates[0]), -float(rates[1]), -float(rates[2])))
    return GroundTruth(time_usec * 1e-6, v[0:3], v[3:7], v[7:10], v[10:13], v[13:16])


def _floats(values) -> list[float]:
    """A sequence as a list of Python floats (an ndarray's tolist(), one call, when it is float64)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float64 and values.ndim == 1:
        return values.tolist()
    return [float(v) for v in values]


def _ints(values) -> list[int]:
    """A sequence as a list of Python ints (int() truncates floats; an int64 ndarray's tolist(), one call)."""
    if isinstance(values, np.ndarray) and values.dtype == np.int64 and values.ndim == 1:
        return values.tolist()
    return [int(v) for v in values]
