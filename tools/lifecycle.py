"""Process lifecycle of the `dragon` commands that start processes (`dragon sitl`, `dragon bench`).

- Children run in a process group of their own (so a terminal's Ctrl-C reaches only the parent, which ends them
  in order, and the parent can signal a child's whole group), with a parent-death signal (Linux
  prctl(PR_SET_PDEATHSIG) through ctypes): even when the parent is killed with SIGKILL, the kernel sends the child
  SIGTERM, so no flying orphan is left.
- A child told its parent's temporary folder (DRAGON_PARENT_TMPDIR) removes it when it finds at exit that the parent
  is gone: a parent killed with SIGKILL cannot clean up after itself.
- SIGTERM and SIGHUP become `Terminated` (a KeyboardInterrupt, as SIGINT is) in the parent, so the same `finally`
  and `except KeyboardInterrupt` paths end the children, write what there is and leave; `exit_status` is then the
  shell's 128 + signal number.
"""
from __future__ import annotations

import atexit
import ctypes
import os
import shutil
import signal
import sys

PR_SET_PDEATHSIG = 1
ENV_PARENT_PID = "DRAGON_PARENT_PID"
ENV_PARENT_TMPDIR = "DRAGON_PARENT_TMPDIR"


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP received (SIGINT stays a plain KeyboardInterrupt)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def signal_name(exc: BaseException) -> str:
    return signal.Signals(getattr(exc, "signum", signal.SIGINT)).name


def exit_status(exc: BaseException) -> int:
    """128 + the signal's number, as a shell reports a process ended by it (130 for Ctrl-C)."""
    return 128 + int(getattr(exc, "signum", signal.SIGINT))


received: int | None = None      # the last termination signal raised as Terminated


def _raise_terminated(signum, frame):
    global received
    received = signum
    raise Terminated(signum)


def raise_on_termination() -> None:
    """SIGTERM and SIGHUP raise Terminated in the main thread from now on."""
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _raise_terminated)


def ignore_termination() -> None:
    """Ignore SIGINT, SIGTERM and SIGHUP from now on (while cleaning up after the first one)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send `sig` to this process when its parent dies (Linux; False elsewhere)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def child_preexec(parent_pid: int):
    """A Popen preexec_fn: parent-death signal, then exit at once if the parent already died (the race between
    fork and prctl). Use with process_group=0."""
    def setup() -> None:
        set_parent_death_signal(signal.SIGTERM)
        if os.getppid() != parent_pid:
            os._exit(1)
    return setup


def child_env(env: dict, tmpdir=None) -> dict:
    """`env` plus what a child needs to clean up after a parent that died (its pid and temporary folder)."""
    env = dict(env)
    env[ENV_PARENT_PID] = str(os.getpid())
    if tmpdir is not None:
        env[ENV_PARENT_TMPDIR] = str(tmpdir)
    else:
        env.pop(ENV_PARENT_TMPDIR, None)
    return env


def adopt_parent_tmpdir() -> None:
    """In a child started with child_env(): SIGTERM / SIGHUP end it through Python (so `finally` and atexit run)
    until the command installs its own handlers, and, given the parent's temporary folder, remove that folder at
    exit if the parent is gone (it was killed and could not). Called by the `dragon` entry point; does nothing
    in a process that no `dragon` command started."""
    tmpdir, parent = os.environ.get(ENV_PARENT_TMPDIR), os.environ.get(ENV_PARENT_PID)
    if not parent or not parent.isdigit():
        return
    raise_on_termination()
    if not tmpdir:
        return

    def cleanup() -> None:
        if os.getppid() != int(parent):
            shutil.rmtree(tmpdir, ignore_errors=True)
    atexit.register(cleanup)


def terminate_group(proc, timeout_s: float) -> None:
    """SIGTERM to the child's process group, SIGKILL after `timeout_s`; waits for the child either way."""
    import subprocess
    if proc.poll() is None:
        signal_group(proc, signal.SIGTERM)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        signal_group(proc, signal.SIGKILL)
        proc.wait(5)


def signal_group(proc, sig) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
