"""The mission executor: flies the uploaded mission in AUTO, and the return-to-launch route in RTL.

The commander owns the modes; the executor drives them through the commander's own transitions, so every check
and every failsafe of the commander applies during a mission as in any mode:

- NAV_TAKEOFF from the ground: the commander's TAKEOFF to the item's height above home; when the commander is
  back in HOVER the item is reached and AUTO continues. In the air: a vertical leg to that height.
- NAV_WAYPOINT / NAV_LOITER_TIME / the approach of NAV_LAND (mode AUTO): the CoG target moves from where the leg
  starts to the item's position along a trapezoidal profile (`Profile`, CLIMB_RAMP_S ramps) whose peak speed keeps
  the horizontal part within the cruise speed (MIS_SPEED, DO_CHANGE_SPEED) and the vertical part within the climb
  (TKOFF_SPEED) or descent (LAND_SPEED) speed, with the profile's rate as velocity feed-forward; the yaw target
  slews to the item's yaw on the same profile. The item is reached when the profile is done and the CoG is within
  the acceptance radius (item param2, else MIS_ACC_RAD); it then holds there for its hold/loiter time.
- NAV_LAND: after the approach, the commander's LAND; touchdown (DISARMED) completes the mission.
- DRAGON_TRANSFORM: the commander's TRANSFORM to the named pose; back in HOVER, the item is done.
- DO_CHANGE_SPEED: sets the cruise (or climb / descent) speed for the legs that follow.

Any mode change the executor did not make (an operator's mode or land command, a failsafe landing, a disarm)
suspends the mission at its current item (MISSION_STATE_PAUSED, mission_mode 2); MISSION_START or
DO_PAUSE_CONTINUE(1) resumes it from that item. DO_PAUSE_CONTINUE(0) in AUTO holds the CoG where it is.
"""
from __future__ import annotations

import math

import numpy as np

from flightstack.link.api import CommandResult
from flightstack.link.dialect import mavlink as m
from flightstack.link.encode import heading_enu
from flightstack.link.mission_items import MissionItem, position_enu
from flightstack.link.modes import FlightMode
from flightstack.link.statustext import SEVERITY_INFO
from params.frames import rot_from_rpy

from .commander_types import CLIMB_RAMP_S, Profile

MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, MISSION_STATE_ACTIVE = 1, 2, 3
MISSION_STATE_PAUSED, MISSION_STATE_COMPLETE = 4, 5
MISSION_MODE_UNKNOWN, MISSION_MODE_AUTO, MISSION_MODE_SUSPENDED = 0, 1, 2
REACHED_RECENT = 16          # reached items the telemetry keeps for the link (several may be reached between services)
RTL_MIN_HEIGHT = 0.5         # m above home: RTL climbs to at least this before flying home


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def cross_track(p, a, b) -> float:
    """Distance of point p from the segment a-b (m): the cross-track error of a leg from a to b."""
    p, a, b = (np.asarray(v, dtype=float) for v in (p, a, b))
    ab = b - a
    n2 = float(ab @ ab)
    s = 0.0 if n2 < 1e-12 else min(1.0, max(0.0, float((p - a) @ ab) / n2))
    return float(np.linalg.norm(p - (a + s * ab)))


class Leg:
    """A straight move of the CoG target from `start` to `end` with the yaw target from yaw0 to yaw1."""

    def __init__(self, t0: float, start, end, yaw0: float, yaw1: float, speed_h: float, speed_up: float,
                 speed_down: float, ramp: float, profile_cls) -> None:
        self.start, self.end = np.array(start, dtype=float), np.array(end, dtype=float)
        self.yaw0, self.dyaw = yaw0, wrap_pi(yaw1 - yaw0)
        d = self.end - self.start
        dh, dz = float(np.hypot(d[0], d[1])), float(d[2])
        vz = speed_up if dz > 0 else speed_down
        duration = max(profile_cls.duration_for(dh, speed_h, ramp), profile_cls.duration_for(abs(dz), vz, ramp))
        self.profile = profile_cls(t0, duration, ramp)

    def sample(self, now: float):
        s, rate = self.profile.s(now), self.profile.rate(now)
        d = self.end - self.start
        return self.start + s * d, rate * d, self.yaw0 + s * self.dyaw


