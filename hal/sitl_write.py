"""The SITL write's three kernels in one compiled call (issue 11 item 4): duties (EscDriver's _duty_kernel),
servo counts (ServoDriver's _counts_kernel) and the DRAGON_ACTUATOR_COMMAND packet (pack_actuator_command), called
in that order from one dispatch, so the same operations give the same bytes (tests/test_sitl_write.py compares
with the three calls; tests/test_hal_replay.py hashes every command of a recorded flight). A refusal (a non-finite
thrust or angle) returns a negative length with nothing sent: SitlTransport.write then takes the drivers' own
path, which raises their errors in their order."""
from __future__ import annotations

from numba import njit

from .esc import _duty_kernel
from .servo import _counts_kernel
from .sitl_command import pack_actuator_command


@njit(cache=True)
def write_command(thrust, armed, on_ground, esc_scale, lead, rest, max_thrust, scale_j, lead_j, rest_j, max_j, w, lo, hi,
                  k, idle, duty, q, phi, theta, lower, upper, zero, scale, counts, clamped, buf, seq, sysid, compid,
                  time_usec, frame_seq, mask):
    """Duties into `duty`, counts into `counts` / `clamped`, the packet into buf; its length, or -1 (a thrust)
    / -2 (an angle) not finite."""
    if not _duty_kernel(thrust, armed, on_ground, esc_scale, lead, rest, max_thrust, scale_j, lead_j, rest_j, max_j, w,
                        lo, hi, k, idle, duty):
        return -1
    if not _counts_kernel(q, phi, theta, lower, upper, zero, scale, counts, clamped):
        return -2
    return pack_actuator_command(buf, seq, sysid, compid, time_usec, frame_seq, mask, armed, duty, counts)
