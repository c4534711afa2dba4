"""Fault scenarios (`dragon sitl --scenario fs-...`): one failsafe each, with the fault injected in flight.

Each takes off to TKOFF_ALT, hovers, and at the fault time the fault happens: FAULT_T, or HOVER_BEFORE_FAULT_S
after the takeoff completed where that is later (a robot heavier than its description, thin air: the climb is
slower). The driver places the fault's bridge events at that simulation time on the bridge's control port
(bridge_events.py: same seed, same flight); in real time, and through the hardware HAL against the HIL bridge,
whose clocks started before the vehicle's, they are sent when due. The scenario then watches, at every sync
marker (0.1 s), the simulator's truth until the vehicle is disarmed and still on the ground (or, for the bridge
kill, until the flight stack exits). Report figures (`fault`):
- reaction_s: from the fault to the failsafe's STATUSTEXT (`failsafe_says`: a failsafe's text containing `expect`);
- impact_mps: the largest true downward CoG speed in the window in which the true CoG first came within
  TOUCH_DZ of its height at the start (the robot resting on its feet) and the window before;
- max_excursion_m: the largest distance of the true CoG from the hover point (its position at the fault; the
  descent to the floor, ~1 m, is part of it), max_horizontal_excursion_m the same in the horizontal plane;
- disarmed_on_ground: disarmed at the end with the true CoG within TOUCH_DZ of its starting height.
Criteria: completed, disarmed on the ground, excursion < 3 m, impact < 1.5 m/s, the STATUSTEXT seen.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flightstack.runtime import sync as S
from params.mavlink import dragon as mavlink

from .bridge_events import BridgeEventError
from .scenario_core import SCENARIO_POSES, SCENARIOS, Criterion, Scenario, ScenarioFailed, _ready_and_takeoff

FAULT_T = 8.0            # s: the earliest fault time; the takeoff completes at ~5.8 s (hover scenario's report)
HOVER_BEFORE_FAULT_S = 2.0   # s of hover after "Takeoff complete" before the fault, where the takeoff is slower
TOUCH_DZ = 0.03          # m: the true CoG this close to its starting height = on the ground
EXCURSION_MAX_M = 3.0
IMPACT_MAX_MPS = 1.5
END_TIMEOUT_S = 40.0     # from the fault to disarmed on the ground


@dataclass(frozen=True)
class Fault:
    name: str
    events: tuple[str, ...]           # bridge events "DT:NAME[:ARGS]", DT relative to the fault time
    expect: str | None                # substring of the failsafe's STATUSTEXT (None: no failsafe expected)
    note: str
    sets: tuple[str, ...] = ()
    action: str | None = None         # what the scenario does at the fault: "transform", "fence", "gcs_silent"
    before_takeoff: bool = False      # the fault is there from the start (weak takeoff)
    land_after_s: float | None = None  # no failsafe expected: the scenario lands this long after the fault
    bridge_killed: bool = False
    events_for: object = None         # desc -> more bridge events sized to the robot (absolute "T:NAME[:ARGS]")
    fault_events_for: object = None   # desc -> the fault's events sized to the robot (as `events`, replacing them)


WEAK_FRACTION = 0.6      # fs-weak-takeoff: every module at this fraction of its rated thrust ...
WEAK_LIFT_MAX = 0.97     # ... or less, so that together they lift at most this share of the robot's weight


def weak_takeoff_events(desc) -> tuple[str, ...]:
    """Every module of the robot from the start at WEAK_FRACTION of its rated thrust, lowered where that would
    still lift more than WEAK_LIFT_MAX of the weight (the quad: 0.6, 72 N for 74.5 N; the tri: 0.596 of 90 N for
    55.3 N; the hex: 0.6, 108 N for 114 N): a takeoff that cannot climb, whatever the robot."""
    weight = desc.total_mass * desc.gravity
    lift = desc.n_links * desc.rotor.thrust_max
    fraction = min(WEAK_FRACTION, WEAK_LIFT_MAX * weight / lift)
    return tuple(f"0:rotor_loss:{i}:{fraction:.6g}" for i in range(desc.n_links))


class FaultWatch:
    """Per-marker truth bookkeeping of one fault scenario."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.z0: float | None = None
        self.hover: list[float] | None = None
        self.excursion = 0.0
        self.excursion_xy = 0.0
        self.impact: float | None = None
        self._prev_vz = 0.0
        self.touched = False

    def start(self) -> None:
        d = self.ctx.marker.data
        self.z0 = d[S.W_GT_COG + 2]

    def observe(self) -> None:
        d = self.ctx.marker.data
        gt = d[S.W_GT_COG:S.W_GT_COG + 3]
        if self.hover is not None and all(math.isfinite(v) for v in gt):
            self.excursion = max(self.excursion, math.dist(gt, self.hover))
            self.excursion_xy = max(self.excursion_xy, math.dist(gt[:2], self.hover[:2]))
            z_min, vz = d[S.W_GT_Z_MIN], d[S.W_GT_VZ_MIN]
            if not self.touched and math.isfinite(z_min) and z_min <= self.z0 + TOUCH_DZ:
                self.touched = True
                self.impact = max(-vz, -self._prev_vz, 0.0) + 0.0      # (+ 0.0: no "-0.0")
            self._prev_vz = vz

    def on_ground(self) -> bool:
        z = self.ctx.marker.data[S.W_GT_COG + 2]
        return math.isfinite(z) and z <= self.z0 + TOUCH_DZ


