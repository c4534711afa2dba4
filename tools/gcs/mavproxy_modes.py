"""A MAVProxy module that learns a vehicle's flight modes from the MAVLink standard-modes messages.

MAVProxy 1.8 knows mode names only from pymavlink's built-in ArduPilot/PX4 tables or `~/.pymavlink/
custom_mode_map.json`. With this module loaded it asks a vehicle whose type it has no names for for its
AVAILABLE_MODES (MAV_CMD_REQUEST_MESSAGE 435, all modes), and installs the names it gets into pymavlink's mode
table for that vehicle type, so `mode` lists them, `mode NAME` sets them and the prompt and the "Mode X" lines show
the current one; CURRENT_MODE keeps the shown mode up to date. Works with any vehicle that sends the standard-modes
messages; nothing is written to disk.

    mavproxy.py --master=udpout:127.0.0.1:14551 --dialect=development --load-module=tools.gcs.mavproxy_modes

(the dialect must define AVAILABLE_MODES: pymavlink's `development` or `all`, or `dragon` once installed; see
README.) Command `stdmodes` shows what was learnt.
"""
from __future__ import annotations

import time

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

MSG_ID_AVAILABLE_MODES = 435
REQUEST_INTERVAL_S = 2.0


class StandardModesModule(mp_module.MPModule):
    def __init__(self, mpstate):
        super().__init__(mpstate, "stdmodes", "flight modes from AVAILABLE_MODES (MAVLink standard modes)")
        self.modes: dict[int, str] = {}
        self.expected: int | None = None
        self.mav_type: int | None = None
        self.learnt = False
        self._last_request = 0.0
        self.add_command("stdmodes", self.cmd_stdmodes, "show the modes learnt from AVAILABLE_MODES")

    def cmd_stdmodes(self, args):
        if not self.modes:
            print("stdmodes: no AVAILABLE_MODES received yet")
            return
        print("stdmodes: " + ", ".join(f"{n}={name}" for n, name in sorted(self.modes.items())))

    def _request(self) -> None:
        now = time.monotonic()
        if now - self._last_request < REQUEST_INTERVAL_S:
            return
        self._last_request = now
        self.master.mav.command_long_send(self.settings.target_system, self.settings.target_component,
                                          mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, MSG_ID_AVAILABLE_MODES, 0,
                                          0, 0, 0, 0, 0)

    def mavlink_packet(self, m):
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcSystem() == self.settings.target_system and \
                m.type != mavutil.mavlink.MAV_TYPE_GCS:
            if self.mav_type is None:
                self.mav_type = int(m.type)
            if not self.learnt and mavutil.mode_mapping_bynumber(m.type) is None:
                self._request()
        elif kind == "AVAILABLE_MODES":
            name = m.mode_name if isinstance(m.mode_name, str) else bytes(m.mode_name).decode("ascii", "replace")
            name = name.split("\x00")[0].strip()
            if name:
                self.modes[int(m.custom_mode)] = name
            self.expected = int(m.number_modes)
            if not self.learnt and self.mav_type is not None and len(self.modes) >= self.expected:
                mavutil.AP_MAV_TYPE_MODE_MAP[self.mav_type] = dict(self.modes)
                self.learnt = True
                print("stdmodes: learnt %u modes: %s" % (len(self.modes), ", ".join(self.modes.values())))
        elif kind == "CURRENT_MODE" and self.learnt:
            name = self.modes.get(int(m.custom_mode))
            if name is not None:
                self.master.flightmode = name


def init(mpstate):
    return StandardModesModule(mpstate)
