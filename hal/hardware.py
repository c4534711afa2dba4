"""The hardware backend of the HAL: Dynamixel servo bus, flight-controller board, mocap relay (real devices, or the
emulated ones of `dragon sim --hil`).

Configuration (`HardwareConfig`): ports and rates from a HAL config file (YAML, keys as the fields below), then
the command line (`dragon fly --hal hardware --servo-bus PORT --board PORT --mocap URL`). Servo IDs default to
1..n in the description's servo order (joints, then roll/pitch per gimbal); the scales are the description's.

Threads: the servo bus runs in its own thread (one cycle per actuator write: sync write of the goals, sync read
of the states; see hal/dynamixel_bus.py), so a slow or silent servo never blocks the control loop; the board and
the mocap socket are read without blocking in `next_frame`.

Clock (the loop runs on the monotonic clock, the stamps are the board's): frame and servo times are the newest
IMU stamp (never decreasing), extrapolated on the monotonic clock once the board has been silent for two loop
periods, so they keep advancing then (the IMU failsafe sees the IMU stamp age). The mocap stamps are the relay's; this backend assumes relay and board
share a clock (true in HIL; on the robot the relay's clock must be synchronised to the board's, not done here).
"""
from __future__ import annotations

import math
import select
import sys
import termios
import threading
import time
from dataclasses import dataclass, field, fields

import numpy as np

from params.robot_description import RobotDescription
from params.yaml_load import safe_load as yaml_safe_load

from .dynamixel_bus import DynamixelBus
from .esc import EscDriver
from .fc_board import FlightControllerBoard
from .interface import ActuatorSetpoint, DeviceHealth, HalOpenError, HalTimeout
from .mocap_udp import MocapReceiver
from .servo import ServoDriver
from .types import SensorFrame, ServoStates

MIN_FRAME_INTERVAL_S = 0.002     # with nothing new, a frame (clock only) at most this often
SWITCH_INTERVAL_S = 1e-3         # interpreter switch interval with the bus thread running (default 5 ms)


@dataclass
class HardwareConfig:
    servo_bus: str | None = None          # serial device of the Dynamixel bus
    servo_baud: int = 1_000_000
    servo_ids: list | None = None         # Dynamixel ID per servo (servo order); default 1..n
    servo_latency_ms: float = 1.0         # USB adapter latency timer (the packet timeout is built on it)
    servo_fault_after: int = 3            # missed reads in a row before a servo is "not answering"
    board: str | None = None              # serial device of the flight-controller board
    board_baud: int = 921600              # the lab's spinal link: 921600 baud (jsk_dragon.md 3.2)
    imu_timeout_s: float = 0.1
    mocap: str | None = None              # udpin:HOST:PORT the relay sends to
    mocap_robot_compid: int = 1
    mocap_timeout_s: float = 0.1

    @classmethod
    def from_file(cls, path: str) -> "HardwareConfig":
        """A HAL config file (YAML mapping of the fields); ValueError naming the file and the bad key."""
        import yaml
        try:
            with open(path) as f:
                data = yaml_safe_load(f) or {}
        except OSError as e:
            raise ValueError(f"HAL config {path}: {e.strerror or e}") from None
        except yaml.YAMLError as e:
            raise ValueError(f"HAL config {path}: not YAML ({e})") from None
        if not isinstance(data, dict):
            raise ValueError(f"HAL config {path}: expected a mapping of {', '.join(f.name for f in fields(cls))}")
        known = {f.name for f in fields(cls)}
        bad = sorted(set(data) - known)
        if bad:
            raise ValueError(f"HAL config {path}: unknown keys {bad}; allowed: {sorted(known)}")
        return cls(**data)

    def missing(self) -> list[str]:
        return [name for name, v in (("--servo-bus", self.servo_bus), ("--board", self.board),
                                     ("--mocap", self.mocap)) if not v]


@dataclass
class HardwareStats:
    frames: int = 0
    commands_sent: int = 0
    imu: int = 0
    mocap: int = 0
    servo_cycles: int = 0
    servo_timeouts: int = 0
    servo_corrupt: int = 0
    servo_bytes: int = 0
    board_rejected: int = 0
    mocap_rejected: int = 0
    rejected: int = 0
    servo_round_trip_us: list = field(default_factory=list)


