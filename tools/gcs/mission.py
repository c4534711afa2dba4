"""The ground-station side of the MAVLink mission protocol on a GcsClient: upload, download, clear, start.

Upload answers the vehicle's MISSION_REQUEST_INT / MISSION_REQUEST with the items until its MISSION_ACK; the
MISSION_COUNT is re-sent when the vehicle does not ask for an item (ATTEMPTS times). A refusal comes back as a
MissionOutcome with the MAV_MISSION_RESULT name and the vehicle's STATUSTEXT reason.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from flightstack.link.dialect import mavlink as d
from flightstack.link.mission_items import MissionItem, item_from_int_message

from .client import GcsError, statustext_text

STEP_TIMEOUT_S = 1.5        # wait for the vehicle's next request / item
ATTEMPTS = 3

MISSION_RESULT_NAMES = {v.name.replace("MAV_MISSION_", "", 1): k for k, v in d.enums["MAV_MISSION_RESULT"].items()}
MISSION_RESULT_NAMES = {k: n for n, k in MISSION_RESULT_NAMES.items()}


@dataclass
class MissionOutcome:
    result: int | None               # MAV_MISSION_RESULT, None: no answer
    text: str | None = None          # the vehicle's reason (STATUSTEXT)
    items: list[MissionItem] | None = None

    @property
    def ok(self) -> bool:
        return self.result == d.MAV_MISSION_ACCEPTED

    @property
    def result_name(self) -> str:
        return "NO_ANSWER" if self.result is None else MISSION_RESULT_NAMES.get(self.result, str(self.result))


def _mission_text(msg) -> str | None:
    if msg.get_type() == "STATUSTEXT":
        text = statustext_text(msg)
        if text.startswith("Mission"):
            return text
    return None


def _collect_text(client, texts: list, wait_s: float = 1.0) -> str | None:
    """The vehicle's mission STATUSTEXT (it follows the ACK)."""
    deadline = time.monotonic() + wait_s
    while not texts and time.monotonic() < deadline:
        for msg in client.poll(0.05):
            t = _mission_text(msg)
            if t:
                texts.append(t)
    return texts[-1] if texts else None


def upload(client, items: list[MissionItem]) -> MissionOutcome:
    ts, tc = client.target
    texts: list[str] = []
    for _attempt in range(ATTEMPTS):
        client.mav.mission_count_send(ts, tc, len(items), d.MAV_MISSION_TYPE_MISSION)
        last = time.monotonic()
        started = False
        ack = None
        while time.monotonic() - last < STEP_TIMEOUT_S and ack is None:
            for msg in client.poll(0.05):
                t = _mission_text(msg)
                if t:
                    texts.append(t)
                kind = msg.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.mission_type == 0 and ack is None:
                    seq = int(msg.seq)
                    if not 0 <= seq < len(items):
                        continue
                    started = True
                    last = time.monotonic()
                    it = items[seq]
                    if kind == "MISSION_REQUEST_INT":
                        client.mav.mission_item_int_send(ts, tc, seq, it.frame, it.command, int(seq == 0),
                                                         it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                         it.x, it.y, it.z, d.MAV_MISSION_TYPE_MISSION)
                    else:
                        scale = it.xy_scale()
                        client.mav.mission_item_send(ts, tc, seq, it.frame, it.command, int(seq == 0),
                                                     it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                     it.x / scale, it.y / scale, it.z, d.MAV_MISSION_TYPE_MISSION)
                elif kind == "MISSION_ACK" and msg.mission_type == 0 and ack is None:
                    ack = int(msg.type)      # the rest of this batch may hold the reason: keep reading it
        if ack is not None:
            # the reason follows a refusal; an acceptance says "N items accepted"
            return MissionOutcome(ack, _collect_text(client, texts, 1.0 if ack else 0.3))
        if started:
            break    # the vehicle started asking and then went silent: it drops the upload itself
    return MissionOutcome(None, texts[-1] if texts else None)


def download(client) -> MissionOutcome:
    ts, tc = client.target
    for _attempt in range(ATTEMPTS):
        client.mav.mission_request_list_send(ts, tc, d.MAV_MISSION_TYPE_MISSION)
        msg = client.wait_for(lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == 0, STEP_TIMEOUT_S)
        if msg is not None:
            break
    else:
        return MissionOutcome(None)
    count = int(msg.count)
    items: list[MissionItem] = []
    while len(items) < count:
        seq = len(items)
        got = None
        for _attempt in range(ATTEMPTS):
            client.mav.mission_request_int_send(ts, tc, seq, d.MAV_MISSION_TYPE_MISSION)
            got = client.wait_for(lambda m: (m.get_type() == "MISSION_ITEM_INT" and m.seq == seq)
                                  or m.get_type() == "MISSION_ACK", STEP_TIMEOUT_S)
            if got is not None:
                break
        if got is None:
            return MissionOutcome(None, f"no MISSION_ITEM_INT {seq} after {ATTEMPTS} requests")
        if got.get_type() == "MISSION_ACK":
            return MissionOutcome(int(got.type), f"the vehicle ended the download at item {seq}")
        items.append(item_from_int_message(got))
    client.mav.mission_ack_send(ts, tc, d.MAV_MISSION_ACCEPTED, d.MAV_MISSION_TYPE_MISSION)
    return MissionOutcome(d.MAV_MISSION_ACCEPTED, None, items)


def clear(client) -> MissionOutcome:
    ts, tc = client.target
    texts: list[str] = []
    for _attempt in range(ATTEMPTS):
        client.mav.mission_clear_all_send(ts, tc, d.MAV_MISSION_TYPE_MISSION)
        msg = client.wait_for(lambda m: m.get_type() == "MISSION_ACK" and m.mission_type == 0, STEP_TIMEOUT_S)
        if msg is not None:
            return MissionOutcome(int(msg.type), _collect_text(client, texts, 1.0 if msg.type else 0.0))
    return MissionOutcome(None)


def home_lat_lon_alt(client, timeout: float = 1.0):
    """(lat, lon, alt AMSL) of the vehicle's HOME_POSITION, or None."""
    try:
        client.command_long(d.MAV_CMD_REQUEST_MESSAGE, d.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0,
                            timeout=timeout, attempts=1)
    except GcsError:
        return None
    msg = client.wait_for(lambda m: m.get_type() == "HOME_POSITION", timeout)
    if msg is None:
        return None
    return [msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3]
