"""Shared support for the ground-tool tests (no tests here): the in-test vehicle harness serviced from a thread,
a UDP relay that can drop chosen packets (for retries and re-requests), a silent peer, the CLI run in-process,
and the lockstep SITL vehicle (`dragon sim --lockstep` + `dragon fly`) as a context manager.

Every wait is bounded; every child process is killed (by its pid) in `finally`.
"""
from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from io import StringIO
from pathlib import Path

from flightstack.link.dialect import mavlink as dialect, parse_datagram
from tools.cli import main

from .test_link_support import ServicedVehicle

REPO = Path(__file__).resolve().parents[1]


def run_cli(*argv: str) -> tuple[int, str, str]:
    """`dragon ARGV...` in this process: (exit status, stdout, stderr)."""
    out, err = StringIO(), StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def run_json(*argv: str):
    rc, out, err = run_cli(*argv)
    try:
        return rc, json.loads(out), err
    except json.JSONDecodeError:
        raise AssertionError(f"not JSON (rc {rc}): {out!r}\nstderr: {err}") from None


@contextmanager
def serviced_vehicle(**kw):
    vehicle = ServicedVehicle(rate_hz=kw.pop("rate_hz", 100.0), **kw).start()
    try:
        yield vehicle
    finally:
        vehicle.close()
    assert vehicle.error is None, vehicle.error


def link_of(vehicle) -> str:
    return f"udpout:127.0.0.1:{vehicle.port}"


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Relay:
    """UDP relay between a ground station (which sends to `port`) and a vehicle listening on `vehicle_port`.
    `drop(direction, msg)` -> True drops the datagram; direction is 'up' (to the vehicle) or 'down'."""

    def __init__(self, vehicle_port: int, drop=None) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.client = None
        self.drop = drop or (lambda direction, msg: False)
        self.dropped: list[tuple[str, str]] = []
        self.passed: list[tuple[str, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.front.getsockname()[1]

    def _judge(self, direction: str, data: bytes) -> bool:
        msgs = parse_datagram(data)
        for m in msgs:
            if self.drop(direction, m):
                self.dropped.append((direction, m.get_type()))
                return False
        self.passed += [(direction, m.get_type()) for m in msgs]
        return True

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.front:
                    self.client = addr
                    if self._judge("up", data):
                        self.back.sendto(data, self.vehicle)
                elif self.client is not None and self._judge("down", data):
                    self.front.sendto(data, self.client)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.front.close()
        self.back.close()


class HeartbeatOnlyPeer:
    """Something that looks like a vehicle (heartbeats to whoever talks to it) but never answers a command."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.enc = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        self.commands: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hb-peer", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def _run(self) -> None:
        peer = None
        next_hb = 0.0
        while not self._stop.is_set():
            if select.select([self.sock], [], [], 0.02)[0]:
                data, peer = self.sock.recvfrom(65535)
                self.commands += [m for m in parse_datagram(data) if m.get_type().startswith("COMMAND")]
            if peer is not None and time.monotonic() >= next_hb:
                next_hb = time.monotonic() + 0.2
                hb = dialect.MAVLink_heartbeat_message(43, 0, 1, 0, 3, 3)
                self.sock.sendto(hb.pack(self.enc), peer)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


# ------------------------------------------------------------------------------------------- SITL vehicle
def _child_env() -> dict:
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / "build" / "numba-cache"))
    return env


class SitlVehicle:
    """`dragon sim --lockstep` + `dragon fly --gcs udpin:127.0.0.1:PORT` on free ports; `link` is the ground
    side. Logs (and the vehicle's tlog) go to `workdir`."""

    def __init__(self, workdir: Path, extra_fly: list[str] | None = None, startup_timeout: float = 120.0) -> None:
        self.workdir = Path(workdir)
        self.procs: list[subprocess.Popen] = []
        self.gcs_port = free_udp_port()
        self.link = f"udpout:127.0.0.1:{self.gcs_port}"
        self.tlog = self.workdir / "vehicle.tlog"
        self.sim_log = self.workdir / "sim.log"
        self.fly_log = self.workdir / "fly.log"
        try:
            self._start(extra_fly or [], startup_timeout)
        except BaseException:
            self.close()
            raise

    def _spawn(self, argv: list[str], log: Path) -> subprocess.Popen:
        with open(log, "wb") as f:
            p = subprocess.Popen([sys.executable, "-m", "tools.cli", *argv], stdout=f, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env=_child_env(), cwd=str(REPO))
        self.procs.append(p)
        return p

    def _wait_text(self, log: Path, needle: str, proc: subprocess.Popen, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            text = log.read_text(errors="replace") if log.exists() else ""
            if needle in text:
                return text
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{log.name} never said {needle!r}:\n{log.read_text(errors='replace')[-3000:]}")

    def _start(self, extra_fly: list[str], timeout: float) -> None:
        sim = self._spawn(["sim", "--scene", "empty", "--lockstep", "--port", "0", "--control-port", "0",
                           "--timeout", "30", "--duration", "3600", "--profile", "ideal"], self.sim_log)
        text = self._wait_text(self.sim_log, "listening on 127.0.0.1:", sim, 60.0)
        port = int(text.split("listening on 127.0.0.1:", 1)[1].split()[0])
        fly = self._spawn(["fly", "--hal", "sitl", "--sim-port", str(port), "--gcs",
                           f"udpin:127.0.0.1:{self.gcs_port}", "--log", str(self.tlog), *extra_fly], self.fly_log)
        self._wait_text(self.fly_log, "flight stack up", fly, timeout)

    def alive(self) -> bool:
        return all(p.poll() is None for p in self.procs)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-2000:]}" for p in (self.sim_log, self.fly_log)
                         if p.exists())

    def close(self) -> None:
        for p in reversed(self.procs):       # the flight stack first: it flushes its tlog on SIGTERM
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(10)
        self.procs = [p for p in self.procs if p.poll() is None]


def sitl_workdir(prefix: str) -> Path:
    return Path(tempfile.mkdtemp(prefix=prefix))