class HardwareHal:
    """hal.interface.Hal over real buses. `open()` opens every device (HalOpenError naming the first that fails,
    the others closed again) and starts the servo bus thread."""

    lockstep = False

    def __init__(self, desc: RobotDescription, cfg: HardwareConfig, period: float = 0.01):
        self.desc, self.cfg, self.period = desc, cfg, float(period)
        self.servo = ServoDriver(desc)
        self.esc = EscDriver(desc)
        ids = cfg.servo_ids if cfg.servo_ids is not None else list(range(1, self.servo.n_servo + 1))
        if len(ids) != self.servo.n_servo:
            raise ValueError(f"servo_ids {ids}: the robot has {self.servo.n_servo} servos")
        self.bus = DynamixelBus(cfg.servo_bus, ids, self.servo.count_scale, cfg.servo_baud, cfg.servo_latency_ms,
                                cfg.servo_fault_after)
        self.board = FlightControllerBoard(cfg.board, desc, cfg.board_baud, cfg.imu_timeout_s)
        self.mocap = MocapReceiver(cfg.mocap, robot_compid=cfg.mocap_robot_compid, timeout=cfg.mocap_timeout_s)
        self.stats = HardwareStats()
        self.esc_duty = np.zeros(self.esc.n_fans)
        self._lock = threading.Lock()
        self._goal = None                 # (counts, torque mask) waiting for the bus thread
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._servos: ServoStates | None = None
        self._seq = 0
        self._last_frame_mono = -math.inf
        self._t0_mono = time.monotonic()
        self._clock_t = -math.inf
        self._clock_lock = threading.Lock()    # the bus thread stamps the servo states with the same clock
        self._opened: list = []

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        for dev in (self.bus, self.board, self.mocap):
            try:
                dev.open()
            except HalOpenError:
                self.close()
                raise
            self._opened.append(dev)
        self._t0_mono = time.monotonic()
        # the bus thread gets the interpreter within a millisecond while the loop computes a tick (between ticks
        # the loop sleeps: LOOP_SPIN_US, see tools/cmd_hil.py); shorter intervals slowed the tick itself 7x
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._thread = threading.Thread(target=self._bus_loop, name="servo-bus", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None
        for dev in self._opened:
            dev.close()
        self._opened = []

    # ------------------------------------------------------------------------------------------ clock
    def clock(self, mono: float | None = None) -> float:
        """The sensor clock (s), never decreasing: the newest IMU stamp while the board streams; once no sample
        came for two loop periods, that stamp plus the monotonic time since it arrived (so the clock goes on
        when the board is silent and the IMU failsafe sees the age). Before any IMU sample: monotonic since open."""
        mono = time.monotonic() if mono is None else mono
        b = self.board
        if math.isfinite(b.last_imu_mono):
            gap = mono - b.last_imu_mono
            t = b.last_imu_t + (gap if gap > 2.0 * self.period else 0.0)
        else:
            t = mono - self._t0_mono
        with self._clock_lock:
            t = self._clock_t = max(t, self._clock_t)
        return t

    # ------------------------------------------------------------------------------------------ servo bus
    def _bus_loop(self) -> None:
        bus, sv = self.bus, self.servo
        while not self._stop.is_set():
            self._wake.wait(self.period)      # a cycle per write; without writes, states at the loop period
            self._wake.clear()
            with self._lock:
                goal, self._goal = self._goal, None
            counts, mask = goal if goal is not None else (None, None)
            try:
                bus.cycle(counts, mask)
            except (OSError, ValueError, termios.error):   # a vanished port: a failed cycle, the loop goes on
                bus.stats.tx_errors += 1
                bus.missed += 1
                time.sleep(self.period)
                continue
            t = self.clock()
            angle = (bus.position - sv.count_zero) * sv.count_scale
            torque = bus.current * sv.torque_scale
            states = ServoStates(t, angle, bus.velocity(), torque.astype(float), bus.error_flags())
            with self._lock:
                self._servos = states

    # ------------------------------------------------------------------------------------------ HAL
    def next_frame(self, timeout: float = 1.0) -> SensorFrame:
        deadline = time.monotonic() + timeout
        fds = [self.board.fileno(), self.mocap.fileno()]
        while True:
            got = self.board.poll() + self.mocap.poll()
            now = time.monotonic()
            if got or now - self._last_frame_mono >= max(self.period, MIN_FRAME_INTERVAL_S):
                return self._frame(now)
            left = deadline - now
            if left <= 0:
                raise HalTimeout("no new sensor data within the timeout")
            select.select(fds, [], [], min(left, self.period))

    def _frame(self, now: float) -> SensorFrame:
        imu, mocap = self.board.take_imu(), self.mocap.take()
        with self._lock:
            servos = self._servos
        s = self.stats
        s.frames += 1
        s.imu += len(imu)
        s.mocap += len(mocap)
        self._seq += 1
        self._last_frame_mono = now
        frame = SensorFrame(self.clock(now), self._seq, self.period, False, imu, mocap, servos,
                            self.board.battery, dict(self.mocap.objects), self.mocap.ground_truth)
        self.mocap.ground_truth = None
        return frame

    def write(self, sp: ActuatorSetpoint) -> None:
        battery = self.board.battery
        duty = self.esc.duty_from_thrust(sp.thrust, battery.voltage if battery is not None else None, sp.armed,
                                         sp.on_ground)
        counts = self.servo.counts_from_angles(sp.joints, sp.gimbal_roll, sp.gimbal_pitch)
        mask = self.servo.torque_enable_mask(sp.torque_joints, sp.torque_gimbals)
        self.board.send_outputs(duty, sp.armed, int(round(self.clock() * 1e6)))
        with self._lock:
            self._goal = (counts, mask)
        self._wake.set()
        self.esc_duty = duty
        self.stats.commands_sent += 1

    def use_lockstep(self, spin_s: float) -> None:
        """Real buses have no lockstep (their frames say lockstep=False); nothing to tune."""

    def split_servo_angles(self, values):
        return self.servo.split_angles(values)

    def health(self) -> dict[str, DeviceHealth]:
        now = time.monotonic()
        bs = self.bus.stats
        s = self.stats
        s.servo_cycles, s.servo_timeouts, s.servo_corrupt = bs.cycles, bs.timeouts, bs.corrupt
        s.servo_bytes = bs.bytes_tx + bs.bytes_rx
        s.board_rejected = self.board.stats.rejected + self.board.stats.bad_packets
        s.mocap_rejected = self.mocap.stats.rejected + self.mocap.stats.bad_packets
        s.rejected = s.board_rejected + s.mocap_rejected
        bus_faults = self.bus.faults()
        out = {
            "servo bus": DeviceHealth("servo bus", not bus_faults, "; ".join(bus_faults), bs.corrupt + bs.tx_errors,
                                      bs.timeouts, counters={"cycles": bs.cycles, "bytes": s.servo_bytes}),
            "board": DeviceHealth("board", not self.board.fault(now), self.board.fault(now),
                                  s.board_rejected, 0, now - self.board.last_imu_mono,
                                  counters={"imu": self.board.stats.imu, "heartbeats": self.board.stats.heartbeats}),
            "mocap": DeviceHealth("mocap", not self.mocap.fault(now), self.mocap.fault(now), s.mocap_rejected, 0,
                                  now - self.mocap.last_pose_mono, counters={"poses": self.mocap.stats.poses}),
        }
        return out

    def figures(self) -> dict:
        """For the run summary: the servo bus's round trip p50/p99 (us, sync read instruction to last status),
        bytes per cycle, timeouts and corrupted packets at the configured baud rate."""
        bs = self.bus.stats
        rt = np.asarray(bs.round_trip_us) if bs.round_trip_us else np.zeros(1)
        return {"baud": self.cfg.servo_baud, "cycles": bs.cycles,
                "round_trip_us_p50": round(float(np.percentile(rt, 50)), 1),
                "round_trip_us_p99": round(float(np.percentile(rt, 99)), 1),
                "bytes_per_cycle": round((bs.bytes_tx + bs.bytes_rx) / max(1, bs.cycles), 1),
                "board": {k: v for k, v in vars(self.board.stats).items() if isinstance(v, int)},
                "mocap": {k: v for k, v in vars(self.mocap.stats).items() if isinstance(v, int)},
                "timeouts": bs.timeouts, "corrupt": bs.corrupt, "tx_errors": bs.tx_errors}
