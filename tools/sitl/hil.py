"""`dragon sitl --hal hardware`: the scenario flown through the hardware HAL against `dragon sim --hil` (emulated
Dynamixel bus and flight-controller board on ptys, the mocap relay on UDP), real time. The runner starts the two
processes with these argument lists and reads the device paths from the bridge's log."""
from __future__ import annotations

import re
import socket

HIL_RE = re.compile(r"HIL servo bus (\S+) \((\d+) baud.*board (\S+) \((\d+) baud\), mocap udpout:127\.0\.0\.1:(\d+)")
# the servo bus's USB latency the flight stack assumes against the emulator: the emulator shares this loaded
# machine, its status packets come late by the scheduler's delays (a real adapter: 1 ms)
HIL_SERVO_LATENCY_MS = 3.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bridge_argv(world: list[str], seed: int, rate: float, physics_hz: float, duration: float,
                mocap_port: int, control_port: int) -> list[str]:
    """`dragon sim --hil`'s arguments; the scenario driver sends its events to `control_port` when they are due
    (bridge_events.py: the bridge's clock started before the vehicle's)."""
    return ["sim", "--hil", *world, "--seed", str(seed), "--rate-hz", f"{rate:g}", "--physics-hz", f"{physics_hz:g}",
            "--duration", f"{duration:g}", "--mocap-out", f"udpout:127.0.0.1:{mocap_port}",
            "--control-port", str(control_port)]


def devices(log_text: str) -> tuple[str, str, int] | None:
    """(servo bus path, board path, mocap port) from the HIL bridge's log, once it printed them."""
    m = HIL_RE.search(log_text)
    return (m.group(1), m.group(3), int(m.group(5))) if m else None


def fly_argv(bus: str, board: str, mocap_port: int) -> list[str]:
    return ["fly", "--hal", "hardware", "--servo-bus", bus, "--board", board,
            "--mocap", f"udpin:127.0.0.1:{mocap_port}", "--servo-latency-ms", f"{HIL_SERVO_LATENCY_MS:g}"]