def failsafe_says(expect: str, text: str) -> bool:
    """`text` is a failsafe's STATUSTEXT ("Failsafe: ...") naming `expect`: a pre-arm reason or a HAL fault text
    after the fault (e.g. "PreArm: servo overloaded" once landed) is not the failsafe's reaction."""
    return text.startswith("Failsafe") and expect in text


def _watch(ctx, watch: FaultWatch, seconds: float):
    t_end = ctx.now + seconds
    while ctx.now < t_end - 1e-9:
        yield
        watch.observe()


def _fault_events(fault: Fault, desc) -> tuple[str, ...]:
    return fault.events if fault.fault_events_for is None else fault.fault_events_for(desc)


STUCK_TRAVEL_MIN = 0.4   # rad: twice FS_SERVO_ERR's default, an error the tracking check sees half-way through


def stuck_joint(desc, start: str = "normal", end: str = "transformed") -> int:
    """The joint whose servo fs-servo-stuck freezes (its index = its servo's: joints first in servo order): the
    first one the transformation moves by STUCK_TRAVEL_MIN or more (joint 1 of the quad, hex and tri), else the one
    it moves most. A frozen servo that is not asked to move is no fault anything could see."""
    a, b = desc.poses[start].q, desc.poses[end].q
    travel = [abs(y - x) for x, y in zip(a, b)]
    return next((j for j, d in enumerate(travel) if d >= STUCK_TRAVEL_MIN),
                max(range(len(travel)), key=lambda j: (travel[j], -j)))


def stuck_servo_events(desc) -> tuple[str, ...]:
    return (_at(0, f"servo_stuck:{stuck_joint(desc)}"),)


def stuck_gimbal(desc, start: str = "normal", end: str = "transformed") -> tuple[int, int, str, float]:
    """The gimbal servo fs-gimbal-stuck freezes: of the hover allocation's rolls and pitches (the flight stack's
    stage 1 with its defaults, singularity avoidance and Alg. 1 off: control/pose_feasibility.pose_hover_allocation)
    at the start and the end pose, the one that changes most. (servo index in wire order: joints, then roll and
    pitch per link; link index; "roll" or "pitch"; its change, rad)."""
    from flightstack.control.controller import allocation_config
    from flightstack.control.pose_feasibility import pose_hover_allocation
    from flightstack.parameters import ParameterRegistry
    cfg = allocation_config(ParameterRegistry(), desc, 0.01)
    (_, phi0, th0, _), (_, phi1, th1, _) = (pose_hover_allocation(desc, name, cfg) for name in (start, end))
    change = [(abs(float(phi1[i] - phi0[i])), i, 0) for i in range(desc.n_links)]
    change += [(abs(float(th1[i] - th0[i])), i, 1) for i in range(desc.n_links)]
    d, i, k = max(change, key=lambda c: (c[0], -c[1], -c[2]))      # the first of equal changes
    return desc.n_joints + 2 * i + k, i, ("roll", "pitch")[k], d


