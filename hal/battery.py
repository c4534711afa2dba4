"""Battery driver: BATTERY_STATUS -> BatteryState (V, A, fraction).

Wire units (common.xml, docs/sitl_protocol.md): voltages[0] = pack voltage in mV (UINT16_MAX = unknown),
current_battery in cA (-1 = unknown), battery_remaining in % (-1 = unknown). An unknown remaining charge is
estimated linearly from the cell voltage between the description's empty and full cell voltages.
"""
from __future__ import annotations

import math

from params.robot_description import RobotDescription

from .types import BatteryState, SensorError

UINT16_MAX = 65535


def remaining_from_voltage(voltage: float, cells: int, cell_empty_v: float, cell_full_v: float) -> float:
    """Charge fraction from the open-circuit cell voltage, linear between empty (0) and full (1), clipped."""
    return min(1.0, max(0.0, (voltage / cells - cell_empty_v) / (cell_full_v - cell_empty_v)))


class BatteryDriver:
    def __init__(self, desc: RobotDescription):
        b = desc.battery
        self.cells, self.cell_empty_v, self.cell_full_v = b.cells, b.cell_empty_v, b.cell_full_v
        # outside this band the reading is a sensor fault, not a battery state
        self.v_min = 0.5 * b.cells * b.cell_empty_v
        self.v_max = 1.15 * b.cells * b.cell_full_v

    def decode(self, msg, t: float) -> BatteryState:
        """BATTERY_STATUS received at time `t` (the message has no stamp) -> BatteryState; SensorError on an
        unknown or implausible voltage or an out-of-range remaining charge."""
        mv = msg.voltages[0]
        if mv == UINT16_MAX:
            raise SensorError("BATTERY_STATUS: pack voltage unknown (voltages[0] = UINT16_MAX)")
        v = mv * 1e-3
        if not self.v_min <= v <= self.v_max:
            raise SensorError(f"BATTERY_STATUS: pack voltage {v:.3f} V; allowed: [{self.v_min:.2f}, {self.v_max:.2f}] V "
                              f"for {self.cells} cells")
        current = math.nan if msg.current_battery == -1 else msg.current_battery * 1e-2
        rem = msg.battery_remaining
        if rem == -1:
            remaining = remaining_from_voltage(v, self.cells, self.cell_empty_v, self.cell_full_v)
        elif 0 <= rem <= 100:
            remaining = rem * 1e-2
        else:
            raise SensorError(f"BATTERY_STATUS: battery_remaining {rem}; allowed: 0..100 or -1 (unknown)")
        return BatteryState(t, v, current, remaining)
