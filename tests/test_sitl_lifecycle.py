"""Process lifecycle of `dragon sitl`: SIGTERM, SIGINT and SIGKILL of the runner, in lockstep and in real time,
leave no process (bridge, flight stack) and no temporary folder behind within 2 s; SIGTERM and SIGINT still print a
partial report and exit 128 + the signal number. The runner is a real `dragon sitl` process; its children are
found through /proc (their parent pid), its temporary folder through TMPDIR."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
STARTUP_S = 240.0        # both children started and the flight stack connected (kernel cache load under load)
GONE_S = 2.0             # the done-when bound


def children_of(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid:
            out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"      # a zombie has ended (only its exit status is left)


def wait_for(predicate, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


@pytest.mark.parametrize("realtime", [False, True], ids=["lockstep", "realtime"])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=lambda s: s.name)
def test_a_signal_to_dragon_sitl_leaves_no_process_and_no_temporary_folder(tmp_path, sig, realtime):
    env = dict(os.environ, TMPDIR=str(tmp_path), MAVLINK20="1")
    argv = [sys.executable, "-m", "tools.cli", "sitl", "--scenario", "hover", "--duration", "60", "--quiet"]
    argv += ["--realtime"] if realtime else []
    runner = subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              start_new_session=True)
    kids: list[int] = []
    try:
        def flying() -> bool:
            kids[:] = children_of(runner.pid)
            logs = list(tmp_path.glob("dragon-sitl-*/fly.log"))
            return len(kids) == 2 and bool(logs) and "connected (" in logs[0].read_text(errors="replace")
        assert wait_for(flying, STARTUP_S, 0.2), "the SITL processes did not come up"
        time.sleep(1.0)                                      # in flight (arming / takeoff)
        os.kill(runner.pid, sig)
        t0 = time.monotonic()
        assert wait_for(lambda: not any(alive(p) for p in kids) and not list(tmp_path.glob("dragon-sitl-*")),
                        GONE_S + 1.0), ([p for p in kids if alive(p)], list(tmp_path.iterdir()))
        took = time.monotonic() - t0
        out, err = runner.communicate(timeout=10)
        assert took <= GONE_S, f"children and folder gone only after {took:.2f} s"
        if sig == signal.SIGKILL:
            assert runner.returncode == -signal.SIGKILL
        else:
            assert runner.returncode == 128 + sig, err.decode(errors="replace")[-2000:]
            report = json.loads(out)
            assert report["interrupted"] == sig.name and report["error"] == f"interrupted by {sig.name}"
            assert report["passed"] is False and "logs" not in report
    finally:
        if runner.poll() is None:
            runner.kill()
            runner.wait(10)
        for p in kids:
            if alive(p):
                os.kill(p, signal.SIGKILL)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=lambda s: s.name)
def test_dragon_sim_prints_its_summary_when_signalled(sig):
    argv = [sys.executable, "-m", "tools.cli", "sim", "--port", "0", "--control-port", "0", "--duration", "600",
            "--json"]
    sim = subprocess.Popen(argv, cwd=REPO, env=dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1"),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        line = sim.stderr.readline().decode()               # "dragon sim: listening on ..." once it serves
        assert "listening on" in line, line
        time.sleep(0.5)
        sim.send_signal(sig)
        out, err = sim.communicate(timeout=GONE_S + 3)
        summary = json.loads(out)
        assert summary["reason"] == f"interrupted by {sig.name}" and summary["frames"] > 0
        assert sim.returncode == 128 + sig
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait(10)