def stuck_gimbal_events(desc) -> tuple[str, ...]:
    return (_at(0, f"servo_stuck:{stuck_gimbal(desc)[0]}"),)


def _place_fault(ctx, fault: Fault, desc) -> float:
    """The fault time (the takeoff has just completed, at ctx.now): FAULT_T, or HOVER_BEFORE_FAULT_S from now
    where that is later; in lockstep its events are sent to the bridge for that time now (in real time, when due:
    `_fault_run`). Without a control link (an in-process driver) the fault time is FAULT_T."""
    events = ctx.bridge_events
    if events is None:
        return FAULT_T
    t_at = max(FAULT_T, round(ctx.now + HOVER_BEFORE_FAULT_S, 6))
    if events.exact:
        _send_fault(events, _fault_events(fault, desc), t_at)
    return t_at


def _send_fault(events, texts: tuple[str, ...], t_at: float | None) -> None:
    """The fault's events at t_at (+ each one's DT), or at the bridge's next step (None: real time, when due)."""
    for text in texts:
        dt, name, *args = text.split(":")
        try:
            events.schedule(None if t_at is None else t_at + float(dt), name, [float(a) for a in args])
        except BridgeEventError as e:
            raise ScenarioFailed(str(e)) from None


def _fault_run(fault: Fault):
    def run(ctx, opt: dict):
        watch = FaultWatch(ctx)
        ctx.figures["fault"] = fig = {"name": fault.name, "t": FAULT_T, "expect": fault.expect}
        yield from ctx.wait(0.2)
        watch.start()
        if fault.before_takeoff:
            yield from ctx.wait_until(lambda: ctx.gcs.view.prearm_ok, 15.0, "the pre-arm checks to pass")
            yield from ctx.arm()
            watch.hover = list(ctx.marker.data[S.W_GT_COG:S.W_GT_COG + 3])
            yield from ctx.takeoff(opt["altitude"])
        else:
            yield from _ready_and_takeoff(ctx, opt["altitude"])
            t_at = _place_fault(ctx, fault, opt["desc"])
            yield from ctx.wait_until(lambda: ctx.now >= t_at - 0.1 - 1e-9, t_at + 1.0, "the fault time")
            if ctx.mode != "HOVER":
                raise ScenarioFailed(f"not hovering at the fault time (mode {ctx.mode})")
            watch.hover = list(ctx.marker.data[S.W_GT_COG:S.W_GT_COG + 3])
            yield from ctx.wait_until(lambda: ctx.now >= t_at - 1e-9, 1.0, "the fault time")
            if ctx.bridge_events is not None and not ctx.bridge_events.exact:
                _send_fault(ctx.bridge_events, _fault_events(fault, opt["desc"]), None)   # real time: now (DT 0)
            ctx.phase("fault")
            if fault.action == "gcs_silent":
                ctx.gcs.heartbeats = False
            elif fault.action == "transform":
                yield from ctx.transform("transformed", expect=None)
            elif fault.action == "fence":
                hx, hy, hz = watch.hover          # ENU; the command is local NED (x north = ENU y)
                pending = ctx.gcs.command_int(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_LOCAL_NED,
                                              -1, 0, 0, math.nan, int(round(hy * 1e4)), int(round((hx + 1.5) * 1e4)),
                                              -hz)
                yield from ctx.wait_until(lambda: pending.result is not None, 2.0, "the reposition's ACK")
        t_fault = t_at if not fault.before_takeoff else ctx.now
        fig["t"] = round(t_fault, 3)

        def text_seen():
            if fault.expect is None:
                return None
            for t, _sev, text in ctx.gcs.view.texts:
                if t >= t_fault - 1e-9 and failsafe_says(fault.expect, text):
                    return t, text
            return None

        t_end = ctx.now + END_TIMEOUT_S
        landed_by_us = False
        while True:
            yield
            watch.observe()
            if fault.land_after_s is not None and not landed_by_us and ctx.now >= t_fault + fault.land_after_s \
                    and ctx.mode == "HOVER":
                landed_by_us = True
                yield from ctx.land()
            if not ctx.armed and watch.on_ground():
                break
            if ctx.now >= t_end:
                raise ScenarioFailed(f"not disarmed on the ground {END_TIMEOUT_S:g} s after the fault "
                                     f"(mode {ctx.mode})")
        yield from _watch(ctx, watch, 1.0)
        if watch.impact is None and watch.excursion < TOUCH_DZ:
            watch.impact = 0.0                  # never left the ground
        seen = text_seen()
        fig.update({"reaction_s": round(seen[0] - t_fault, 2) if seen else None, "text": seen[1] if seen else None,
                    "impact_mps": round(watch.impact, 3) if watch.impact is not None else None,
                    "max_excursion_m": round(watch.excursion, 3),
                    "max_horizontal_excursion_m": round(watch.excursion_xy, 3),
                    "disarmed_on_ground": (not ctx.armed) and watch.on_ground(),
                    "landed_by_scenario": landed_by_us,
                    "failsafe_texts": [[round(t, 2), s] for t, _v, s in ctx.gcs.view.texts
                                       if t >= t_fault - 1e-9 and s.startswith(("Failsafe", "Potential"))]})
        ctx.phase(None)
    return run


