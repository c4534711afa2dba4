"""Failsafes as PX4 and ArduPilot users know them (docs/failsafes.md): detectors with debouncing and hysteresis,
each with its parameters, STATUSTEXT, HEARTBEAT system_status, SYS_STATUS health bit and an action chosen by
parameter.

Actions (the *_ACT parameters): 0 report only, 1 hold (stop climbing/transforming, hold the position), 2 land,
3 force-land (land at FS_FLAND_SPEED with no position feedback and no integrators: nothing pulls the robot after a
runaway estimate), 4 disarm. A failsafe only ever makes the action more severe; armed on the ground every action
but "report" disarms (as ArduPilot does when landed).

Detectors (pure, time in the loop clock, per tick):
- loss of control: tilt of {CoG} beyond FS_TILT_MAX (the lab's spinal MAX_TILT_ANGLE 1.0 rad) or body rate beyond
  FS_RATE_MAX for FS_LOC_T;
- fly-away guard: while landing, tilt beyond FS_TILT_MAX or speed beyond FS_VEL_MAX for FS_CRASH_T -> disarm
  (ArduPilot's crash check): the vehicle never keeps thrust on while flipped or while its estimate runs away;
- rotor thrust loss (ThrustLossMonitor): the commanded wrench Q lambda minus the measured one (m a, I alpha),
  both low-passed alike, less the slowly learnt baseline of that difference (model error: THR_BASELINE_S), fitted by one module's column of Q (control/degraded.py); a deficit above FS_THR_LOSS_N
  explained by one module for FS_THR_LOSS_T marks the module degraded (remaining fraction estimated) and the
  allocation re-solves with it ("Potential Thrust Loss (N)", as ArduPilot says);
- GCS loss: no GCS HEARTBEAT for FS_GCS_TIMEOUT once one was heard (FS_GCS_ENABLE);
- battery low / critical: voltage below FS_BATT_MIN_V / FS_BATT_CRT_V for FS_BATT_T, latched until disarm;
- sensor loss: IMU silent for FS_IMU_TMO, servo bus silent for FS_SERVO_TMO (bridge silence ends the process:
  runtime/vehicle.py);
- stuck or overloaded servo: |q_meas - q_cmd| beyond FS_SERVO_ERR, a gimbal roll or pitch beyond FS_GIMBAL_ERR
  from the angle commanded the tick before, a servo error flag, or torque beyond FS_SERVO_TQ of max_torque, for
  FS_SERVO_T;
- takeoff without progress: in TAKEOFF, for FS_TKOFF_TMO neither the CoG FS_TKOFF_DZ above its best height nor
  the commanded total thrust TAKEOFF_THRUST_STEP of the weight above its best (the climb's integrators still
  lifting a robot heavier than its model is progress; a command that has stopped rising, saturated, is not);
- geofence box: CoG beyond FENCE_XY_MAX horizontally or FENCE_ALT_MAX above home (FENCE_ENABLE).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightstack.control.degraded import acceleration_weights
from flightstack.link.telemetry import MAV_STATE_CRITICAL
from flightstack.runtime.failsafe_kernels import (
    LAM,
    LEARNT,
    largest_abs,
    largest_abs_difference,
    largest_still_gap,
    motion_figures,
    moved_beyond,
    state_size,
    thrust_loss_sample,
)

ACT_REPORT, ACT_HOLD, ACT_LAND, ACT_FORCE_LAND, ACT_DISARM = 0, 1, 2, 3, 4
ACTION_NAMES = {ACT_REPORT: "reporting only", ACT_HOLD: "holding", ACT_LAND: "landing",
                ACT_FORCE_LAND: "force-landing", ACT_DISARM: "disarming"}
SEVERITY_EMERGENCY, SEVERITY_CRITICAL = 0, 2
MAV_STATE_EMERGENCY = 6
_F64 = np.dtype(np.float64)   # an `is` test (== on dtypes costs about a microsecond each: model/robot_model.py)
LOST_FRACTION = 0.15          # a module with less than this fraction of its thrust left counts as lost
THR_FILTER_S = 0.04           # low-pass of the commanded and measured wrenches of the thrust-loss monitor
THR_BASELINE_S = 3.0          # slow low-pass of the unexplained wrench: model error (mass, CoG, thrust map) changes
                              # slowly or with the joints, a lost rotor at once; only the departure from it counts
THR_EXPLAINED_MIN = 0.6       # the suspect module must explain this much of the unexplained wrench
# rad/s: a gimbal servo reading less than this is not moving (a stuck one reads 0; the realistic servo's velocity
# comes in encoder counts, one count per 10 ms is 0.15 rad/s; one catching up with a commanded jump moves at rad/s)
GIMBAL_STILL_RATE = 0.5
TAKEOFF_THRUST_STEP = 0.02    # a rise of the commanded total thrust by this fraction of the weight is takeoff progress
METRIC_RTOL = 0.01            # the thrust-loss fit's metric is rebuilt when the inertia has moved by this much
THR_MIN_HEIGHT = 0.15         # m above home before the thrust-loss monitor runs (ground contact is unexplained)


class Debounce:
    """A condition that must hold for `on_s` to become active and be false for `off_s` to clear."""

    def __init__(self, on_s: float, off_s: float = 0.0):
        self.on_s, self.off_s = float(on_s), float(off_s)
        self.active = False
        self._since: float | None = None

    def update(self, condition: bool, now: float) -> bool:
        if condition == self.active:
            self._since = None
            return self.active
        if self._since is None:
            self._since = now
        if now - self._since >= (self.on_s if condition else self.off_s) - 1e-9:
            self.active = condition
            self._since = None
        return self.active

    def reset(self) -> None:
        self.active = False
        self._since = None


class Threshold:
    """value < low (or > high) for `hold_s` trips; clearing needs the value back past the bound by `hysteresis`
    for `hold_s` (or never, `latch`)."""

    def __init__(self, bound: float, hold_s: float, hysteresis: float = 0.0, below: bool = True,
                 latch: bool = False):
        self.bound, self.hysteresis, self.below, self.latch = float(bound), float(hysteresis), below, latch
        self._deb = Debounce(hold_s, hold_s)

    @property
    def active(self) -> bool:
        return self._deb.active

    def update(self, value: float, now: float) -> bool:
        if not math.isfinite(value):
            return self._deb.update(self._deb.active, now)
        if self._deb.active:
            back = value > self.bound + self.hysteresis if self.below else value < self.bound - self.hysteresis
            return self._deb.update(self.latch or not back, now)
        beyond = value < self.bound if self.below else value > self.bound
        return self._deb.update(beyond, now)

    def reset(self) -> None:
        self._deb.reset()


class LowPass:
    """First-order low-pass y += (x - y) dt / (tau + dt) of a vector; the first sample initialises it."""

    def __init__(self, tau: float):
        self.tau = float(tau)
        self.y: np.ndarray | None = None

    def update(self, x, dt: float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.y is None:
            self.y = x.copy()
        else:
            self.y += (x - self.y) * (dt / (self.tau + dt))
        return self.y

    def reset(self) -> None:
        self.y = None


class ThrustLossMonitor:
    """Unexplained thrust deficit of one module (see the module docstring); `sample` per tick, `suspect` after.

    The sample is one compiled call (failsafe_kernels.thrust_loss_sample, numpy's arithmetic and BLAS products bit
    for bit: tests/test_failsafe_kernels.py) on a state array: the last motion, the commanded and measured wrenches
    and the modules' effective thrust low-passed at THR_FILTER_S, the baseline at THR_BASELINE_S."""

    def __init__(self, mass: float, inertia, gravity: float):
        self.mass, self.gravity = float(mass), float(gravity)
        # the vehicle passes the model's own inertia array, which the model refills in place as the joints move:
        # the measured torque (I alpha) follows it, and so must the fit's metric (refreshed in sample). Fixed at
        # construction it was the straight pose's: the quad's roll weighted 7x and its pitch 1/7.5 of the flying
        # pose's, the six-link zig-zag's fit named a neighbour of the lost module (docs/six_link.md)
        self.inertia = np.asarray(inertia, dtype=float)
        self._metric_of = None              # the inertia the metric was built from (a copy)
        self._refresh_metric()
        self._state: np.ndarray | None = None     # failsafe_kernels' layout, sized at the first sample
        self.suspect = (-1, 0.0, 0.0)       # (module, deficit N, explained fraction)
        self.expected = 0.0                 # the suspect module's filtered effective thrust (N)

    def reset(self) -> None:
        if self._state is not None:
            self._state[:] = 0.0
        self.suspect = (-1, 0.0, 0.0)

    def _refresh_metric(self) -> None:
        """W (acceleration weights) and M = W^T W rebuilt from the inertia as it is now once it has moved by more
        than METRIC_RTOL of its largest element since they were built. The measured joint angles jitter by an
        encoder count, which moved the inertia's bytes on 82 of 500 realistic hover ticks, and a rebuild costs
        ~34 us on the tick's critical path; a 1 % weighting error does not change which module the fit names."""
        I = self.inertia
        if self._metric_of is None or self._metric_of.shape != I.shape or moved_beyond(I, self._metric_of,
                                                                                        METRIC_RTOL):
            self._metric_of = I.copy()
            self.W = acceleration_weights(self.mass, I)
            self.M = self.W.T @ self.W          # identify_thrust_loss's metric, with the weights

    def expected_of(self, k: int) -> float:
        """Module k's filtered effective thrust (N): what it should give now (the suspect's is `expected`)."""
        if k == self.suspect[0] or self._state is None:
            return self.expected
        return float(self._state[LAM + k])

    @property
    def learnt_s(self) -> float:
        """How long the baseline has learnt since the last reset (s)."""
        return float(self._state[LEARNT]) if self._state is not None else 0.0

    def sample(self, Q, lam_effective, R, velocity, omega, dt: float) -> tuple[int, float, float]:
        """One tick: Q (6 x N at the measured angles), the thrust the model expects from the last command, the
        estimated {CoG} attitude, CoG velocity (world) and body rate. The finite-difference accelerations, the
        wrench the command should give (Q lambda) and the one the motion shows (control.degraded.measured_wrench),
        both low-passed alike, their difference less its slowly learnt baseline: a robot heavier than its model, or
        with its CoG off, leaves a standing unexplained wrench that turns with the joints (a transform), so only the
        departure from the baseline is a loss; the single-module fit (control.degraded.identify_thrust_loss) once
        the baseline has learnt for THR_BASELINE_S (it starts during the climb). Inputs are taken C-contiguous
        (the vehicle's are), the layout numpy's products had."""
        lam = np.ascontiguousarray(lam_effective, dtype=float)
        self._refresh_metric()
        if self._state is None or self._state.shape[0] != state_size(lam.shape[0]):
            self._state = np.zeros(state_size(lam.shape[0]))
        k, deficit, explained, expected = thrust_loss_sample(
            np.ascontiguousarray(Q, dtype=float), lam, np.ascontiguousarray(R, dtype=float),
            np.ascontiguousarray(velocity, dtype=float), np.ascontiguousarray(omega, dtype=float),
            np.ascontiguousarray(self.inertia), self.M, self._state, float(dt), self.mass, self.gravity,
            THR_FILTER_S, THR_BASELINE_S, THR_BASELINE_S)
        if k == -2:                         # the first motion sample (or dt <= 0): stored, nothing else
            return self.suspect
        self.suspect = (int(k), float(deficit), float(explained)) if k >= 0 else (-1, 0.0, 0.0)
        self.expected = float(expected)
        return self.suspect


