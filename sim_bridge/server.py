"""The bridge's MAVLink server (docs/sitl_protocol.md): TCP, one flight-stack client, the bridge is the clock.

Lockstep: send frame k, wait for DRAGON_ACTUATOR_COMMAND(frame_seq=k), step, send frame k+1, ...
Free-running (`lockstep=False`): step paced to the wall clock with the latest command; clients may come and go.
Scene events arrive as COMMAND_LONG(MAV_CMD_DRAGON_SIM_EVENT) on the TCP link or the UDP control port and are
answered with COMMAND_ACK (DENIED, with a STATUSTEXT saying why, when they cannot be applied).
"""
from __future__ import annotations

import os
import select
import socket
import sys
import time
from dataclasses import dataclass, field

from params.lockstep_spin import LockstepSpin
from params.mavlink import dragon as mavlink
from params.mavlink.wire import StreamDecoder
from sim_bridge.codec import FrameEncoder, command_from_message, command_from_packet, command_packet
from sim_bridge.control_port import answer_command_long
from sim_bridge.simulator import Simulator

# The flight stack answers a frame within ~0.5 ms, but every 0.1 s it first waits ~1 ms for the scenario
# driver's sync; polling through that too measured best (hover_rtf median 12.2 at 10 ms, 8.5 at 3 ms, 8.1 at 1 ms)
LOCKSTEP_SPIN_S = 0.010


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


@dataclass
class ServerStats:
    frames: int = 0
    commands: int = 0
    rejected_commands: int = 0
    stale_commands: int = 0
    late_frames: int = 0  # free-running: frames that could not keep up with the wall clock
    blocked_waits: int = 0  # lockstep: waits for a command that blocked at once (CPUs contended, no poll)
    reason: str = ""
    clients: int = 0
    events: list = field(default_factory=list)