def _bridge_kill_run(fault: Fault):
    """The bridge stops at FAULT_T (its --duration): the flight stack must say so and exit non-zero; the runner
    ends the scenario when the flight stack has exited (ends_with_exit)."""
    def run(ctx, opt: dict):
        ctx.figures["fault"] = {"name": fault.name, "t": FAULT_T, "expect": fault.expect}
        yield from _ready_and_takeoff(ctx, opt["altitude"])
        while True:              # the flight stack exits at FAULT_T; the runner records the rest
            yield
    return run


def fault_criteria(ctx) -> list[Criterion]:
    f = ctx.figures.get("fault", {})
    if f.get("name") == "fs-bridge-kill":
        rc = ctx.figures.get("fly_exit_code")
        seen = f.get("reaction_s")
        return [Criterion("fly_exit_code_nonzero", rc, 0, rc is not None and rc != 0),
                Criterion("reaction_s", seen, 0.5, seen is not None and seen <= 0.5)]
    out = [Criterion("disarmed_on_ground", 1.0 if f.get("disarmed_on_ground") else 0.0, 1.0,
                     bool(f.get("disarmed_on_ground"))),
           Criterion("max_excursion_m", f.get("max_excursion_m"), EXCURSION_MAX_M,
                     f.get("max_excursion_m") is not None and f["max_excursion_m"] < EXCURSION_MAX_M),
           Criterion("impact_mps", f.get("impact_mps"), IMPACT_MAX_MPS,
                     f.get("impact_mps") is not None and f["impact_mps"] < IMPACT_MAX_MPS)]
    if f.get("expect") is not None:
        out.append(Criterion("failsafe_text_seen", f.get("reaction_s"), END_TIMEOUT_S, f.get("reaction_s") is not None))
    return out


def _at(dt: float, rest: str) -> str:
    """An event DT after the fault time (Fault.events)."""
    return f"{dt:g}:{rest}"


