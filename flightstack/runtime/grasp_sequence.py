"""The grasp sequence (paper sec. 4 and 5.4.2): open the form, close the first and last yaw joints slowly until the
servo of an inner yaw joint reports the contact torque, hold the joints, apply the internal wrench planned every tick
from the measured joints (eqs 90-97, fed to the allocation as eqs 73-74), estimate the object's mass (Alg. 2) and put
the object into the model as a payload module (eq 49), transport it (the commander's hold targets), release it on
command. The momentum-based external wrench observer (eqs 103-104) runs every tick, grasping or not.

Steps (DRAGON_GRASP_STATUS phase in brackets):
    idle (0) --grasp--> open (1) --> close (1) --contact torque--> contact (2) --t_max--> hold (3)
    hold --release--> reopen (4)
    close --GRASP_TIMEOUT or the joints at their limit--> reopen (the object out of reach)
    contact / hold --the end effectors closing in by GRASP_SLIP_GAP (the object slipped out)--> reopen
    reopen --> idle, the commander back in HOVER

Safety: a lost contact removes the internal wrench in the same tick (before the allocation runs), drops the payload
module and re-bases the observer, and the robot keeps flying (the commander holds its position). Disarming ends
everything (no internal wrench, no payload).

The commander owns the flight mode (GRASP while a sequence runs) and forwards the grasp and release commands here;
the vehicle calls `step` after the commander's update (joint targets, internal forces, model) and `observe` after
the control step (the observer needs the wrench the allocation commanded).
"""
from __future__ import annotations

import math

import numpy as np

from flightstack.grasp.config import GraspConfig, ObserverConfig
from flightstack.grasp.esc_model import ProducedThrust
from flightstack.grasp.kernels import observer_inputs
from flightstack.grasp.mass_estimation import MassEstimator
from flightstack.grasp.observer import WrenchObserver
from flightstack.grasp.payload import GRASPED_OBJECT, remove_object, set_object_mass
from flightstack.grasp.plan_kernel import GraspPlanner
from flightstack.link.api import CommandResult
from flightstack.link.modes import FlightMode
from flightstack.link.statustext import SEVERITY_INFO, SEVERITY_WARNING

from .commander_types import Profile

OPEN_POSE = "grasp_open"          # the open form q = [0, pi/4, 0, pi/2, 0, pi/4] of the quad's description
PHASE_IDLE, PHASE_APPROACH, PHASE_CONTACT, PHASE_HOLD, PHASE_RELEASE = 0, 1, 2, 3, 4
_PHASE_OF = {"idle": PHASE_IDLE, "open": PHASE_APPROACH, "close": PHASE_APPROACH, "contact": PHASE_CONTACT,
             "hold": PHASE_HOLD, "reopen": PHASE_RELEASE}
METHOD_THRUST_ASSISTED, METHOD_JOINT_ONLY = 0, 1
SEVERITY_CRITICAL = 2
CLOSE_LIMIT_MARGIN = 0.02         # rad: the closing joints stop this far inside their yaw limit
PRE_GRASP_AVG_S = 0.5             # s: averaging time of the pre-grasp w^_z (the offset of eq 105)
RATE_SPAN_OF_LAG = 0.25          # Alg. 2's update rate is read over this fraction of the wrench observer's 1 / K_w


def closing_and_sensing_joints(desc) -> tuple[list[int], list[int]]:
    """Indices (joint vector) of the first and last yaw joints, which close the grasp, and of the inner yaw joints
    whose servo torque tells the contact (the quad's q2_yaw; a two-joint chain senses on its closing joints)."""
    nj = desc.n_joints
    yaw = list(range(1, nj, 2))
    closing = [yaw[0], yaw[-1]] if len(yaw) > 1 else yaw
    sensing = yaw[1:-1] or closing
    return closing, sensing


