"""`dragon campaign run` end to end on a Dask cluster started here and joined through --address: two short hover
flights, one worker killed mid-flight (its run is retried, nothing else is lost), then a resume after one record is
removed (only that run flies again, and the table comes out byte for byte the same: lockstep is deterministic)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

pytestmark = pytest.mark.sitl

ROOT = Path(__file__).resolve().parents[1]
DRAGON = str(Path(sys.executable).with_name("dragon"))
SPEC = """
name: join-test
scenarios: [hover]
methods: [proposed]
seeds: [0, 1]
duration: 3
profile: realistic
timeout_s: 400
"""


def _campaign(spec, out, address):
    return subprocess.Popen([DRAGON, "campaign", "run", str(spec), "--out", str(out),
                             "--address", address, "--json"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "DRAGON_PROGRESS": "0"})


def _flying(pid):
    """True once the worker `pid` has a dragon sitl child whose flight stack is up."""
    try:
        kids = psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return False
    return any("fly" in k.cmdline() and "--hal" in k.cmdline() for k in kids if k.is_running())


def test_join_kill_a_worker_and_resume(tmp_path):
    from distributed import Client, LocalCluster
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        pids = client.run(os.getpid)
        proc = _campaign(spec, out, cluster.scheduler_address)
        try:
            deadline = time.monotonic() + 400
            victim = None
            while victim is None and time.monotonic() < deadline and proc.poll() is None:
                victim = next((p for p in pids.values() if _flying(p)), None)
                time.sleep(0.5)
            assert victim is not None, "no flight started"
            # mid-flight: the flight stack is up (so the run has its whole flight, ~1.7 s of wall time, still to
            # go); 3 s after it was seen could already be past the run's end, and then no run was retried
            time.sleep(1.0)
            os.kill(victim, signal.SIGKILL)
            stdout, stderr = proc.communicate(timeout=600)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0, stderr[-3000:]
        summary = json.loads(stdout)
        assert (summary["runs"], summary["completed"], summary["failed"]) == (2, 2, 0)
        assert summary["engine"]["flown_now"] == 2 and summary["engine"]["workers"] >= 1
        assert Path(summary["table"]).is_file()
        group = summary["groups"]["hover proposed"]
        assert group["success_rate"] is not None and group["rms_pos_err_m_p95"] > 0
        timing = (out / "timing.csv").read_text().splitlines()
        attempts = sorted(int(line.split(",")[2]) for line in timing[1:])
        assert attempts == [1, 2], timing                  # the killed worker's run, and only it, ran twice
        assert not psutil.pid_exists(victim) or psutil.Process(victim).status() == psutil.STATUS_ZOMBIE

        # resume: one record removed; only that run flies again and the table is the same
        table = (out / "table.csv").read_bytes()
        removed = sorted((out / "runs").iterdir())[0]
        (removed / "record.json").unlink()
        proc = _campaign(spec, out, cluster.scheduler_address)
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr[-3000:]
        again = json.loads(stdout)
        assert (again["engine"]["flown_now"], again["engine"]["skipped_done"]) == (1, 1)
        assert (out / "table.csv").read_bytes() == table
        assert (removed / "record.json").is_file()


def test_an_unreachable_address_is_a_clear_error(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    r = subprocess.run([DRAGON, "campaign", "run", str(spec), "--out", str(tmp_path / "o"),
                        "--address", "tcp://127.0.0.1:9"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "engine" in r.stderr
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o" / "runs").iterdir())