class BridgeServer:
    def __init__(self, sim: Simulator, host: str = "127.0.0.1", port: int = 4560, lockstep: bool = True,
                 control_port: int | None = 4561, duration: float | None = None, timeout: float = 30.0,
                 speed: float = 1.0, log=None, frame_hooks=(), spin: float | None = None, timeline: bool = False):
        if host not in ("127.0.0.1", "localhost"):
            raise ValueError("the bridge listens on loopback only")
        self.sim, self.host, self.port, self.lockstep = sim, host, port, lockstep
        self.control_port, self.duration, self.timeout, self.speed = control_port, duration, timeout, speed
        self.log = log or (lambda msg: print(f"dragon sim: {msg}", file=sys.stderr, flush=True))
        self.frame_hooks = list(frame_hooks)
        self.encoder = FrameEncoder(sim.cfg.sensors.mocap_position_noise, sim.cfg.sensors.mocap_attitude_noise)
        # byte streams -> messages (garbage skipped, resynchronised; the shared fast decoder)
        self.decoder = StreamDecoder()
        self.udp_decoder = StreamDecoder()
        self.stats = ServerStats()
        self.listener = self.udp = self.client = None
        # select(2), not epoll: its timeout has microsecond resolution, epoll's whole milliseconds (rounded up),
        # which made a free-running 400 Hz bridge wake up to 1 ms late; the bridge watches three sockets at most.
        # Called directly on the watched sockets (what each one is: `_kinds`): selectors.SelectSelector doubled
        # the cost of a lockstep poll (5.7 against 2.8 us), and the lockstep spins on it
        self._watched: list = []
        self._kinds: dict = {}
        self._answered = False
        self._warned = 0
        self._wall_first: float | None = None
        # lockstep: poll for the flight stack's command this long before blocking; a vCPU that halts while the
        # bridge waits comes back with cold caches (~40 % more work per frame on this kind of VM). Only with a
        # second CPU for the flight stack: on one CPU the poll would hold the CPU the answer needs.
        self.spin_s = (LOCKSTEP_SPIN_S if _cpus() >= 2 else 0.0) if spin is None else float(spin)
        # ... and only while nobody else wants the CPUs (params/lockstep_spin.py)
        self.spin = LockstepSpin(self.spin_s)
        # lockstep only (`dragon sim --timeline`, tools/bench_lockstep.py): perf_counter_ns when each command was
        # taken (its period's physics starts) and when the frame after it was sent
        self.timeline = {"command_in": [], "frame_out": []} if timeline else None

    # ------------------------------------------------------------------------------------------ sockets
    def bind(self) -> int:
        """Open the listening TCP socket (and the UDP control port); returns the TCP port (useful with 0)."""
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((self.host, self.port))
        self.listener.listen(1)
        self.port = self.listener.getsockname()[1]
        self._watch(self.listener, "accept")
        if self.control_port:
            try:
                self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.udp.bind((self.host, self.control_port))
                self.udp.setblocking(False)
                self._watch(self.udp, "udp")
            except OSError as e:
                self.log(f"UDP control port {self.control_port} unavailable ({e.strerror}); events only via TCP")
                self.udp = None
        return self.port

    def close(self) -> None:
        for s in (self.client, self.listener, self.udp):
            if s is not None:
                self._unwatch(s)
                s.close()
        self.client = self.listener = self.udp = None

    def _accept(self) -> None:
        conn, _ = self.listener.accept()
        if self.client is not None:  # one flight stack at a time
            conn.close()
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # lockstep latency: no Nagle
        self.client = conn
        self.decoder.reset()  # a new stream: nothing of the last client's partial packet
        self._watch(conn, "client")
        self.stats.clients += 1
        self.log("flight stack connected")

    def _drop_client(self) -> None:
        if self.client is not None:
            self._unwatch(self.client)
            self.client.close()
            self.client = None
            self.log("flight stack disconnected")

    def _watch(self, s: socket.socket, kind: str) -> None:
        self._watched.append(s)
        self._kinds[s] = kind

    def _unwatch(self, s: socket.socket) -> None:
        if self._kinds.pop(s, None) is not None:
            self._watched.remove(s)

    def _send(self, data: bytes) -> None:
        if self.client is None:
            return
        try:
            self.client.sendall(data)
        except OSError:
            self._drop_client()

    # ------------------------------------------------------------------------------------------ input
    def _poll(self, timeout: float | None) -> None:
        ready = select.select(self._watched, (), (), timeout if timeout is None or timeout > 0.0 else 0.0)[0]
        for s in ready:
            kind = self._kinds.get(s)
            if kind == "accept":
                self._accept()
            elif kind == "client":
                try:
                    data = self.client.recv(65536)
                except OSError:
                    data = b""
                if not data:
                    self._drop_client()
                    return
                # the lockstep's usual read: exactly one actuator command (nothing left over from the last read)
                fields = None if self.decoder.buf else command_packet(data)
                if fields is not None:
                    self.decoder.stats.packets += 1
                    self._actuator_command(fields[1], fields, command_from_packet)
                else:
                    self._handle(self.decoder.feed(data), None)
            elif kind == "udp":
                try:
                    data, addr = self.udp.recvfrom(65536)
                except OSError:
                    continue
                self._handle(self.udp_decoder.feed(data), addr)

    def _handle(self, msgs, udp_addr) -> None:
        for msg in msgs:
            mtype = msg.get_type()
            if mtype == "DRAGON_ACTUATOR_COMMAND" and udp_addr is None:
                self._actuator_command(msg.frame_seq, msg, command_from_message)
            elif mtype == "COMMAND_LONG":
                self._command_long(msg, udp_addr)

    def _actuator_command(self, frame_seq: int, msg, decode) -> None:
        """An actuator command from the TCP link (`decode(msg, n_fans, n_servos)` validates it)."""
        sim = self.sim
        try:
            cmd = decode(msg, sim.n_fans, sim.n_servos)
        except ValueError as e:
            self.stats.rejected_commands += 1
            self._warn(f"rejected actuator command: {e}")
            if self.lockstep and frame_seq == sim.frame_seq:
                self._answered = True  # answered, badly: hold the previous command
            return
        if self.lockstep and cmd.frame_seq != sim.frame_seq:
            self.stats.stale_commands += 1
            return
        self._command = cmd
        self._answered = True
        self.stats.commands += 1

    def _command_long(self, msg, udp_addr) -> None:
        for reply in answer_command_long(self.sim, msg, self.encoder.replies, self.log):
            self._reply(reply, udp_addr)

    def _reply(self, data: bytes, udp_addr) -> None:
        if udp_addr is not None:
            try:
                self.udp.sendto(data, udp_addr)
            except OSError:
                pass
        else:
            self._send(data)

    def _warn(self, text: str) -> None:
        self._warned += 1
        if self._warned <= 10 or self._warned % 1000 == 0:
            self.log(text)
        self._send(self.encoder.statustext(mavlink.MAV_SEVERITY_WARNING, text))

    # ------------------------------------------------------------------------------------------ loops
    def _emit(self, frame) -> None:
        if self._wall_first is None:
            self._wall_first = time.perf_counter()
        # sent first: the flight stack waits for it; the hooks (a renderer) and the bookkeeping then run while it
        # computes (the simulator's state is the frame's until the next step)
        self._send(self.encoder.encode(frame, self.lockstep))
        self.stats.frames += 1
        if frame.events:
            self.stats.events += [e.as_dict() for e in frame.events]
        for hook in self.frame_hooks:
            hook(frame, self.sim)

    def _done(self) -> bool:
        return self.duration is not None and self.sim.time >= self.duration - 1e-9

    def serve(self) -> dict:
        """Run until the duration is reached, the client leaves (lockstep) or Ctrl-C; returns a summary."""
        if self.listener is None:
            self.bind()
        self._command = None
        self._wall_first = None   # the summary's wall time runs from the first frame (not the wait for a client)
        wall0 = time.perf_counter()
        try:
            # numba's start-up (and a cold cache's compile, 20-60 s) once the port is open, not in frame 1; inside
            # the try: a signal meanwhile still ends with the summary
            self.sim.prepare_kernel()
            self.stats.reason = self._serve_lockstep() if self.lockstep else self._serve_realtime()
        except KeyboardInterrupt:
            self.stats.reason = "interrupted"
        finally:
            self.close()
        wall = time.perf_counter() - (self._wall_first if self._wall_first is not None else wall0)
        s = self.stats
        return {"frames": s.frames, "sim_time_s": round(self.sim.time, 6), "wall_time_s": round(wall, 3),
                "realtime_factor": round(self.sim.time / wall, 3) if wall > 0 else None, "commands": s.commands,
                "rejected_commands": s.rejected_commands, "stale_commands": s.stale_commands,
                "late_frames": s.late_frames, "clients": s.clients, "reason": s.reason, "events": s.events,
                "lockstep": self.lockstep, "port": self.port, "blocked_waits": s.blocked_waits}

    def _serve_lockstep(self) -> str:
        self.log(f"lockstep: waiting for the flight stack on {self.host}:{self.port}")
        while self.client is None:
            self._poll(None)
        self._emit(self.sim.last_frame)
        while not self._done():
            self._answered = False
            now = time.monotonic()
            spin = self.spin.spin_s()
            if spin == 0.0:
                self.stats.blocked_waits += 1
            deadline, spin_end = now + self.timeout, now + spin
            while not self._answered:
                if self.client is None:
                    return "client disconnected"
                now = time.monotonic()
                left = deadline - now
                if left <= 0:
                    self.log(f"no actuator command for frame {self.sim.frame_seq} within {self.timeout} s")
                    return "timeout"
                self._poll(0.0 if now < spin_end else left)
            timeline = self.timeline
            if timeline is not None:
                timeline["command_in"].append(time.perf_counter_ns())
            self._emit(self.sim.step(self._command))
            if timeline is not None:
                timeline["frame_out"].append(time.perf_counter_ns())
            self._command = None
        return "duration"

    def _serve_realtime(self) -> str:
        self.log(f"free-running at {self.speed}x real time on {self.host}:{self.port}")
        wall0 = time.perf_counter()
        self._emit(self.sim.last_frame)
        while not self._done():
            self._poll(0.0)
            frame = self.sim.step(self._command)
            self._command = None  # the simulator holds the last accepted one
            self._emit(frame)
            due = wall0 + frame.time_s / self.speed
            if due <= time.perf_counter():
                self.stats.late_frames += 1
            while (ahead := due - time.perf_counter()) > 0:
                self._poll(ahead)  # sleep in select: commands and clients are serviced meanwhile
        return "duration"

