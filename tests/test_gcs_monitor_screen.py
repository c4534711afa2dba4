"""The live dashboard on a real 80x24 terminal: `dragon gcs monitor` runs in a pseudo-terminal of that size and its
output is replayed on pyte's terminal emulator. From its first frame the header shows the vehicle's mode and arming
(the heartbeat the connection waited for); every panel is on the screen, and no joint name is cut."""
import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import threading
import time

import pyte

from flightstack.link import FlightMode

from .test_gcs_support import link_of, serviced_vehicle

COLS, ROWS = 80, 24
PANELS = ("CoG pose (ENU)", "health", "rotors", "joints (normal)", "allocation / loop", "status texts")


def run_in_terminal(argv, seconds: float):
    """Run `argv` on an 80x24 pty; returns the pyte screens after the first frame and at the end."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", ROWS, COLS, 0, 0))
    env = dict(os.environ, TERM="xterm-256color", COLUMNS=str(COLS), LINES=str(ROWS), MAVLINK20="1")
    proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True)
    os.close(slave)
    screen = pyte.Screen(COLS, ROWS)
    stream = pyte.ByteStream(screen)
    first = None
    deadline = time.monotonic() + seconds + 60
    try:
        while time.monotonic() < deadline:
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                try:
                    data = os.read(master, 65536)
                except OSError:
                    break
                if not data:
                    break
                stream.feed(data)
                if first is None and "CoG pose" in "\n".join(screen.display):
                    first = list(screen.display)
            elif proc.poll() is not None:
                break
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
        os.close(master)
    return first, list(screen.display), proc.returncode


def test_monitor_fits_80x24_and_shows_the_state_from_the_first_frame():
    with serviced_vehicle() as vehicle:
        vehicle.extra = {"rotor_thrust": (18.5, 19.5, 20.5, 21.5), "gimbal_phi": (0.1, 0, 0, 0),
                         "gimbal_theta": (0, 0, 0, 0), "joint_q": (0, 1.5707963, 0, 1.5707963, 0, 1.5707963),
                         "joint_q_target": (0, 1.5707963, 0, 1.5707963, 0, 1.5707963),
                         "joint_torque": (0.1, 0.2, 0.3, 0.4, 0.5, 0.6), "pose_name": "normal", "f_min": 12.25,
                         "loop_rate_hz": 100.0}
        vehicle.handler.armed, vehicle.handler.mode = True, FlightMode.HOVER
        done = threading.Event()

        def texts():   # the monitor's start-up time is unknown: say it every half second
            while not done.wait(0.5):
                vehicle.link.statustext(4, "Transform to 'normal' (3.0 s)")

        threading.Thread(target=texts, daemon=True).start()
        try:
            first, last, rc = run_in_terminal([sys.executable, "-m", "tools.cli", "gcs", "monitor", "--duration",
                                               "3", "--link", link_of(vehicle)], 3.0)
        finally:
            done.set()
    assert rc == 0, "\n".join(last)
    assert first is not None, "\n".join(last)
    top = first[0]                             # the header: one line
    assert "HOVER" in top and "ARMED" in top and "no vehicle" not in top, "\n".join(first)
    screen = "\n".join(last)
    for title in PANELS:
        assert title in screen, f"{title!r} not on the 80x24 screen:\n{screen}"
    for name in ("q1_pitch", "q1_yaw", "q2_pitch", "q2_yaw", "q3_pitch", "q3_yaw"):
        assert name in screen, f"joint {name} cut or missing:\n{screen}"
    assert "21.50" in screen and "Transform to 'normal'" in screen
    # the frames close: every panel's bottom border is on the screen (nothing scrolled off or cut)
    assert sum(line.count("╰") for line in last) == len(PANELS)