@dataclass
class Trigger:
    """One failsafe that fired: what the link and the logs say about it."""
    name: str
    action: int
    text: str
    severity: int
    mav_state: int
    t: float


class Failsafes:
    """All detectors of one vehicle; the commander calls `check` each tick while armed and acts on the result."""

    def __init__(self, desc, registry, mass: float, inertia):
        self.desc, self.registry = desc, registry
        self.n = desc.n_links
        self.thrust = ThrustLossMonitor(mass, inertia, desc.gravity)
        # compile (or load) the monitor's kernel now, not on its first tick in flight (a scratch monitor)
        scratch = ThrustLossMonitor(mass, inertia, desc.gravity)
        for _ in range(2):
            scratch.sample(np.zeros((6, self.n)), np.zeros(self.n), np.eye(3), np.zeros(3), np.zeros(3), 0.01)
        self.effectiveness = np.ones(self.n)   # estimated thrust fraction per module (the allocation uses it)
        self.joint_max_torque = float(desc.joint_servo.max_torque)
        self.weight = float(mass) * float(desc.gravity)
        self._p_cache: dict[str, float] = {}
        self._p_version = -1
        self._quiet_version: int | None = None     # _quiet_params' tuple, of the cache of this registry version
        self._quiet_values: tuple = ()
        self._build()
        self.active: dict[str, Trigger] = {}
        self.log: list[Trigger] = []

    def _p(self, name: str) -> float:
        """A parameter's value, from a cache refilled whenever the registry's version moves (every change moves
        it): the detectors read ~15 parameters every tick, and the registry's validated lookup costs more."""
        version = self.registry.version
        if version != self._p_version:
            self._p_cache, self._p_version = {}, version
        value = self._p_cache.get(name)
        if value is None:
            value = self._p_cache[name] = float(self.registry.get(name))
        return value

    def _build(self) -> None:
        p = self._p
        self.loc = Debounce(p("FS_LOC_T"), 0.5)
        self.crash = Debounce(p("FS_CRASH_T"))
        self.thr = Debounce(p("FS_THR_LOSS_T"))
        self._thr_votes: dict[int, list] = {}   # module -> [ticks it was the suspect, its last deficit] while pending
        self.batt_low = Threshold(p("FS_BATT_MIN_V"), p("FS_BATT_T"), latch=True)
        self.batt_crit = Threshold(p("FS_BATT_CRT_V"), p("FS_BATT_T"), latch=True)
        self.servo = Debounce(p("FS_SERVO_T"), 0.5)
        self.fence = Debounce(0.0, 1.0)
        self._params_version = self.registry.version
        self._tk_best = -math.inf
        self._tk_thrust = -math.inf
        self._tk_since = None

    def reset(self) -> None:
        """At arming: every detector and the degraded-module estimate start afresh."""
        self._build()
        self.thrust.reset()
        self.effectiveness[:] = 1.0
        self.active = {}

    # ------------------------------------------------------------------ state for telemetry / the commander
    @property
    def action(self) -> int:
        return max((t.action for t in self.active.values()), default=ACT_REPORT)

    @property
    def mav_state(self) -> int | None:
        return max((t.mav_state for t in self.active.values()), default=None)

    def fill_telemetry(self, tel) -> None:
        """SYS_STATUS health bits of the failsafes that are active (and HEARTBEAT system_status)."""
        a = self.active
        if "battery low" in a or "battery critical" in a:
            tel.battery_healthy = False
        if "thrust loss" in a:
            tel.escs_healthy = False
        if "servo" in a or "servo bus lost" in a:
            tel.servos_healthy = False
        if "IMU lost" in a:
            tel.imu_healthy = False
        if "loss of control" in a or "crash" in a:
            tel.estimator_healthy = tel.estimator_healthy and "crash" not in a
        if self.registry.get("FENCE_ENABLE") > 0:
            tel.geofence_ok = "fence" not in a
        if self.mav_state is not None:
            tel.system_status = max(tel.system_status, self.mav_state)

    def prearm_reasons(self, inp) -> list[str]:
        """Each failsafe's precondition (stable texts, reported as "PreArm: ...")."""
        p = self._p
        out = []
        if p("FS_BATT_CRT_V") > 0 and p("FS_BATT_MIN_V") > 0 and p("FS_BATT_CRT_V") >= p("FS_BATT_MIN_V"):
            out.append("FS_BATT_CRT_V must be below FS_BATT_MIN_V")
        if p("FS_BATT_MIN_V") > 0 and inp.battery_v is not None and math.isfinite(inp.battery_v) \
                and inp.battery_v < p("FS_BATT_MIN_V"):
            out.append("battery below FS_BATT_MIN_V")
        if inp.imu_t is not None and inp.now - inp.imu_t > p("FS_IMU_TMO"):
            out.append("IMU data stale")
        if inp.servo_torque is not None and self.joint_max_torque > 0 and inp.servo_torque.size and \
                float(np.max(np.abs(inp.servo_torque))) > p("FS_SERVO_TQ") * self.joint_max_torque:
            out.append("servo overloaded")
        if p("FS_GCS_ENABLE") > 0 and inp.gcs_heartbeat_t is not None and \
                inp.now - inp.gcs_heartbeat_t > p("FS_GCS_TIMEOUT"):
            out.append("GCS heartbeat lost")
        if p("FENCE_ENABLE") > 0 and p("FENCE_ALT_MAX") < p("TKOFF_ALT"):
            out.append("fence: FENCE_ALT_MAX below TKOFF_ALT")
        return out

    def model_changed(self, mass: float, inertia) -> None:
        """A payload joined or left the model (a grasped object, runtime/grasp_sequence.py): the thrust-loss monitor
        takes the new mass and relearns its baseline, since the object's weight appearing or vanishing is a known
        load change, not a lost rotor."""
        self.thrust = ThrustLossMonitor(mass, inertia, self.desc.gravity)
        self.weight = float(mass) * float(self.desc.gravity)

    # ------------------------------------------------------------------ the thrust-loss monitor
    def observe_thrust(self, Q, lam_cmd, R, velocity, omega, dt: float, height: float, flying: bool) -> None:
        """Feed the monitor (the vehicle calls this per tick before the commander); a new detection updates the
        module's estimated effectiveness, which the vehicle passes to the allocation."""
        if not flying or height < THR_MIN_HEIGHT:
            self.thrust.reset()
            return
        self.thrust.sample(Q, np.asarray(lam_cmd) * self.effectiveness, R, velocity, omega, dt)

    # ------------------------------------------------------------------ per tick
    def check(self, inp, mode_name: str, home, airborne: bool, q_cmd=None) -> list[Trigger]:
        """Run every detector; returns the failsafes that fired this tick (each fires once until it clears).

        The common tick (no failsafe active, every detector at rest: no condition true and none pending in its
        debounce, not in TAKEOFF, whose detector keeps state) changes nothing in any detector: only the conditions
        are evaluated (_quiet). Any other tick runs every detector (_check_all). tests/test_failsafe_kernels.py
        drives both paths over random ticks and compares what fires and every detector's state."""
        if self.registry.version != self._params_version:
            self._rebuild_keep_state()
        self._p("FS_TILT_MAX")            # refills the cache if the registry moved; then the cache is read directly
        motion = self._motion(inp, home)
        if not self.active and mode_name != "TAKEOFF" and self._quiet(inp, mode_name, home, airborne, q_cmd, motion):
            self._takeoff_stalled(mode_name, motion[0], inp.thrust_total, inp.now)   # outside TAKEOFF: its reset
            return []
        return self._check_all(inp, mode_name, home, airborne, q_cmd, motion)

    @staticmethod
    def _motion(inp, home) -> tuple[float, float, float, float]:
        """(height above home, tilt of {CoG}, body rate, speed) of this tick: one compiled call on the vehicle's
        float64 arrays (failsafe_kernels.motion_figures, the same operations), else the Python form below."""
        p, R, om, vel = inp.cog_position, inp.cog_R, inp.cog_omega, inp.cog_velocity
        if (type(p) is np.ndarray and type(R) is np.ndarray and type(om) is np.ndarray and type(vel) is np.ndarray
                and p.dtype is _F64 and R.dtype is _F64 and om.dtype is _F64 and vel.dtype is _F64
                and p.shape == om.shape == vel.shape == (3,) and R.shape == (3, 3)
                and (home is None or (type(home) is np.ndarray and home.dtype is _F64 and home.shape == (3,)))):
            return motion_figures(p, p if home is None else home, home is not None, R, om, vel)
        height = float(inp.cog_position[2] - home[2]) if home is not None else 0.0
        R = inp.cog_R
        tilt = math.acos(max(-1.0, min(1.0, float(R[2, 2]))))
        # sqrt(x . x): np.linalg.norm's own formula for a vector, bit for bit, without its dispatch
        om, vel = np.asarray(inp.cog_omega, dtype=float), np.asarray(inp.cog_velocity, dtype=float)
        return height, tilt, math.sqrt(float(om.dot(om))), math.sqrt(float(vel.dot(vel)))

    def _param(self, name: str) -> float:
        value = self._p_cache.get(name)
        return self._p(name) if value is None else value

    def _quiet(self, inp, mode_name: str, home, airborne: bool, q_cmd, motion) -> bool:
        """True when _check_all would change nothing and fire nothing this tick (no failsafe active, not TAKEOFF):
        every debounce at rest and each detector's condition false, in _check_all's terms."""
        for deb in (self.loc, self.crash, self.thr, self.servo, self.fence, self.batt_low._deb, self.batt_crit._deb):
            if deb.active or deb._since is not None:
                return False
        (tilt_max, rate_max, vel_max, thr_loss_n, gcs_enable, gcs_timeout, batt_min_v, batt_crt_v, imu_tmo,
         servo_tmo, fence_enable, fence_xy, fence_alt) = self._quiet_params()
        height, tilt, rate, speed = motion
        now = inp.now
        flying = mode_name not in ("IDLE", "DISARMED")
        if airborne and (tilt > tilt_max or rate > rate_max):
            return False
        if flying and mode_name == "LAND" and (tilt > tilt_max or speed > vel_max):   # no action active
            return False
        k, deficit, explained = self.thrust.suspect
        if flying and k >= 0 and deficit > thr_loss_n and explained >= THR_EXPLAINED_MIN:
            return False
        if gcs_enable > 0 and inp.gcs_heartbeat_t is not None and now - inp.gcs_heartbeat_t > gcs_timeout:
            return False
        v = inp.battery_v if inp.battery_v is not None else math.nan
        if math.isfinite(v) and ((batt_min_v > 0 and v < self.batt_low.bound) or
                                 (batt_crt_v > 0 and v < self.batt_crit.bound)):
            return False
        if inp.imu_t is not None and now - inp.imu_t > imu_tmo:
            return False
        if inp.servo_t is None or now - inp.servo_t > servo_tmo:
            return False
        bad, _ = self._servo_problem(inp, q_cmd)     # always, as _check_all (it rejects a wrong joint count)
        if flying and bad:
            return False
        if fence_enable > 0 and home is not None:
            d = inp.cog_position - home
            if flying and (max(abs(float(d[0])), abs(float(d[1]))) > fence_xy or float(d[2]) > fence_alt):
                return False
        return True

    def _quiet_params(self) -> tuple:
        """The parameters _quiet reads, as one tuple rebuilt whenever the parameter cache is refilled."""
        if self._quiet_version != self._p_version:
            p = self._param
            self._quiet_values = tuple(p(name) for name in (
                "FS_TILT_MAX", "FS_RATE_MAX", "FS_VEL_MAX", "FS_THR_LOSS_N", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT",
                "FS_BATT_MIN_V", "FS_BATT_CRT_V", "FS_IMU_TMO", "FS_SERVO_TMO", "FENCE_ENABLE", "FENCE_XY_MAX",
                "FENCE_ALT_MAX"))
            self._quiet_version = self._p_version
        return self._quiet_values

    def _check_all(self, inp, mode_name: str, home, airborne: bool, q_cmd, motion) -> list[Trigger]:
        cache, get = self._p_cache, self._p

        def p(name):
            value = cache.get(name)
            return get(name) if value is None else value
        now = inp.now
        landing = mode_name == "LAND"
        flying = mode_name not in ("IDLE", "DISARMED")      # any airborne mode, also ones added later
        fired: list[Trigger] = []
        height, tilt, rate, speed = motion

        def fire(name, cond, action_param, text, severity=SEVERITY_CRITICAL, state=MAV_STATE_CRITICAL,
                 action=None):
            # `text` is a callable: the message is only formatted when the failsafe fires (every tick it is not)
            if cond and name not in self.active:
                act = int(p(action_param)) if action is None else action
                trig = Trigger(name, act, f"Failsafe: {text()}, {ACTION_NAMES[act]}", severity, state, now)
                self.active[name] = trig
                self.log.append(trig)
                fired.append(trig)
            elif not cond and name in self.active and name not in ("battery low", "battery critical",
                                                                     "thrust loss", "crash"):
                del self.active[name]

        # loss of control and the fly-away guard
        loc = self.loc.update(airborne and (tilt > p("FS_TILT_MAX") or rate > p("FS_RATE_MAX")), now)
        fire("loss of control", loc, "FS_LOC_ACT",
             lambda: f"loss of control (tilt {tilt:.2f} rad, rate {rate:.1f} rad/s)",
             SEVERITY_EMERGENCY, MAV_STATE_EMERGENCY)
        runaway = flying and (landing or self.action >= ACT_FORCE_LAND) and \
            (tilt > p("FS_TILT_MAX") or speed > p("FS_VEL_MAX"))
        fire("crash", self.crash.update(runaway, now), "FS_LOC_ACT",
             lambda: f"crash check (tilt {tilt:.2f} rad, speed {speed:.1f} m/s)", SEVERITY_EMERGENCY,
             MAV_STATE_EMERGENCY,
             action=ACT_DISARM)
        # rotor thrust loss: the module named is the one the fit named most often while the condition held (in a
        # violent transient the single-tick fit drifts to a neighbour: a six-link zig-zag's lost end module was
        # named as module 3 on the tick the debounce ended, after 12 of 18 ticks naming it right)
        k, deficit, explained = self.thrust.suspect
        suspected = flying and k >= 0 and deficit > p("FS_THR_LOSS_N") and explained >= THR_EXPLAINED_MIN
        votes = self._thr_votes
        if suspected:
            vote = votes.setdefault(k, [0, 0.0])
            vote[0] += 1
            vote[1] = deficit
        else:
            votes.clear()
        thr = self.thr.update(suspected, now)
        if thr and "thrust loss" not in self.active:
            if votes:
                k = max(votes, key=lambda j: (votes[j][0], j == self.thrust.suspect[0]))
                deficit = votes[k][1]
            expected = max(self.thrust.expected_of(k), 1e-6)
            left = max(0.0, min(1.0, 1.0 - deficit / expected)) * self.effectiveness[k]
            self.effectiveness[k] = 0.0 if left < LOST_FRACTION else left
            fire("thrust loss", True, "FS_THR_LOSS_ACT",
                 lambda: f"thrust loss on module {k + 1} ({100 * left:.0f} % left)",
                 SEVERITY_EMERGENCY, MAV_STATE_EMERGENCY)
        # GCS loss (only once a GCS was heard, as ArduPilot)
        gcs_lost = p("FS_GCS_ENABLE") > 0 and inp.gcs_heartbeat_t is not None and \
            now - inp.gcs_heartbeat_t > p("FS_GCS_TIMEOUT")
        fire("GCS lost", gcs_lost, "FS_GCS_ACT", lambda: f"GCS lost for > {p('FS_GCS_TIMEOUT'):g} s")
        # battery (latched)
        v = inp.battery_v if inp.battery_v is not None else math.nan
        if p("FS_BATT_MIN_V") > 0:
            fire("battery low", self.batt_low.update(v, now), "FS_BATT_LOW_ACT", lambda: f"battery low ({v:.1f} V)")
        if p("FS_BATT_CRT_V") > 0:
            fire("battery critical", self.batt_crit.update(v, now), "FS_BATT_CRT_ACT",
                 lambda: f"battery critical ({v:.1f} V)", SEVERITY_EMERGENCY, MAV_STATE_EMERGENCY)
        # sensor loss
        imu_lost = inp.imu_t is not None and now - inp.imu_t > p("FS_IMU_TMO")
        fire("IMU lost", imu_lost, "FS_SENS_ACT", lambda: f"IMU silent for > {p('FS_IMU_TMO'):g} s", SEVERITY_EMERGENCY,
             MAV_STATE_EMERGENCY)
        bus_lost = inp.servo_t is None or now - inp.servo_t > p("FS_SERVO_TMO")
        fire("servo bus lost", bus_lost, "FS_SENS_ACT", lambda: f"servo bus silent for > {p('FS_SERVO_TMO'):g} s")
        # stuck or overloaded servo
        bad, what = self._servo_problem(inp, q_cmd)
        servo = self.servo.update(flying and bad, now)
        fire("servo", servo, "FS_SERVO_ACT", lambda: what or "servo stuck or overloaded")
        # takeoff without progress
        fire("takeoff", self._takeoff_stalled(mode_name, height, inp.thrust_total, now), "FS_TKOFF_ACT",
             lambda: f"takeoff without progress ({height:.2f} m after {p('FS_TKOFF_TMO'):g} s)")
        # geofence box around home
        if p("FENCE_ENABLE") > 0 and home is not None:
            d = inp.cog_position - home
            out = max(abs(float(d[0])), abs(float(d[1]))) > p("FENCE_XY_MAX") or float(d[2]) > p("FENCE_ALT_MAX")
            fire("fence", self.fence.update(flying and out, now), "FENCE_ACTION",
                 lambda: f"fence breached ({float(d[0]):.2f}, {float(d[1]):.2f}, {float(d[2]):.2f}) m from home")
        return fired

    def _rebuild_keep_state(self) -> None:
        active, eff = self.active, self.effectiveness.copy()
        self._build()
        self.active, self.effectiveness[:] = active, eff

    def _servo_problem(self, inp, qc) -> tuple[bool, str]:
        p = self._p
        if inp.servo_fault:
            return True, "servo error flag"
        # the largest joint error and torque by a compiled loop (failsafe_kernels: the plain floats' differences and
        # magnitudes, the first of equal maxima as max() keeps it): numpy's abs/argmax cost more than the test
        q = inp.q_meas
        if q is not None and qc is not None and len(q):
            qm, qt = np.asarray(q, dtype=float), np.asarray(qc, dtype=float)
            if len(qm) != len(qt):
                raise ValueError(f"servo check: {len(qm)} measured joints for {len(qt)} commanded")
            j, err = largest_abs_difference(qm, qt)
            if err > p("FS_SERVO_ERR"):
                return True, f"servo of joint {j + 1} stuck ({err:.2f} rad off)"
        gimbal_err = p("FS_GIMBAL_ERR")
        if gimbal_err > 0 and inp.gimbal_roll_cmd is not None and inp.gimbal_roll is not None:
            for kind, meas, cmd, rate in (("roll", inp.gimbal_roll, inp.gimbal_roll_cmd, inp.gimbal_roll_rate),
                                          ("pitch", inp.gimbal_pitch, inp.gimbal_pitch_cmd, inp.gimbal_pitch_rate)):
                if len(meas) and len(meas) == len(cmd):
                    meas = np.asarray(meas, dtype=float)
                    # a gimbal still although its command is away: stuck (one catching up with a jump moves)
                    rate = np.zeros(len(meas)) if rate is None or len(rate) != len(meas) else \
                        np.asarray(rate, dtype=float)
                    j, err = largest_still_gap(meas, np.asarray(cmd, dtype=float), rate, GIMBAL_STILL_RATE)
                    if j >= 0 and err > gimbal_err:
                        return True, f"servo of gimbal {j + 1} {kind} stuck ({err:.2f} rad off)"
        tq = inp.servo_torque
        if tq is not None and len(tq) and self.joint_max_torque > 0:
            j, mag = largest_abs(np.asarray(tq, dtype=float))
            if mag > p("FS_SERVO_TQ") * self.joint_max_torque:
                return True, f"servo of joint {j + 1} overloaded ({mag:.1f} Nm)"
        return False, ""

    def _takeoff_stalled(self, mode_name: str, height: float, thrust_total: float, now: float) -> bool:
        if mode_name != "TAKEOFF":
            self._tk_best, self._tk_thrust, self._tk_since = -math.inf, -math.inf, None
            return False
        climbed = height > self._tk_best + self._p("FS_TKOFF_DZ")
        pushing = thrust_total > self._tk_thrust + TAKEOFF_THRUST_STEP * self.weight
        if self._tk_since is None or climbed or pushing:
            self._tk_since = now
            self._tk_best = max(self._tk_best, height)
            self._tk_thrust = max(self._tk_thrust, thrust_total)
        return now - self._tk_since > self._p("FS_TKOFF_TMO")


__all__ = ["Failsafes", "Trigger", "Debounce", "Threshold", "LowPass", "ThrustLossMonitor", "ACT_REPORT",
           "ACT_HOLD", "ACT_LAND", "ACT_FORCE_LAND", "ACT_DISARM", "MAV_STATE_EMERGENCY"]
