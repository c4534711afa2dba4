"""SITL scenarios, the core: scripts the driver runs against the vehicle, one sync marker at a time, and their criteria.

A scenario is a generator function `(ctx, options) -> generator`: it talks to the vehicle through `ctx`
(`command`, `wait`, `wait_until`, `phase`) and yields whenever it waits, i.e. until the next sync marker (every
0.1 s of simulation time). `ctx.phase(name)` labels the ticks that follow (until the next label) as a measured
phase; the report's RMS figures are over the phases the scenario lists in `rms_phases`. All timeouts are in
simulation time (like ArduPilot's autotest), and every wait is bounded.

- `hover`: wrong-state commands first (takeoff and transform while disarmed must be DENIED and change nothing),
  then arm, take off to TKOFF_ALT, settle, hover `duration` s (measured: "hover"), land, disarmed.
- `transform` (paper section 5.2.1): take off in the `normal` form, hover, transform to `transformed`, hover
  `duration` s, transform back to `normal`, hover, land. Measured: the two transformations and the hover between
  them (the flight the paper's RMS figures describe), each also reported on its own.
- `singular` (paper section 5.2.2, Fig. 15): take off in the `normal` form, transform to the `rhombus` pose (the
  links in a vertical plane: singular for the conventional method), hover `duration` s (measured:
  "hover_rhombus"), land in the rhombus.

`transform` and `singular` also report the paper's Fig. 13-16 figures over their measured phases (flight_figures):
the RMS of the measured gimbal roll rates, the IMU gyro's PSD and band powers and any sustained oscillation.

The helpers, the built-in scenarios and the registry live here; scenarios in modules of their own import them from
here and register into SCENARIOS; tools/sitl/scenarios.py imports those modules (so no module imports its importer).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from flightstack.runtime import sync as S
from params.mavlink import dragon as mavlink

from .driver import result_name

SETTLE_S = 5.0      # after "takeoff complete": the PID of eq 23 settles the climb's overshoot (~5 cm)
CRASH_TILT_RAD = 1.0     # the true {CoG} tilting more than this while airborne is a crash


class ScenarioFailed(RuntimeError):
    """A step of the scenario did not happen (the message says which); the report says completed: false."""


class Accumulator:
    """Sums of the sync windows of one phase."""

    def __init__(self) -> None:
        self.ticks = 0
        self.er2 = [0.0] * 3
        self.eatt2 = [0.0] * 3
        self.er_max = [0.0] * 3
        self.eatt_max = 0.0
        self.gt_ticks = 0
        self.gt_er2 = [0.0] * 3
        self.gt_eatt2 = [0.0] * 3
        self.gt_er_max = [0.0] * 3
        self.gt_eatt_max = 0.0
        self.saturated = 0
        self.phi_rate2 = 0.0
        self.phi_ticks = 0
        self.t0: float | None = None
        self.t1: float | None = None

    def add(self, d: list[float], t: float) -> None:
        n = int(d[S.W_TICKS])
        if n == 0:
            return
        if self.t0 is None:
            self.t0 = t
        self.t1 = t
        self.ticks += n
        self.saturated += int(d[S.W_SATURATED])
        self.phi_rate2 += d[S.W_PHI_RATE2]
        self.phi_ticks += int(d[S.W_PHI_TICKS])
        for k in range(3):
            self.er2[k] += d[S.W_ER2 + k]
            self.eatt2[k] += d[S.W_EATT2 + k]
            self.er_max[k] = max(self.er_max[k], d[S.W_ER_MAX + k])
        self.eatt_max = max(self.eatt_max, d[S.W_EATT_MAX])
        g = int(d[S.W_GT_TICKS])
        if g:
            self.gt_ticks += g
            for k in range(3):
                self.gt_er2[k] += d[S.W_GT_ER2 + k]
                self.gt_eatt2[k] += d[S.W_GT_EATT2 + k]
                self.gt_er_max[k] = max(self.gt_er_max[k], d[S.W_GT_ER_MAX + k])
            self.gt_eatt_max = max(self.gt_eatt_max, d[S.W_GT_EATT_MAX])

    def merge(self, other: "Accumulator") -> None:
        self.ticks += other.ticks
        self.gt_ticks += other.gt_ticks
        self.saturated += other.saturated
        self.phi_rate2 += other.phi_rate2
        self.phi_ticks += other.phi_ticks
        for k in range(3):
            self.er2[k] += other.er2[k]
            self.eatt2[k] += other.eatt2[k]
            self.gt_er2[k] += other.gt_er2[k]
            self.gt_eatt2[k] += other.gt_eatt2[k]
            self.er_max[k] = max(self.er_max[k], other.er_max[k])
            self.gt_er_max[k] = max(self.gt_er_max[k], other.gt_er_max[k])
        self.eatt_max = max(self.eatt_max, other.eatt_max)
        self.gt_eatt_max = max(self.gt_eatt_max, other.gt_eatt_max)

    def figures(self) -> dict:
        def rms(sums, n):
            return [round(math.sqrt(s / n), 5) for s in sums] if n else None
        out = {"ticks": self.ticks, "rms_pos_err_m": rms(self.er2, self.ticks),
               "rms_att_err_rad": rms(self.eatt2, self.ticks), "max_pos_err_m": [round(v, 5) for v in self.er_max],
               "max_att_err_rad": round(self.eatt_max, 5), "saturated_ticks": self.saturated,
               "gimbal_roll_rate_rms_rad_s": (round(math.sqrt(self.phi_rate2 / self.phi_ticks), 5)
                                              if self.phi_ticks else None)}
        if self.t0 is not None:
            out["from_s"], out["to_s"] = round(self.t0, 3), round(self.t1, 3)
        if self.gt_ticks:
            out["truth"] = {"rms_pos_err_m": rms(self.gt_er2, self.gt_ticks),
                            "rms_att_err_rad": rms(self.gt_eatt2, self.gt_ticks),
                            "max_pos_err_m": [round(v, 5) for v in self.gt_er_max],
                            "max_att_err_rad": round(self.gt_eatt_max, 5)}
        return out


@dataclass
class Criterion:
    name: str
    value: float | None
    limit: float
    ok: bool

    def as_dict(self) -> dict:
        return {"name": self.name, "value": self.value, "limit": self.limit, "ok": self.ok}


@dataclass
class ScenarioContext:
    """The scenario's handle on the driver (see the module docstring)."""
    gcs: object
    pose_names: list[str]
    events: list[dict] = field(default_factory=list)
    phases: dict[str, Accumulator] = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    current_phase: str | None = None
    marker: object = None
    marker_t: float | None = None
    max_tilt: float = 0.0
    crashed: bool = False
    gyro: dict[str, list] = field(default_factory=dict)         # phase -> IMU gyro samples (rad/s, body FLU)
    gyro_time: dict[str, float] = field(default_factory=dict)   # phase -> duration of the windows holding them
    bridge_log: str = ""            # the bridge's log, set once it has ended (its closing summary: the events it applied)
    bridge_events: object = None    # events at a simulation time on the bridge's control port (bridge_events.py)

    @property
    def now(self) -> float:
        return self.gcs.now

    @property
    def mode(self) -> str:
        return self.gcs.view.mode

    @property
    def armed(self) -> bool:
        return self.gcs.view.armed

    def event(self, kind: str, **fields) -> None:
        self.events.append({"t": round(self.now, 3), "event": kind, **fields})

    def on_marker(self, marker) -> None:
        """Account the window that just ended to the phase that was active during it."""
        self.marker = marker
        d = marker.data
        prev_t = self.marker_t
        self.marker_t = marker.t
        if self.current_phase is not None:
            self.phases.setdefault(self.current_phase, Accumulator()).add(d, marker.t)
            if marker.gyro and prev_t is not None:
                self.gyro.setdefault(self.current_phase, []).extend(marker.gyro)
                self.gyro_time[self.current_phase] = self.gyro_time.get(self.current_phase, 0.0) + marker.t - prev_t
        tilt = d[S.W_GT_TILT_MAX]
        if math.isfinite(tilt):
            self.max_tilt = max(self.max_tilt, tilt)
            if tilt > CRASH_TILT_RAD and not self.crashed and d[S.W_ARMED] > 0.5:   # armed in that window
                self.crashed = True
                # at the window's own time (in real time the newest marker may be later: newest_markers)
                self.events.append({"t": round(marker.t, 3), "event": "crash", "tilt_rad": round(tilt, 3)})

    def phase(self, name: str | None) -> None:
        if name != self.current_phase:
            self.event("phase", phase=name)
        self.current_phase = name

    # ------------------------------------------------------------------ waiting (generators)
    def wait(self, seconds: float):
        t_end = self.now + seconds
        while self.now < t_end - 1e-9:
            yield

    def wait_until(self, predicate, timeout: float, what: str, disarm_ends: bool = False):
        """Until predicate() holds: a crash, the timeout, or (disarm_ends) the vehicle disarming fails it (a flight
        phase: a failsafe that landed the robot ends the wait at once, its text in the error)."""
        t_end = self.now + timeout
        while not predicate():
            if self.crashed:
                raise ScenarioFailed(f"crashed while waiting for {what}")
            if disarm_ends and self.mode == "DISARMED":
                texts = [text for _, sev, text in self.gcs.view.texts if sev <= 2]
                raise ScenarioFailed(f"disarmed while waiting for {what}" + (f" ({texts[-1]})" if texts else ""))
            if self.now >= t_end - 1e-9:
                # disarmed, the vehicle's last pre-arm text says what holds it (a refused arming's reason)
                prearm = [text for _, _, text in self.gcs.view.texts
                          if text.startswith("PreArm: ")] if self.mode == "DISARMED" else []
                raise ScenarioFailed(f"timed out after {timeout:g} s waiting for {what} (mode {self.mode})"
                                     + (f" ({prearm[-1]})" if prearm else ""))
            yield

    def command(self, name: str, command: int, *params: float, expect: int | None = mavlink.MAV_RESULT_ACCEPTED,
                timeout: float = 2.0):
        """Send a COMMAND_LONG and wait for its ACK; raises ScenarioFailed if the result is not `expect`."""
        pending = self.gcs.command(command, *params)
        yield from self.wait_until(lambda: pending.result is not None, timeout, f"the ACK of {name}")
        result = result_name(pending.result)
        self.event("command", command=name, result=result)
        if expect is not None and pending.result != expect:
            raise ScenarioFailed(f"{name} was answered {result}, expected {result_name(expect)}")
        return pending.result

    # convenience commands
    def arm(self):
        return (yield from self.command("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1))

    def takeoff(self, altitude: float, **kw):
        return (yield from self.command(f"takeoff {altitude:g} m", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan,
                                        0, 0, altitude, **kw))

    def land(self):
        return (yield from self.command("land", mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan))

    def transform(self, pose: str, duration: float = 0.0, **kw):
        index = sorted(self.pose_names).index(pose)
        return (yield from self.command(f"transform {pose}", mavlink.MAV_CMD_DRAGON_TRANSFORM, index, duration,
                                        **kw))

    def measured(self, names: list[str]) -> Accumulator:
        acc = Accumulator()
        for n in names:
            if n in self.phases:
                acc.merge(self.phases[n])
        return acc

    def q_measured(self, n: int) -> list[float]:
        return self.marker.data[S.W_Q:S.W_Q + n] if self.marker is not None else []


# ---------------------------------------------------------------------------------------------- scenarios
def _ready_and_takeoff(ctx: ScenarioContext, altitude: float):
    yield from ctx.wait_until(lambda: ctx.gcs.view.prearm_ok, 15.0, "the pre-arm checks to pass")
    yield from ctx.arm()
    t0 = ctx.now
    yield from ctx.takeoff(altitude)
    yield from ctx.wait_until(lambda: ctx.mode == "HOVER", altitude / 0.05 + 10.0, "the takeoff to complete",
                              disarm_ends=True)
    ctx.figures["takeoff_time_s"] = round(ctx.now - t0, 2)


def _land(ctx: ScenarioContext):
    t0 = ctx.now
    yield from ctx.land()
    yield from ctx.wait_until(lambda: not ctx.armed, 40.0, "touchdown and disarm")
    ctx.figures["landing_time_s"] = round(ctx.now - t0, 2)


def hover(ctx: ScenarioContext, opt: dict):
    # a command in the wrong state is DENIED and changes nothing
    mode = ctx.mode
    yield from ctx.takeoff(opt["altitude"], expect=mavlink.MAV_RESULT_DENIED)
    yield from ctx.transform("transformed", expect=mavlink.MAV_RESULT_DENIED)
    yield from ctx.wait(0.2)
    ctx.figures["wrong_state_unchanged"] = ctx.mode == mode and not ctx.armed
    if not ctx.figures["wrong_state_unchanged"]:
        raise ScenarioFailed(f"a denied command changed the vehicle (mode {ctx.mode}, armed {ctx.armed})")
    yield from _ready_and_takeoff(ctx, opt["altitude"])
    yield from ctx.wait(SETTLE_S)
    ctx.phase("hover")
    yield from ctx.wait(opt["duration"])
    ctx.phase(None)
    yield from _land(ctx)


def transform(ctx: ScenarioContext, opt: dict):
    desc = opt["desc"]
    yield from _ready_and_takeoff(ctx, opt["altitude"])
    yield from ctx.wait(SETTLE_S)
    ctx.phase("hover_start")
    yield from ctx.wait(3.0)
    for name, pose, hover_s in (("transform", "transformed", opt["duration"]), ("transform_back", "normal", 3.0)):
        t0 = ctx.now
        ctx.phase(name)
        yield from ctx.transform(pose)
        yield from ctx.wait_until(lambda: ctx.mode == "HOVER", 120.0, f"the transformation to '{pose}'",
                                  disarm_ends=True)
        ctx.figures[f"{name}_time_s"] = round(ctx.now - t0, 2)
        ctx.phase(f"hover_{pose}")
        yield from ctx.wait(hover_s)
        q = ctx.q_measured(desc.n_joints)
        ctx.figures[f"{name}_joint_err_rad"] = round(max(abs(a - b) for a, b in zip(q, desc.pose(pose).q)), 4)
    ctx.phase(None)
    ctx.figures.update(flight_figures(ctx, list(SCENARIOS["transform"].rms_phases)))
    yield from _land(ctx)


PSD_MAX_HZ = 50.0        # the reported PSD's range (Fig. 14)


def flight_figures(ctx: ScenarioContext, phases: list[str]) -> dict:
    """The Fig. 13-16 figures over the measured phases: gimbal_roll_rate_rms_rad_s (measured servo rates, every
    tick), the IMU gyro's PSD (summed over the axes, up to PSD_MAX_HZ), gyro_band_power (Fig. 14's bands), the same
    per IMU axis (gyro_band_power_axes) and oscillation (a sustained one, else None; Fig. 15A/16b)."""
    from flightstack.analysis.spectrum import band_power, band_power_by_axis, detect_oscillation, power_spectral_density
    out = {"gimbal_roll_rate_rms_rad_s": ctx.measured(phases).figures()["gimbal_roll_rate_rms_rad_s"]}
    samples = [g for p in phases for g in ctx.gyro.get(p, [])]
    seconds = sum(ctx.gyro_time.get(p, 0.0) for p in phases)
    if len(samples) < 64 or seconds <= 0:
        out.update(gyro_psd=None, gyro_band_power=None, gyro_band_power_axes=None, oscillation=None,
                   gyro_samples=len(samples))
        return out
    fs = round(len(samples) / seconds, 1)
    f, p = power_spectral_density(samples, fs)
    keep = f <= PSD_MAX_HZ
    out.update(gyro_samples=len(samples), gyro_sample_rate_hz=fs,
               gyro_psd={"freq_hz": [round(float(v), 4) for v in f[keep]],
                         "psd_rad2_s2_hz": [float(f"{v:.5g}") for v in p[keep]],
                         "source": "IMU gyro as received by the vehicle (body FLU), x+y+z, Welch 4 s Hann"},
               gyro_band_power=[{"band_hz": b["band_hz"], "power": None if b["power"] is None
                                 else float(f"{b['power']:.5g}")} for b in band_power(f, p)],
               oscillation=detect_oscillation(samples, fs),
               # which IMU axis holds each band's power (body FLU; docs/gyro_bands.md)
               gyro_band_power_axes={k: [None if v is None else float(f"{v:.5g}") for v in vals]
                                     for k, vals in band_power_by_axis(samples, fs).items()})
    return out


def singular(ctx: ScenarioContext, opt: dict):
    yield from _ready_and_takeoff(ctx, opt["altitude"])
    yield from ctx.wait(SETTLE_S)
    t0 = ctx.now
    ctx.phase("transform_rhombus")
    yield from ctx.transform("rhombus")
    yield from ctx.wait_until(lambda: ctx.mode == "HOVER", 120.0, "the transformation to 'rhombus'",
                              disarm_ends=True)
    ctx.figures["transform_time_s"] = round(ctx.now - t0, 2)
    yield from ctx.wait(3.0)          # the roll offset of eq 86 ramps in (SING_PHI_RATE) before the measurement
    ctx.phase("hover_rhombus")
    yield from ctx.wait(opt["duration"])
    ctx.phase(None)
    ctx.figures.update(flight_figures(ctx, ["hover_rhombus"]))
    yield from _land(ctx)


@dataclass(frozen=True)
class Scenario:
    name: str
    run: object
    default_duration: float
    rms_phases: tuple[str, ...]
    pos_limit: tuple[float, float, float]
    att_limit: tuple[float, float, float]
    note: str
    bridge_args: tuple[str, ...] = ()      # extra `dragon sim` arguments (fault events; later ones win)
    bridge_args_for: object = None         # desc -> more of them that depend on the robot (after bridge_args)
    sets: tuple[str, ...] = ()             # parameter sets of the scenario (the user's --set win)
    fault_criteria: object = None          # ctx -> [Criterion] instead of the RMS criteria (fault scenarios)
    ends_with_exit: bool = False           # the flight stack exiting is the scenario's end (bridge kill)
    abort_on_crash: bool = True            # False: a crash is reported but the scenario goes on (fault figures)
    scene: str | None = None               # the bridge's scene when the user chose none (--scene)
    sitl_link_only: bool = False           # needs the SITL bridge's own link (refused with --hal hardware)


SCENARIOS = {
    "hover": Scenario("hover", hover, 20.0, ("hover",), (0.03, 0.03, 0.03), (0.03, 0.03, 0.03),
                      "hover in the normal form; duration = the measured hover time"),
    "transform": Scenario("transform", transform, 10.0, ("transform", "hover_transformed", "transform_back"),
                          (0.07, 0.05, 0.03), (0.04, 0.03, 0.04),
                          "paper 5.2.1: normal -> transformed -> normal in flight; limits = the paper's real-robot "
                          "RMS; duration = the hover time in the transformed form"),
    "singular": Scenario("singular", singular, 30.0, ("hover_rhombus",), (0.06, 0.08, 0.02), (0.05, 0.03, 0.07),
                         "paper 5.2.2 (Fig. 15): hover in the rhombus pose, singular for the conventional method; "
                         "limits = the paper's real-robot RMS; duration = the hover time in the rhombus"),
}


def criteria(scenario: Scenario, acc: Accumulator) -> list[Criterion]:
    out = []
    fig = acc.figures()
    for key, limits, axes in (("rms_pos_err_m", scenario.pos_limit, "xyz"),
                              ("rms_att_err_rad", scenario.att_limit, ("roll", "pitch", "yaw"))):
        values = fig[key]
        for k, axis in enumerate(axes):
            v = values[k] if values else None
            out.append(Criterion(f"{key}.{axis}", v, limits[k], v is not None and v <= limits[k]))
    return out


# the named poses a scenario flies or commands (the bridge starts every flight in `normal`); a robot description
# without one of them is refused before any process starts. Scenarios not listed need only `normal`.
SCENARIO_POSES: dict[str, tuple[str, ...]] = {
    "hover": ("normal", "transformed"),          # a transform to `transformed` is commanded (and DENIED) on the ground
    "transform": ("normal", "transformed"),
    "singular": ("normal", "rhombus"),
    "mission": ("normal", "transformed"),        # the plan's transform items (scenario_mission.poses_for_robot)
    "mission_gcs": ("normal", "transformed"),
}