class MissionExecutor:
    """Mission state and the per-tick stepping of AUTO and RTL; `cmd` is the Commander."""

    def __init__(self, cmd) -> None:
        self.cmd = cmd
        self.items: tuple[MissionItem, ...] = ()
        self.current = 0
        self.state = MISSION_STATE_NO_MISSION
        self.active = False          # the executor is driving the vehicle (AUTO, or a mission sub-mode, or RTL)
        self.rtl = False
        self.expect: FlightMode | None = None
        self.leg: Leg | None = None
        self.hold_until: float | None = None
        self.reached_at = False      # the current item's position was reached (announced)
        self.reached_seq = 0
        self.reached_count = 0
        self.reach_log: list[tuple[float, int]] = []    # (time, seq) of every reached item
        self.speed_h = self.speed_up = self.speed_down = None   # DO_CHANGE_SPEED overrides (None: parameters)
        self._landing = False

    # ------------------------------------------------------------------ helpers
    def _p(self, name: str) -> float:
        return self.cmd.registry.get(name)

    def _speeds(self):
        return (self.speed_h or self._p("MIS_SPEED"), self.speed_up or self._p("TKOFF_SPEED"),
                self.speed_down or self._p("LAND_SPEED"))

    def _say(self, text: str) -> None:
        self.cmd._say(SEVERITY_INFO, text)

    def _enter(self, mode: FlightMode, text: str | None = None) -> None:
        self.expect = mode
        self.cmd._set_mode(mode, text)

    def _reached(self, seq: int) -> None:
        self.reached_seq = seq
        self.reached_count += 1
        self.reach_log.append((self.cmd.inputs.now, seq))

    def _start_leg(self, end, yaw1: float | None) -> None:
        cmd = self.cmd
        start = cmd.targets.position.copy()
        yaw0 = cmd.yaw_target
        h, up, down = self._speeds()
        self.leg = Leg(cmd.inputs.now, start, end, yaw0, yaw0 if yaw1 is None else yaw1, h, up, down, CLIMB_RAMP_S,
                       Profile)

    # ------------------------------------------------------------------ handler side (commands, protocol)
    def replace(self, items: tuple[MissionItem, ...]) -> CommandResult:
        if self.active and not self.rtl:
            return CommandResult.denied("Mission: flying the mission; pause it and switch mode before replacing it")
        self.items = tuple(items)
        self.current = 0
        self.state = MISSION_STATE_NOT_STARTED if items else MISSION_STATE_NO_MISSION
        return CommandResult.accepted(f"Mission: {len(items)} items accepted")

    def clear(self) -> CommandResult:
        if self.active and not self.rtl:
            return CommandResult.denied("Mission: flying the mission; switch mode before clearing it")
        return self.replace(())

    def set_current(self, seq: int) -> CommandResult:
        if not 0 <= seq < len(self.items):
            return CommandResult.denied(f"Mission: no item {seq} (the mission has {len(self.items)})")
        if self.active and not self.rtl and self.cmd.mode != FlightMode.AUTO:
            return CommandResult.rejected(f"Mission: wait for {self.cmd.mode.name} to finish")
        self.current = seq
        if self.active and not self.rtl:
            self._begin_item()
        elif self.state == MISSION_STATE_COMPLETE:
            self.state = MISSION_STATE_NOT_STARTED
        return CommandResult.accepted(f"Mission: current item {seq}")

    def start(self, first: int | None = None) -> CommandResult:
        cmd, mode = self.cmd, self.cmd.mode
        if not self.items:
            return CommandResult.denied("Mission: no mission uploaded")
        if first is not None and first >= len(self.items):
            return CommandResult.denied(f"Mission: no item {first} (the mission has {len(self.items)})")
        seq = self.current if first is None or (first == 0 and self.state == MISSION_STATE_PAUSED) else first
        if self.state == MISSION_STATE_COMPLETE and first in (None, 0):
            seq = 0
        if mode == FlightMode.DISARMED:
            return CommandResult.denied("Mission: not armed")
        if mode == FlightMode.IDLE and self.items[seq].command != m.MAV_CMD_NAV_TAKEOFF:
            return CommandResult.denied(f"Mission: on the ground, item {seq} must be a NAV_TAKEOFF")
        if mode not in (FlightMode.IDLE, FlightMode.HOVER, FlightMode.AUTO, FlightMode.RTL):
            return CommandResult.rejected(f"Mission: wait for {mode.name} to finish")
        self.current = seq
        self.active, self.rtl = True, False
        self.state = MISSION_STATE_ACTIVE
        if mode != FlightMode.IDLE:
            self._enter(FlightMode.AUTO, f"Mission: started at item {seq}")
            self._begin_item()
            return CommandResult.accepted()
        res = cmd.takeoff(self._takeoff_height(self.items[seq]))     # the first item: NAV_TAKEOFF
        if not res.ok:
            self.active = False
            self.state = MISSION_STATE_PAUSED if self.state == MISSION_STATE_PAUSED else MISSION_STATE_NOT_STARTED
            return CommandResult(res.result, f"Mission: {res.text}")
        self.expect = FlightMode.TAKEOFF
        self._say(f"Mission: started at item {seq}")
        return CommandResult.accepted()

    def _takeoff_height(self, item: MissionItem) -> float:
        home = self.cmd.home
        return float(position_enu(item, home)[2] - home[2])

    def pause(self, pause: bool) -> CommandResult:
        if not pause:
            if self.state != MISSION_STATE_PAUSED:
                return CommandResult.denied("Mission: not paused")
            return self.start(self.current)
        if not (self.active and not self.rtl):
            return CommandResult.denied("Mission: not flying a mission")
        if self.cmd.mode != FlightMode.AUTO:
            return CommandResult.rejected(f"Mission: cannot pause during {self.cmd.mode.name}")
        self.cmd._hold_here()
        self.leg, self.hold_until = None, None
        self.active = False
        self.state = MISSION_STATE_PAUSED
        self._say(f"Mission: paused at item {self.current}")
        return CommandResult.accepted()

    def return_to_launch(self) -> CommandResult:
        cmd, mode = self.cmd, self.cmd.mode
        if mode not in (FlightMode.HOVER, FlightMode.AUTO, FlightMode.TAKEOFF):
            return CommandResult.denied(f"RTL: not available in {mode.name}")
        if self.active and not self.rtl:
            self.state = MISSION_STATE_PAUSED
        home = cmd.home
        z = max(float(cmd.inputs.cog_position[2]), float(home[2]) + RTL_MIN_HEIGHT)
        if mode == FlightMode.TAKEOFF:
            cmd._hold_here()
        self.active, self.rtl, self.hold_until, self._landing = True, True, None, False
        self._enter(FlightMode.RTL, "RTL: returning to the takeoff point")
        cmd.targets.position[2] = min(cmd.targets.position[2], cmd.inputs.cog_position[2])
        self._start_leg((float(home[0]), float(home[1]), z), None)
        return CommandResult.accepted()

    # ------------------------------------------------------------------ per tick
    def step(self) -> None:
        """Called by the commander every tick after its own mode step."""
        if not self.active:
            return
        mode = self.cmd.mode
        if mode != self.expect:
            done_sub = mode == FlightMode.HOVER and self.expect in (FlightMode.TAKEOFF, FlightMode.TRANSFORM)
            landed = mode == FlightMode.DISARMED and self.expect == FlightMode.LAND and self._landing
            if done_sub and not self.rtl:
                self._reached(self.current)
                self._next_item()
            elif landed:
                if not self.rtl:
                    self._reached(self.current)
                    self.state = MISSION_STATE_COMPLETE
                    self.current = len(self.items) - 1
                self.active, self.rtl = False, False
            else:
                self._suspend()
            return
        if mode in (FlightMode.AUTO, FlightMode.RTL):
            self._step_leg()

    def _suspend(self) -> None:
        if not self.rtl and self.state == MISSION_STATE_ACTIVE:
            self.state = MISSION_STATE_PAUSED
        self.active, self.rtl, self.leg, self.hold_until = False, False, None, None

    def _step_leg(self) -> None:
        cmd, now = self.cmd, self.cmd.inputs.now
        if self.leg is not None:
            pos, vel, yaw = self.leg.sample(now)
            cmd.targets.position[:] = pos
            cmd.targets.velocity[:] = vel
            cmd.yaw_target = yaw
            cmd.targets.R[:] = rot_from_rpy(0.0, 0.0, yaw)
            if not self.leg.profile.done(now):
                return
            cmd.targets.velocity[:] = 0.0
            if float(np.linalg.norm(cmd.inputs.cog_position - self.leg.end)) > self._radius():
                return      # the target is there; the CoG is not yet within the acceptance radius
            self.leg = None
            if self.rtl:
                self._landing = True
                self.expect = FlightMode.LAND
                cmd.land()
                return
            item = self.items[self.current]
            if item.command == m.MAV_CMD_NAV_LAND:     # reached at touchdown
                self._landing = True
                self.expect = FlightMode.LAND
                cmd.land()
                return
            self._reached(self.current)
            hold = item.param1 if item.command in (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME) else 0.0
            self.hold_until = now + max(0.0, hold)
        if self.hold_until is not None and now >= self.hold_until:
            self.hold_until = None
            self._next_item()

    def _radius(self) -> float:
        if not self.rtl and self.items[self.current].command == m.MAV_CMD_NAV_WAYPOINT \
                and self.items[self.current].param2 > 0:
            return float(self.items[self.current].param2)
        return float(self._p("MIS_ACC_RAD"))

    def _next_item(self) -> None:
        if self.current + 1 >= len(self.items):
            self.state = MISSION_STATE_COMPLETE
            self.active = False
            self._say("Mission: complete, hovering")
            self.cmd._set_mode(FlightMode.HOVER)
            return
        self.current += 1
        self._begin_item()

    def _begin_item(self) -> None:
        """Start item `current` (the vehicle is in IDLE, HOVER or AUTO)."""
        cmd = self.cmd
        self.leg, self.hold_until, self._landing = None, None, False
        item = self.items[self.current]
        c = item.command
        if c == m.MAV_CMD_DO_CHANGE_SPEED:
            v = None if item.param2 == -2.0 else item.param2
            if item.param2 != -1.0:
                if item.param1 in (0.0, 1.0):
                    self.speed_h = v
                elif item.param1 == 2.0:
                    self.speed_up = v
                else:
                    self.speed_down = v
            self._reached(self.current)
            self._next_item()
            return
        if c == m.MAV_CMD_DRAGON_TRANSFORM:
            pose = sorted(cmd.pose_names())[int(item.param1)]
            duration = 0.0 if math.isnan(item.param2) else float(item.param2)
            self.expect = FlightMode.TRANSFORM
            res = cmd.transform(pose, duration)
            if res.ok and cmd.mode != FlightMode.TRANSFORM:     # already at the pose
                self._enter(FlightMode.AUTO)
                self._reached(self.current)
                self._next_item()
            elif not res.ok:
                self._enter(FlightMode.AUTO, f"Mission: item {self.current} failed: {res.text}; paused")
                self.pause(True)
            return
        target = position_enu(item, cmd.home)
        if cmd.mode != FlightMode.AUTO:
            self._enter(FlightMode.AUTO)
        here = cmd.targets.position
        if target is None:
            end = (float(here[0]), float(here[1]), float(here[2]))
        elif c == m.MAV_CMD_NAV_TAKEOFF:
            end = (float(here[0]), float(here[1]), target[2])
        elif c == m.MAV_CMD_NAV_LAND:
            end = (target[0], target[1], float(here[2]))     # approach at the current height, then land
        else:
            end = target
        yaw = None
        if c in (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LAND) and math.isfinite(item.param4):
            yaw = heading_enu(math.radians(item.param4))
        self._start_leg(end, yaw)

    # ------------------------------------------------------------------ telemetry
    def fill_telemetry(self, tel) -> None:
        tel.mission_seq = self.current
        tel.mission_total = len(self.items)
        tel.mission_state = self.state
        tel.mission_mode = (MISSION_MODE_AUTO if self.active and not self.rtl else
                            MISSION_MODE_SUSPENDED if self.items else MISSION_MODE_UNKNOWN)
        tel.mission_reached_seq = self.reached_seq
        tel.mission_reached_count = self.reached_count
        tel.mission_reached_recent = tuple(s for _, s in self.reach_log[-REACHED_RECENT:])