def end_effector_gap(model, contacts) -> float:
    """Distance between the two contact end effectors' centres (m) in the model snapshot."""
    a, b = contacts
    return float(np.linalg.norm(model.point_root(a.link, a.position) - model.point_root(b.link, b.position)))


class GraspSequence:
    """Grasp state machine, wrench observer and Alg. 2 of one vehicle (see the module docstring)."""

    def __init__(self, desc, registry, controller, say=None, failsafes=None):
        self.desc, self.registry, self.ctl, self.failsafes = desc, registry, controller, failsafes
        self._say = say or (lambda severity, text: None)
        nj = desc.n_joints
        self.closing, self.sensing = closing_and_sensing_joints(desc)
        self.yaw_joints = list(range(1, nj, 2))
        self._q_hold = np.zeros(nj)
        self.planner = GraspPlanner(desc) if len(desc.end_effectors) >= 2 else None
        self.contacts = self.planner.ee if self.planner is not None else None
        self.observer = WrenchObserver(ObserverConfig.from_registry(registry).gains, desc.gravity)
        self._params_version = -1
        self._refresh()
        self.step_name = "idle"
        self.method = METHOD_THRUST_ASSISTED
        self.f_c_ref = self.cfg.f_c_ref
        self.f_c_plan = 0.0             # the contact force planned this tick (f_c_ref, ramped and torque-limited)
        self._dq_track = np.zeros(nj)   # hold-angle corrections of the torque tracking (GRASP_TQ_TRACK_T)
        self.contact = False
        self.object_mass = 0.0          # mass of the object in the model (kg)
        self.mass_estimate = 0.0        # Alg. 2's running maximum (kg)
        self.mass_time_s: float | None = None   # from contact to the final maximum
        self.tau_planned = np.zeros(nj)
        self.tau_joint_only = np.zeros(nj)
        self.tau_measured = np.zeros(nj)
        self.f_in_norm = np.zeros(desc.n_links)
        self.events: list[tuple[float, str]] = []
        self._alg2: MassEstimator | None = None
        self._profile = None              # (Profile, q0, q1) of the open / reopen joint move
        self._t_close0 = 0.0
        self._t_contact = 0.0
        self._tau_obs_contact = np.zeros(3)   # the torque observer's estimate at contact (see _on_contact)
        self._cog_free = np.zeros(3)          # the model's root-frame CoG at contact, without the object
        self._updates: list = []              # (t, mass) of Alg. 2's model updates since the contact
        self._gap0 = 0.0
        self._zero_f = np.zeros((desc.n_links, 3))
        self._obs_dt = 0.0
        self._lam: np.ndarray | None = None     # the rotors' thrust as the observer models it
        self._v_obs: np.ndarray | None = None   # CoG velocity and rate as the observer sees them (OBS_VEL_LPF_HZ)
        self._om_obs: np.ndarray | None = None
        self._fz_free: float | None = None      # w^_z averaged while free of the object (PRE_GRASP_AVG_S)
        self._offset_pre = 0.0
        self._now = 0.0
        self._voltage: float | None = None      # battery voltage of this tick (the ESC model of the observer)
        self._fans = desc.links[0].gimbal.fans.count
        # the ESC model of the observer, compiled: the driver's map (ESC_V_BLEND, read at start as the driver does)
        self._esc_model = ProducedThrust(desc.esc, self._fans, bool(registry.get("ESC_V_BLEND")))
        self._produced: np.ndarray | None = None
        self._wrench_cmd: np.ndarray | None = None   # Q lambda of this tick (the observer's rotor wrench)
        self._lp_key: tuple | None = None       # (dt, cutoff) of the velocity low-pass coefficient _lp_a
        self._lp_a = 0.0

    # ------------------------------------------------------------------ helpers
    def _refresh(self) -> None:
        reg = self.registry
        if reg.version == self._params_version:
            return
        self._params_version = reg.version
        self.cfg = GraspConfig.from_registry(reg)
        self.obs_cfg = ObserverConfig.from_registry(reg)
        self.observer.K = self.obs_cfg.gains
        g = reg.get
        self.close_rate = float(g("GRASP_CLOSE_RATE"))
        self.contact_tau = float(g("GRASP_CONTACT_TQ"))
        self.timeout_s = float(g("GRASP_TIMEOUT"))
        self.slip_gap = float(g("GRASP_SLIP_GAP"))
        self.servo_frac = float(g("GRASP_SERVO_FRAC"))
        self.fc_ramp = float(g("GRASP_FC_RAMP"))
        self.tq_track_t = float(g("GRASP_TQ_TRACK_T"))
        self.obs_rebase = bool(g("GRASP_OBS_REBASE"))

    @property
    def active(self) -> bool:
        return self.step_name != "idle"

    @property
    def phase(self) -> int:
        return _PHASE_OF[self.step_name]

    def _event(self, text: str) -> None:
        self.events.append((self._now, text))

    def _go(self, step: str) -> None:
        self.step_name = step
        self._event(f"GRASP {step}")

    def _model_changed(self, model) -> None:
        """The object joined or left the model: the observer and the thrust-loss monitor follow the new mass."""
        self.observer.model_changed(model.mass, model.inertia)
        if self.failsafes is not None:
            self.failsafes.model_changed(model.mass, model.inertia)

    def _rebase_torque_observer(self, mass: float) -> None:
        """After an Alg. 2 update to `mass`: the controller's torque observer gives up what it has learned of the
        object's torque beyond the share the model still lacks (Controller.model_mass_moved). That share is read
        from the updates' rate through the wrench observer's first-order lag: the estimate rises as dm/dt =
        K_w (m_true - m), so m_true - m = (dm/dt) / K_w. The rate is taken over the last quarter of the lag's time
        constant 1 / K_w (Alg. 2 keeps a maximum of a noisy estimate: from one update to the next it jumps, and a
        momentary low rate took the observer's copy out mid-rise); none before the updates span that."""
        kw = self.obs_cfg.kw_force
        self._updates.append((self._now, mass))
        if not self.obs_rebase or not mass > 0.0 or not kw > 0.0:
            return
        span = RATE_SPAN_OF_LAG / kw
        ref = next((u for u in reversed(self._updates) if self._now - u[0] >= span - 1e-9), None)
        if ref is None:
            return
        rate = (mass - ref[1]) / (self._now - ref[0])
        self.ctl.model_mass_moved(self._cog_free, self._tau_obs_contact, rate / kw / mass)

    def _start_joint_move(self, cmd, q1) -> None:
        q0 = cmd.q_cmd.copy()
        q1 = np.asarray(q1, dtype=float)
        dq = float(np.max(np.abs(q1 - q0))) if len(q0) else 0.0
        self._profile = (Profile(self._now, Profile.duration_for(dq, float(self.registry.get("JOINT_SPEED_MAX")))),
                         q0, q1)

    def _joint_move(self, cmd) -> bool:
        """Advance the open / reopen move; True when done."""
        prof, q0, q1 = self._profile
        cmd.q_cmd[:] = q0 + prof.s(self._now) * (q1 - q0)
        if prof.done(self._now):
            cmd.q_cmd[:] = q1
            return True
        return False

    def _clear_grasp(self, model) -> None:
        """No internal wrench and no payload from this tick on (release, slip, disarm). The torque observer is not
        re-based: it has learned nothing of the object's absence, so the model's removal is no double count."""
        self.ctl.set_internal_forces(self._zero_f)
        self.f_in_norm[:] = 0.0
        self.f_c_plan = 0.0
        self.contact = False
        self._alg2 = None
        if any(p.name == GRASPED_OBJECT for p in model.desc.payloads):
            remove_object(model)
            self._model_changed(model)
        self.object_mass = 0.0

    # ------------------------------------------------------------------ commands (from the commander)
    def request_grasp(self, cmd, contact_force: float) -> CommandResult:
        if self.planner is None:
            return CommandResult.denied("Grasp: the robot description has fewer than two end effectors")
        if OPEN_POSE not in self.desc.poses:
            return CommandResult.denied(f"Grasp: the robot description has no '{OPEN_POSE}' pose")
        if self.active:
            return CommandResult.denied(f"Grasp: already grasping ({self.step_name})")
        if cmd.mode != FlightMode.HOVER or not cmd.airborne:
            return CommandResult.denied(f"Grasp: only while hovering (mode {cmd.mode.name})")
        pose = self.desc.pose(OPEN_POSE)
        if max(abs(a - b) for a, b in zip(cmd.body_rpy, pose.body_rpy)) > 1e-6:
            return CommandResult.denied(f"Grasp: the body attitude differs from the '{OPEN_POSE}' pose's; "
                                        f"transform to it first")
        if not (math.isfinite(contact_force) and contact_force >= 0):
            return CommandResult.denied(f"Grasp: contact force {contact_force!r} N must be >= 0")
        self._refresh()
        self.f_c_ref = float(contact_force) if contact_force > 0 else self.cfg.f_c_ref
        self.method = int(self.registry.get("GRASP_METHOD"))
        self.mass_estimate, self.mass_time_s = 0.0, None
        self._now = cmd.inputs.now
        self._start_joint_move(cmd, pose.q)
        self._go("open")
        cmd.enter_sequence_mode(FlightMode.GRASP, f"Grasp: opening the form, then closing at "
                                                  f"{self.close_rate:g} rad/s (f_c {self.f_c_ref:g} N, "
                                                  f"{'joint-only' if self.method else 'thrust-assisted'})")
        return CommandResult.accepted()

    def request_release(self, cmd) -> CommandResult:
        step = self.step_name
        if step == "idle":
            return CommandResult.denied("Release: no object held")
        if step == "reopen":
            return CommandResult.denied("Release: already releasing")
        self._now = cmd.inputs.now
        if step in ("open", "close"):
            self._say(SEVERITY_INFO, "Release: grasp cancelled before contact, reopening")
        else:
            self._say(SEVERITY_INFO, f"Release: letting go of the object ({self.object_mass:.2f} kg in the model), "
                                     f"reopening")
            self._clear_grasp(self.ctl.model)
        self._start_joint_move(cmd, self.desc.pose(OPEN_POSE).q)
        self._go("reopen")
        return CommandResult.accepted()

    # ------------------------------------------------------------------ per tick, before the control step
    def step(self, cmd, model, inp) -> None:
        """Joint targets, contact and slip detection, the internal-wrench plan of this tick (measured joints)."""
        self._now = inp.now
        self._voltage = inp.battery_v
        self._refresh()
        if inp.servo_torque is not None:
            self.tau_measured[:] = inp.servo_torque
        if not self.active:
            return
        if not cmd.armed:                      # disarmed (landed, a failsafe): nothing held any more
            self._clear_grasp(model)
            self._go("idle")
            return
        step = self.step_name
        if step == "open":
            if self._joint_move(cmd):
                self._t_close0 = inp.now
                self._offset_pre = self._fz_free if self._fz_free is not None else float(self.observer.w_hat[2])
                self._go("close")
                self._say(SEVERITY_INFO, "Grasp: form open, closing")
        elif step == "close":
            self._step_close(cmd, model, inp)
        elif step in ("contact", "hold"):
            if self._slipped(model):
                self._drop(cmd, model)
            else:
                self._plan(model, cmd, inp)
        elif step == "reopen":
            if self._joint_move(cmd):
                self._go("idle")
                if cmd.mode == FlightMode.GRASP:
                    cmd.leave_sequence_mode("Grasp: form open, hovering")

    def _step_close(self, cmd, model, inp) -> None:
        tau = inp.servo_torque
        if tau is not None:
            sensed = max(abs(float(tau[j])) for j in self.sensing)
            if sensed >= self.contact_tau:
                self._on_contact(cmd, model, inp, sensed)
                return
        dq = self.close_rate * inp.dt
        at_limit = True
        for j in self.closing:
            hi = self.desc.joints[j // 2].yaw_limit[1] - CLOSE_LIMIT_MARGIN
            cmd.q_cmd[j] = min(cmd.q_cmd[j] + dq, hi)
            at_limit = at_limit and cmd.q_cmd[j] >= hi
        if inp.now - self._t_close0 > self.timeout_s or (at_limit and inp.q_meas is not None and max(
                abs(float(inp.q_meas[j] - cmd.q_cmd[j])) for j in self.closing) < 0.01):
            why = "the joints closed fully" if at_limit else f"none after {self.timeout_s:g} s"
            self._say(SEVERITY_WARNING, f"Grasp: no contact ({why}): object out of reach, reopening")
            self._start_joint_move(cmd, self.desc.pose(OPEN_POSE).q)
            self._go("reopen")

    def _on_contact(self, cmd, model, inp, sensed: float) -> None:
        """Hold the joints at the measured contact angles (plus the planned torques' servo offsets, see _plan),
        start Alg. 2 and the plan."""
        self.contact = True
        self._q_hold = np.array(inp.q_meas if inp.q_meas is not None else cmd.q_cmd, dtype=float)
        self._t_contact = self._now
        # what the torque observer has learned before the object loads the robot, the model's CoG without it and
        # Alg. 2's updates (Controller.model_mass_moved)
        self._tau_obs_contact = self.ctl.torque_observer.tau_hat.copy()
        self._cog_free = model.cog_root.copy()
        self._updates = []
        self._dq_track[:] = 0.0
        self._gap0 = end_effector_gap(model, self.contacts)
        self._alg2 = MassEstimator(self.cfg.t_max, self.desc.gravity)
        # the offset of eq 105 is the pre-grasp estimate (the model error of the free robot, as the lab's planner
        # takes it): at contact detection the object may already load the robot (a hand letting go at first touch)
        self._alg2.start(self._now, offset_f_z=self._offset_pre)
        self._go("contact")
        self._say(SEVERITY_INFO, f"Grasp: contact (inner yaw joint torque {sensed:.2f} Nm), joints held, "
                                 f"estimating the object mass")
        self._plan(model, cmd, inp)

    def _slipped(self, model) -> bool:
        """The end effectors closed in by GRASP_SLIP_GAP from their gap at contact: nothing holds them apart."""
        return end_effector_gap(model, self.contacts) < self._gap0 - self.slip_gap

    def _plan(self, model, cmd, inp) -> None:
        """Eqs 90-97 on this tick's snapshot; the internal forces go to this tick's allocation (eqs 73-74) unless
        the grasp is joint-only (then only the planned torques are reported).

        The yaw joints share the squeeze with the thrust as planned: the position servos (stiffness kp of the
        description) are held at the contact angles plus tau / kp, tau the planned joint torque (thrust-assisted)
        or the joint-only one. Held at the bare contact angles they would press with only the contact-detection
        torque, and a 0.32 kg box slid out on the first climb (SITL, issue 13).

        Joint torque bound (eq 102, tau_max = GRASP_SERVO_FRAC of the servo's max torque): eqs 90-93 are linear in
        f_c^ref, so when a joint's planned torque exceeds the bound the whole plan (contact force, internal forces,
        every torque) is scaled down to it; clipping that one joint instead leaves torques that no contact force
        balances, and the grasp then squeezes with less than either (SITL cylinder: 6 N of a 10 N plan).
        Torque tracking (GRASP_TQ_TRACK_T): each hold angle is corrected until its servo reports the planned
        torque (see the parameter)."""
        p = self.planner
        # the contact force ramps in over GRASP_FC_RAMP from the contact (eqs 90-93 are linear in f_c^ref): a step
        # of the internal wrench is a step for the gimbals, whose lag the observer would see as an external force
        ramp = min(1.0, (self._now - self._t_contact) / self.fc_ramp) if self.fc_ramp > 0 else 1.0
        f_c = self.f_c_ref * ramp
        ok = p.plan(model, f_c, self.cfg.w1, self.cfg.w2)
        assisted = ok and self.method == METHOD_THRUST_ASSISTED
        js = self.desc.joint_servo
        lim = self.servo_frac * js.max_torque
        if ok:
            used = p.tau_planned if assisted else p.tau_joint_only
            worst = max(abs(float(used[j])) for j in self.yaw_joints)
            if worst > lim:
                k = lim / worst
                p.tau_planned *= k
                p.tau_joint_only *= k
                p.f_in_link *= k
                f_c *= k
        self.f_c_plan = f_c if ok else 0.0
        self.tau_planned[:] = p.tau_planned
        self.tau_joint_only[:] = p.tau_joint_only
        if assisted:
            self.ctl.set_internal_forces(p.f_in_link)
            self.f_in_norm[:] = np.linalg.norm(p.f_in_link, axis=1)
        else:
            self.ctl.set_internal_forces(self._zero_f)
            self.f_in_norm[:] = 0.0
        if ok:
            tau = self.tau_planned if assisted else self.tau_joint_only
            track = self.tq_track_t > 0 and inp is not None and inp.servo_torque is not None
            k = min(1.0, inp.dt / self.tq_track_t) / js.kp if track else 0.0
            for j in self.yaw_joints:
                base = self._q_hold[j] + min(max(float(tau[j]), -lim), lim) / js.kp
                d = self._dq_track[j]
                if track:   # integral correction of the hold angle, at most the offset of the whole torque bound
                    d = min(max(d + k * (float(tau[j]) - float(inp.servo_torque[j])), -lim / js.kp), lim / js.kp)
                # never beyond the joint's limit, which the servo driver would clamp to (the quad's q2_yaw holds
                # pi/2 of the open form, 0.01 rad inside its 1.58 limit: it presses only as far as the contact
                # bends it back): no wind-up there, and no target the stuck-servo failsafe takes for a blocked joint
                lo, hi = self.desc.joints[j // 2].yaw_limit
                d = min(max(base + d, lo), hi) - base
                self._dq_track[j] = d if track else self._dq_track[j]
                cmd.q_cmd[j] = base + d

    def _drop(self, cmd, model) -> None:
        gap = end_effector_gap(model, self.contacts)
        self._clear_grasp(model)
        self._say(SEVERITY_CRITICAL, f"Grasp: contact lost (end effectors {100 * (self._gap0 - gap):.1f} cm closer): "
                                     f"object slipped out, internal wrench removed, payload dropped, reopening")
        self._event("GRASP slip")
        self._start_joint_move(cmd, self.desc.pose(OPEN_POSE).q)
        self._go("reopen")

    # ------------------------------------------------------------------ per tick, after the control step
    def observe(self, model, cog, out, dt: float) -> None:
        """Eq 104 with the wrench the rotors deliver: Q lambda at the measured gimbal angles, lambda the thrust the
        fans produce for the commanded one (flightstack.grasp.esc_model: the ESC driver's duty read on the bench
        tables interpolated in voltage) through the rotors' first-order lag (eq 12, the description's time
        constant; the lab feeds the bare command, whose tick-to-tick changes the rotors do not follow and the
        observer would take for an external wrench), at OBS_RATE_HZ, with the CoG velocity and rate low-passed at
        OBS_VEL_LPF_HZ as the lab's observer has them; Alg. 2 on its estimate while it runs (every new maximum goes
        into the model)."""
        if out is None or cog is None:
            return
        thrust = np.ascontiguousarray(out.thrust, dtype=float)
        first = self._lam is None
        if first:
            n = thrust.shape[0]
            self._lam, self._produced, self._wrench_cmd = np.empty(n), np.empty(n), np.empty(6)
            self._v_obs, self._om_obs = np.empty(3), np.empty(3)
        tc = float(self.desc.rotor.time_constant)
        fc = self.obs_cfg.vel_lpf_hz
        lp_pass = first or fc <= 0.0
        # low_pass_step's coefficient, with its np.exp, once per (dt, cutoff)
        if not lp_pass and (dt, fc) != self._lp_key:
            self._lp_key = (dt, fc)
            self._lp_a = float(1.0 - np.exp(-2.0 * np.pi * float(fc) * max(float(dt), 0.0)))
        # the produced thrust, its lag, the velocity filter and Q lambda (model.wrench) in one compiled call
        c = np.ascontiguousarray
        observer_inputs(thrust, *self._esc_model.tick_args(self._voltage), self._produced, self._lam,
                        (dt / (tc + dt) if tc > 0 else 1.0), first, c(cog.velocity, dtype=float), self._v_obs,
                        c(cog.omega, dtype=float), self._om_obs, 0.0 if lp_pass else self._lp_a, lp_pass,
                        c(model.Q, dtype=float), self._wrench_cmd)
        self._obs_dt += dt
        if self._obs_dt + 1e-9 < 1.0 / self.obs_cfg.rate_hz:
            return
        step_dt, self._obs_dt = self._obs_dt, 0.0
        w_hat = self.observer.update(step_dt, model.mass, model.inertia, self._v_obs, self._om_obs, cog.R,
                                     self._wrench_cmd)
        if self.step_name in ("idle", "open"):    # free of the object: the pre-grasp offset of eq 105
            k = min(1.0, step_dt / PRE_GRASP_AVG_S)
            fz = float(w_hat[2])
            self._fz_free = fz if self._fz_free is None else self._fz_free + k * (fz - self._fz_free)
        alg2 = self._alg2
        if alg2 is None:
            return
        new = alg2.step(self._now, float(w_hat[2]), mass_in_model=self.object_mass)
        if new is not None:
            self.mass_estimate = new
            self.mass_time_s = self._now - self._t_contact
            set_object_mass(model, new)
            self._rebase_torque_observer(new)
            self.object_mass = new
            self._model_changed(model)
        if alg2.done(self._now):
            self._alg2 = None
            self._go("hold")
            self._say(SEVERITY_INFO, f"Grasp: object mass {self.object_mass:.3f} kg (Alg. 2, "
                                     f"{self.mass_time_s or 0.0:.2f} s after contact), holding")

    # ------------------------------------------------------------------ telemetry
    def fill_telemetry(self, tel, frame=None) -> None:
        w = self.observer.w_hat
        tel.ext_force_enu = w[:3].copy()
        tel.ext_torque_flu = w[3:].copy()
        tel.object_mass_est = self.mass_estimate
        tel.grasp_phase = self.phase
        tel.grasp_contact = self.contact
        tel.grasp_contact_force = self.f_c_plan if self.contact else (self.f_c_ref if self.active else 0.0)
        tel.grasp_internal_force_norm = self.f_in_norm.copy()
        tel.grasp_object_mass = self.object_mass
        tel.grasp_tau_planned = self.tau_planned.copy()
        tel.grasp_tau_joint_only = self.tau_joint_only.copy()
        tel.grasp_tau_measured = self.tau_measured.copy()
        objects = frame.objects if frame is not None else None
        if objects:
            tel.grasp_object_position_enu = next(iter(objects.values())).position


__all__ = ["GraspSequence", "OPEN_POSE", "closing_and_sensing_joints", "end_effector_gap", "PHASE_IDLE",
           "PHASE_APPROACH", "PHASE_CONTACT", "PHASE_HOLD", "PHASE_RELEASE"]
