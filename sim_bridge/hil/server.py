"""`dragon sim --hil`: the simulated robot presented through its real interfaces, free-running at real time.

Every period: the actuator command is what the devices hold (the emulated board's ESC duties and armed state,
the emulated servos' goal positions and torque enable), the simulator steps with it, and the frame goes out as the
devices report it (servo control tables updated, HIGHRES_IMU / BATTERY_STATUS on the board's pty, the mocap relay's
UDP datagram). The flight stack's side is `dragon fly --hal hardware` on the printed device paths.

Device faults at scheduled times (`--hil-fault T:KIND[:ARG]`): servo_silent:K, servo_corrupt:K (K: servo index in
servo order), board_silent, mocap_stop. Scene events (faults of the world: a rotor, the battery, the mocap) as the
`--event` list and live on the UDP control port (sim_bridge/control_port.py), read once per period before the step.
"""
from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from sim_bridge.control_port import UdpControlPort
from sim_bridge.hil.board import EmulatedBoard
from sim_bridge.hil.dynamixel import COUNTS_PER_REV_X, VELOCITY_UNIT_RPM_X, EmulatedBus
from sim_bridge.hil.mocap_relay import MocapRelay
from sim_bridge.hil.stall_watch import StallWatch
from sim_bridge.link_types import ActuatorCommand

HW_ERROR_OVERLOAD = 0x20       # X-series Hardware Error Status bit 5: overload
FAULT_KINDS = ("servo_silent", "servo_corrupt", "board_silent", "mocap_stop")


def parse_fault(text: str) -> tuple[float, str, int]:
    """'T:KIND[:ARG]' -> (t, kind, arg); ValueError saying the accepted forms."""
    parts = str(text).split(":")
    try:
        t = float(parts[0])
        kind = parts[1]
        arg = int(parts[2]) if len(parts) > 2 else -1
    except (IndexError, ValueError):
        raise ValueError(f"--hil-fault {text!r}: expected T:KIND[:ARG], KIND one of {', '.join(FAULT_KINDS)}") \
            from None
    if kind not in FAULT_KINDS or not math.isfinite(t) or t < 0 or (kind.startswith("servo") and arg < 0):
        raise ValueError(f"--hil-fault {text!r}: KIND one of {', '.join(FAULT_KINDS)} (servo faults need the "
                         f"servo index), T >= 0")
    return t, kind, arg


def set_niceness(nice: int) -> str:
    """Every thread of this process at niceness `nice` ('' or why not). Linux niceness is per thread: the ones
    started later inherit the caller's, the ones already running are set one by one.

    Why the HIL simulator wants it (stall watchdog, HIL transform at load 8): the whole simulator process went
    unscheduled for 0.1-0.8 s at a time, every thread's CPU time ~1 ms over the stall and the watchdog as late as
    the loop, so the flight stack's FS_IMU_TMO tripped although no device had failed. Real devices run on their
    own hardware; the flight stack under test keeps its own priority, so its stalls still count."""
    tids = [int(t) for t in os.listdir("/proc/self/task")] if os.path.isdir("/proc/self/task") else [0]
    try:
        for tid in tids:
            try:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            except ProcessLookupError:      # a thread that ended meanwhile
                pass
    except OSError as e:
        return str(e)
    return ""


