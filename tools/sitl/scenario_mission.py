"""The `mission` SITL scenario: a waypoint square at 1.5 m with a transformation between two legs, flown in AUTO
from the committed QGroundControl plan (tools/sitl/missions/square.plan).

Steps: a mission with one bad item is uploaded first and must be refused whole (the vehicle then still holds no
mission); the plan is uploaded over the mission protocol (the same file reader as `dragon gcs mission upload`);
arm; MAV_CMD_MISSION_START; the vehicle takes off, flies the square (transforming to `transformed` after the second
corner, back to `normal` after the last), and lands at the takeoff point; touchdown completes it.

Figures: `waypoint_reach_s` (simulation time after MISSION_START at which each NAV_WAYPOINT was reported reached by
MISSION_ITEM_REACHED), `waypoint_reach_dist_m` (true CoG distance from the waypoint at that marker; every one must be
within the item's acceptance radius), `cross_track_rms_m` (true CoG distance from the leg's straight line at every
sync marker while flying towards a waypoint, per leg and over all legs), `cross_track_max_m`.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from flightstack.link.mission_items import MissionItem, item_from_int_message, position_enu
from flightstack.runtime import sync as S
from flightstack.runtime.mission import cross_track
from params.mavlink import dragon as mavlink

from .scenario_core import SCENARIOS, Scenario, ScenarioContext, ScenarioFailed

PLAN = Path(__file__).resolve().parent / "missions" / "square.plan"
# the robot the plan was written for: a DRAGON transform item's param1 is an index into the vehicle's sorted pose
# names, so the plan's indices are this robot's (4 'transformed', 1 'normal')
PLAN_ROBOT = Path(__file__).resolve().parents[2] / "params" / "robots" / "dragon_quad.yaml"
UPLOAD_TIMEOUT_S = 10.0
GCS_UPLOAD_TIMEOUT_S = 600.0      # simulated; the ground station's upload runs on the wall clock


class MissionLink:
    """The scenario's mission-protocol client on the driver's link: answers the vehicle's item requests and keeps
    MISSION_ACK, MISSION_CURRENT and MISSION_ITEM_REACHED (with the simulation time they came)."""

    def __init__(self, ctx: ScenarioContext) -> None:
        self.ctx = ctx
        self.items: list[MissionItem] = []
        self.ack: int | None = None
        self.count: int | None = None
        self.current = 0
        self.total = 65535
        self._download: list | None = None
        self.reached: list[tuple[float, int]] = []
        ctx.gcs.observers.append(self._on_message)

    def _on_message(self, msg) -> None:
        kind, mav = msg.get_type(), self.ctx.gcs.mav
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= msg.seq < len(self.items):
            it = self.items[msg.seq]
            self.ctx.gcs.send(mav.mission_item_int_encode(1, 1, it.seq, it.frame, it.command, int(it.seq == 0),
                                                          it.autocontinue, it.param1, it.param2, it.param3,
                                                          it.param4, it.x, it.y, it.z, 0))
        elif kind == "MISSION_ACK":
            self.ack = int(msg.type)
        elif kind == "MISSION_COUNT":
            self.count = int(msg.count)
        elif kind == "MISSION_CURRENT":
            self.current = int(msg.seq)
            self.total = int(msg.total)
        elif kind == "MISSION_ITEM_INT" and self._download is not None and msg.seq == len(self._download):
            self._download.append(item_from_int_message(msg))
            if len(self._download) < self.count:
                self.ctx.gcs.send(self.ctx.gcs.mav.mission_request_int_encode(1, 1, len(self._download), 0))
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append((self.ctx.now, int(msg.seq)))

    def upload(self, items: list[MissionItem]):
        self.items, self.ack = list(items), None
        self.ctx.gcs.send(self.ctx.gcs.mav.mission_count_encode(1, 1, len(items), 0))
        yield from self.ctx.wait_until(lambda: self.ack is not None, UPLOAD_TIMEOUT_S, "the MISSION_ACK")
        return self.ack

    def download(self):
        yield from self.count_on_vehicle()
        self._download = []
        if self.count:
            self.ctx.gcs.send(self.ctx.gcs.mav.mission_request_int_encode(1, 1, 0, 0))
        yield from self.ctx.wait_until(lambda: len(self._download) >= self.count, UPLOAD_TIMEOUT_S,
                                       "the mission download")
        got, self._download = self._download, None
        return got

    def count_on_vehicle(self):
        self.count = None
        self.ctx.gcs.send(self.ctx.gcs.mav.mission_request_list_encode(1, 1, 0))
        yield from self.ctx.wait_until(lambda: self.count is not None, 2.0, "the MISSION_COUNT")
        return self.count


def poses_for_robot(items: list[MissionItem], plan_poses, robot_poses) -> list[MissionItem]:
    """The plan's DRAGON transform items for another robot: each pose index of the plan's robot (its pose names
    `plan_poses`) becomes the index of the same name among `robot_poses` (both sorted, as the vehicle sorts
    them), so that the mission flies the poses it names and not whatever another robot keeps at those indices;
    ScenarioFailed when the robot lacks one."""
    plan_sorted, robot_sorted = sorted(plan_poses), sorted(robot_poses)
    out = []
    for it in items:
        if it.command == mavlink.MAV_CMD_DRAGON_TRANSFORM:
            k = int(it.param1)
            if not (0 <= k < len(plan_sorted) and float(k) == it.param1):
                raise ScenarioFailed(f"{PLAN.name}: item {it.seq}: pose index {it.param1:g} is not one of "
                                     f"{PLAN_ROBOT.name}'s {len(plan_sorted)} poses")
            name = plan_sorted[k]
            if name not in robot_sorted:
                raise ScenarioFailed(f"{PLAN.name}: item {it.seq} transforms to '{name}', which the robot does not "
                                     f"define (it defines: {', '.join(robot_sorted)})")
            it = replace(it, param1=float(robot_sorted.index(name)))
        out.append(it)
    return out


def mission(ctx: ScenarioContext, opt: dict, from_gcs: bool = False):
    from params.robot_description import load_description
    from tools.gcs.mission_files import read_mission
    items = poses_for_robot(read_mission(PLAN), load_description(PLAN_ROBOT).poses, ctx.pose_names)
    link = MissionLink(ctx)
    expected = 0
    if from_gcs:     # another ground station uploads the plan (dragon gcs mission upload on a --gcs link)
        yield from ctx.wait_until(lambda: link.total == len(items), GCS_UPLOAD_TIMEOUT_S,
                                  f"a ground station to upload the {len(items)} items of {PLAN.name}")
        got = yield from link.download()
        ctx.figures["uploaded_by_gcs_matches_plan"] = got == items
        if got != items:
            raise ScenarioFailed("the mission on the vehicle is not the plan's")
        expected = len(items)
    # a bad item (a waypoint with a negative acceptance radius) refuses the whole mission and changes nothing
    bad = list(items)
    k = next(i for i, it in enumerate(bad) if it.command == mavlink.MAV_CMD_NAV_WAYPOINT)
    bad[k] = replace(bad[k], param2=-1.0)
    result = yield from link.upload(bad)
    count = yield from link.count_on_vehicle()
    ctx.figures["bad_mission_refused"] = result == mavlink.MAV_MISSION_INVALID_PARAM2 and count == expected
    if not ctx.figures["bad_mission_refused"]:
        raise ScenarioFailed(f"the mission with a bad item was answered {result} and left {count} items")
    if not from_gcs:
        result = yield from link.upload(items)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            raise ScenarioFailed(f"the mission was refused (MAV_MISSION_RESULT {result})")
    yield from ctx.wait_until(lambda: ctx.gcs.view.prearm_ok, 15.0, "the pre-arm checks to pass")
    yield from ctx.arm()
    home = np.array(ctx.marker.data[S.W_COG:S.W_COG + 3])
    t0 = ctx.now
    yield from ctx.command("mission start", mavlink.MAV_CMD_MISSION_START, 0, 0)
    ctx.phase("mission")
    legs: dict[int, list[float]] = {}
    reach_dist: dict[int, float] = {}
    takeoff = position_enu(items[0], home) if items[0].command == mavlink.MAV_CMD_NAV_TAKEOFF else None
    prev_point = home.copy() if takeoff is None else np.array([home[0], home[1], takeoff[2]])
    starts: dict[int, np.ndarray] = {}
    limit = opt["duration"]
    while ctx.armed or ctx.now - t0 < 1.0:
        if ctx.now - t0 > limit:
            raise ScenarioFailed(f"the mission did not finish within {limit:g} s (mode {ctx.mode}, item "
                                 f"{link.current})")
        if ctx.crashed:
            raise ScenarioFailed("crashed during the mission")
        d = ctx.marker.data
        gt = np.array(d[S.W_GT_COG:S.W_GT_COG + 3])
        cog = gt if np.all(np.isfinite(gt)) else np.array(d[S.W_COG:S.W_COG + 3])
        seq = link.current
        item = items[seq] if seq < len(items) else None
        reached = {s for _, s in link.reached}
        if item is not None and item.command == mavlink.MAV_CMD_NAV_WAYPOINT and seq not in reached \
                and ctx.mode == "AUTO":
            if seq not in starts:
                starts[seq] = prev_point.copy()
            target = np.array(position_enu(item, home))
            legs.setdefault(seq, []).append(cross_track(cog, starts[seq], target))
        for t, s in link.reached:
            it = items[s]
            if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and s not in reach_dist:
                target = np.array(position_enu(it, home))
                reach_dist[s] = float(np.linalg.norm(cog - target))
                prev_point = target
        yield
    ctx.phase(None)
    waypoints = [s for s, it in enumerate(items) if it.command == mavlink.MAV_CMD_NAV_WAYPOINT]
    times = {s: t - t0 for t, s in link.reached}
    ctx.figures["mission_time_s"] = round(ctx.now - t0, 2)
    ctx.figures["waypoint_reach_s"] = {str(s): round(times[s], 2) for s in waypoints if s in times}
    ctx.figures["waypoint_reach_dist_m"] = {str(s): round(reach_dist[s], 4) for s in waypoints if s in reach_dist}
    all_xt = [x for s in waypoints for x in legs.get(s, [])]
    ctx.figures["cross_track_rms_m"] = {
        "legs": {str(s): round(math.sqrt(float(np.mean(np.square(legs[s])))), 4) for s in waypoints if legs.get(s)},
        "all": round(math.sqrt(float(np.mean(np.square(all_xt)))), 4) if all_xt else None}
    ctx.figures["cross_track_max_m"] = round(max(all_xt), 4) if all_xt else None
    ctx.figures["items_reached"] = sorted({s for _, s in link.reached})
    missing = [s for s in waypoints if s not in times]
    if missing:
        raise ScenarioFailed(f"waypoints {missing} were never reached")
    for s in waypoints:
        radius = items[s].param2
        if reach_dist[s] > radius:
            raise ScenarioFailed(f"waypoint {s} reported reached {reach_dist[s]:.3f} m away (radius {radius:g} m)")
    if ctx.figures["items_reached"] != list(range(len(items))) or len(link.reached) != len(items):
        raise ScenarioFailed(f"items reached {[s for _, s in link.reached]}, expected each of 0..{len(items) - 1} "
                             "once")


# limits: the paper's real-robot RMS of the transformation flight (section 5.2.1), as the transform scenario uses
_TRANSFORM = SCENARIOS["transform"]
SCENARIO = Scenario("mission", mission, 180.0, ("mission",), _TRANSFORM.pos_limit, _TRANSFORM.att_limit,
                    "a waypoint square at 1.5 m from tools/sitl/missions/square.plan, flown in AUTO with a "
                    "transformation between two legs; duration = the time limit of the mission; limits: the "
                    "paper's real-robot RMS of the transformation flight (5.2.1), over the whole mission")


def mission_from_gcs(ctx: ScenarioContext, opt: dict):
    return (yield from mission(ctx, opt, from_gcs=True))


SCENARIO_FROM_GCS = Scenario("mission_gcs", mission_from_gcs, 180.0, SCENARIO.rms_phases, SCENARIO.pos_limit,
                             SCENARIO.att_limit, "the mission scenario, flown from the mission another ground "
                             "station uploads on a --gcs link (e.g. dragon gcs mission upload square.plan)")