FAULTS = (
    Fault("fs-rotor-50", (_at(0, "rotor_loss:1:0.5"),), "thrust loss",
          "module 2 keeps 50 % of its thrust in hover: thrust-loss failsafe, degraded allocation, land"),
    Fault("fs-rotor-100", (_at(0, "rotor_loss:0:0.0"),), "thrust loss",
          "module 1 loses all thrust in hover (the normal pose cannot hover on three modules; without module 1 "
          "they lift at most 59 N level of the 74.5 N weight: docs/failsafes.md): thrust-loss failsafe, "
          "attitude-first descent at the most lift left"),
    Fault("fs-mocap-0.5", (_at(0, "mocap_dropout:0.5"),), None,
          "0.5 s mocap dropout (at FS_MOCAP_TMO): the estimate bridges it; the scenario lands 3 s later",
          land_after_s=3.0),
    Fault("fs-mocap-5", (_at(0, "mocap_dropout:5"),), "mocap lost", "5 s mocap outage: mocap failsafe, land"),
    Fault("fs-gcs-loss", (), "GCS lost", "FS_GCS_ENABLE 1 and the ground station's heartbeats stop: GCS "
          "failsafe after FS_GCS_TIMEOUT, land", sets=("FS_GCS_ENABLE=1",), action="gcs_silent"),
    Fault("fs-battery", (_at(0, "battery_soc:0.25"),), "battery low",
          "the pack sags to ~20.1 V under load (below FS_BATT_MIN_V): battery failsafe, land"),
    Fault("fs-battery-crit", (_at(0, "battery_soc:0.08"),), "battery critical",
          "the pack sags below FS_BATT_CRT_V: critical battery failsafe, force-land"),
    Fault("fs-imu-loss", (_at(0, "imu_dropout:60"),), "IMU silent", "the IMU stops: sensor-loss failsafe, "
          "force-land on mocap alone"),
    Fault("fs-servo-stuck", (), "servo", "the servo of a joint the transformation moves sticks (stuck_joint: joint 1 "
          "on the quad), then a transform is commanded: servo failsafe, land", action="transform",
          fault_events_for=stuck_servo_events),
    Fault("fs-gimbal-stuck", (), "servo of gimbal", "the gimbal servo whose hover angle the transformation changes "
          "most sticks (stuck_gimbal: the roll of the quad's link 3), then a transform is commanded: servo failsafe "
          "(FS_GIMBAL_ERR), land", action="transform", fault_events_for=stuck_gimbal_events),
    Fault("fs-weak-takeoff", (), "takeoff without progress",
          "every module at 60 % of its rated thrust, less if that would lift more than 97 % of the weight (the quad: "
          "72 N of thrust for 74.5 N of weight): takeoff abort after FS_TKOFF_TMO, disarm on the ground",
          before_takeoff=True, events_for=weak_takeoff_events),
    Fault("fs-fence", (), "fence", "FENCE_XY_MAX 0.5 m and a reposition 1.5 m away: fence failsafe, land",
          sets=("FENCE_ENABLE=1", "FENCE_XY_MAX=0.5"), action="fence"),
)


def _register() -> None:
    for f in FAULTS:
        run = _fault_run(f)
        args_for = None if f.events_for is None else (
            lambda desc, f=f: tuple(a for e in f.events_for(desc) for a in ("--event", e)))
        SCENARIOS[f.name] = Scenario(f.name, run, 0.0, (), (0, 0, 0), (0, 0, 0), f.note,
                                     bridge_args_for=args_for, sets=f.sets,
                                     fault_criteria=fault_criteria, abort_on_crash=False)
        if f.action == "transform":
            SCENARIO_POSES[f.name] = ("normal", "transformed")
    kill = Fault("fs-bridge-kill", (), "sensor link lost", "the bridge (the robot's sensors and actuators) "
                 "stops at the fault time: the flight stack says so and exits non-zero", bridge_killed=True)
    SCENARIOS[kill.name] = Scenario(kill.name, _bridge_kill_run(kill), 0.0, (), (0, 0, 0), (0, 0, 0), kill.note,
                                    bridge_args=("--duration", f"{FAULT_T:g}"), fault_criteria=fault_criteria,
                                    ends_with_exit=True, sitl_link_only=True)


_register()