class HilServer:
    def __init__(self, sim, mocap_url: str, servo_baud: int = 1_000_000, board_baud: int = 921600,
                 servo_ids=None, return_delay_s: float = 0.0, duration: float | None = None, speed: float = 1.0,
                 faults=(), log=None, nice: int | None = None, control_port: int | None = None):
        self.sim, self.duration, self.speed = sim, duration, float(speed)
        self.log = log or (lambda text: None)
        n = sim.n_servos
        self.ids = list(servo_ids) if servo_ids is not None else list(range(1, n + 1))
        if len(self.ids) != n:
            raise ValueError(f"servo ids {self.ids}: the simulated robot has {n} servos")
        self.bus = EmulatedBus(self.ids, servo_baud, return_delay_s)
        self.board = EmulatedBoard(sim.n_fans, board_baud)
        self.relay = MocapRelay(mocap_url)
        scale = np.asarray(sim.scales.scale, dtype=float)
        # the X-series velocity unit (0.229 rev/min at the horn) in rad/s at the joint, through the pulley
        self.velocity_unit = VELOCITY_UNIT_RPM_X * 2 * math.pi / 60 * scale / (2 * math.pi / COUNTS_PER_REV_X)
        self.faults = sorted(faults)
        self.nice = nice
        self.nice_in_effect: int | None = None
        self.watch = StallWatch()
        # where a stall is spent: the frame's own work (step + publish), or the wake-up after the sleep to the
        # frame's due time (the process not scheduled, or the GIL held by an emulator thread)
        self.stats = {"frames": 0, "late_frames": 0, "max_late_s": 0.0, "rejected_commands": 0,
                      "max_frame_work_s": 0.0, "max_wake_late_s": 0.0}
        first = sim.last_frame.servo
        with self.bus.lock:
            for k, sid in enumerate(self.ids):
                s = self.bus.servos[sid]
                s.table[64] = 1                      # powered and holding, as after the robot's boot
                s.write(116, int(first.position[k]).to_bytes(4, "little", signed=True))
                s.writes = 0
        self._publish(sim.last_frame)
        self.control = None
        if control_port:
            try:
                self.control = UdpControlPort(sim, control_port, self.log)
            except OSError as e:
                self.log(f"UDP control port {control_port} unavailable ({e.strerror}); no live events")

    def device_text(self) -> str:
        control = f", control port {self.control.port}" if self.control is not None else ""
        return (f"HIL servo bus {self.bus.path} ({self.bus.baud} baud, ids {self.ids[0]}..{self.ids[-1]}), "
                f"board {self.board.path} ({self.board.baud} baud), mocap {self.relay.url}{control}")

    def _command(self) -> ActuatorCommand:
        duty, armed = self.board.outputs()
        with self.bus.lock:
            servos = [self.bus.servos[sid] for sid in self.ids]
            goals = [s.goal_position() for s in servos]
            mask = 0
            for k, s in enumerate(servos):
                if s.torque_enabled():
                    mask |= 1 << k
        target = np.clip(np.array(goals, dtype=np.int64), -32768, 32767)
        sim = self.sim
        return ActuatorCommand(sim.frame_seq, sim.last_frame.time_usec, armed, np.array(duty, dtype=float), target,
                               mask)

    def _publish(self, frame) -> None:
        sv = frame.servo
        vel = np.rint(np.asarray(sv.velocity, dtype=float) / self.velocity_unit).astype(np.int64)
        with self.bus.lock:
            for k, sid in enumerate(self.ids):
                hw = HW_ERROR_OVERLOAD if int(sv.error[k]) == 2 else 0
                self.bus.servos[sid].set_present(int(sv.position[k]), int(vel[k]), int(sv.load[k]), hw)
        self.board.publish(frame)
        self.relay.publish(frame)

    def _apply_faults(self, t: float) -> None:
        while self.faults and self.faults[0][0] <= t + 1e-9:
            _, kind, arg = self.faults.pop(0)
            if kind in ("servo_silent", "servo_corrupt"):
                sid = self.ids[arg]
                setattr(self.bus.servos[sid], "silent" if kind == "servo_silent" else "corrupt", True)
            elif kind == "board_silent":
                self.board.silent = True
            elif kind == "mocap_stop":
                self.relay.stopped = True
            self.log(f"HIL fault at t={t:.2f} s: {kind}{'' if arg < 0 else f' {arg}'}")

    def _raise_priority(self) -> None:
        """The emulated devices at niceness `nice` (see `set_niceness`; None: unchanged, as in-process tests want)."""
        if self.nice is not None:
            error = set_niceness(int(self.nice))
            if error:
                self.log(f"niceness {self.nice} not permitted ({error}): the devices run at the inherited one and "
                         f"can be descheduled by the machine's load")
        self.nice_in_effect = os.getpriority(os.PRIO_PROCESS, 0)

    def serve(self) -> dict:
        sim = self.sim
        sys.setswitchinterval(5e-4)   # the emulator threads answer within a servo slot (default interval: 5 ms)
        self._raise_priority()        # before the threads start: Linux niceness is per thread, inherited
        self.bus.start()
        self.board.start()
        self.watch.start()
        wall0 = time.perf_counter()
        t0 = sim.time
        reason = "duration"
        try:
            while self.duration is None or sim.time < self.duration - 1e-9:
                t_work = time.perf_counter()
                if self.control is not None:
                    self.control.poll()
                self._apply_faults(sim.time)
                cmd = self._command()
                try:
                    frame = sim.step(cmd)
                except ValueError as e:
                    self.stats["rejected_commands"] += 1
                    self.log(f"actuator state rejected: {e}")
                    frame = sim.step(None)
                self._publish(frame)
                self.watch.beat()
                self.stats["frames"] += 1
                now = time.perf_counter()
                self.stats["max_frame_work_s"] = max(self.stats["max_frame_work_s"], now - t_work)
                due = wall0 + (frame.time_s - t0) / self.speed
                late = now - due
                if late >= 0:
                    self.stats["late_frames"] += 1
                    self.stats["max_late_s"] = max(self.stats["max_late_s"], late)
                slept = False
                while (ahead := due - time.perf_counter()) > 0:
                    time.sleep(ahead)
                    slept = True
                if slept:
                    self.stats["max_wake_late_s"] = max(self.stats["max_wake_late_s"], time.perf_counter() - due)
        except KeyboardInterrupt:
            reason = "interrupted"
        finally:
            self.close()
        wall = time.perf_counter() - wall0
        return {"frames": self.stats["frames"], "sim_time_s": round(sim.time, 6), "wall_time_s": round(wall, 3),
                "realtime_factor": round((sim.time - t0) / wall, 3) if wall > 0 else None,
                "late_frames": self.stats["late_frames"], "max_late_s": round(self.stats["max_late_s"], 4),
                "max_frame_work_s": round(self.stats["max_frame_work_s"], 4),
                "max_wake_late_s": round(self.stats["max_wake_late_s"], 4),
                "rejected_commands": self.stats["rejected_commands"], "stall_watch": self.watch.summary(),
                "nice": self.nice_in_effect,
                "reason": reason, "hil": {"servo_bus": dict(self.bus.stats), "board": dict(self.board.stats),
                                          "mocap": dict(self.relay.stats)}}

    def close(self) -> None:
        if self.control is not None:
            self.control.close()
        self.watch.stop()
        self.bus.close()
        self.board.close()
        self.relay.close()
