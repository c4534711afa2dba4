"""Controller: the model snapshot, pose control and allocation of one tick, wired to the parameter registry.

Per tick: `update_model` (measured joints and gimbal angles -> CoG state), `step` (pose control -> allocation).
Two njit calls per tick (the model; tick_kernel's observer, pose control and allocation); the rest is the Python of
what changes (a mode, a payload, a degraded module).
"""
from __future__ import annotations

import math

import numpy as np

from flightstack.model.controllability import (
    fixed_roll_force_generators,
    fixed_roll_torque_generators,
    free_force_generators,
    free_torque_generators,
    guaranteed_min_force,
    guaranteed_min_torque,
)
from flightstack.model.momentum import joint_momentum_matrix, joint_reaction_torque
from flightstack.model.robot_model import RobotModel
from flightstack.model.snapshot_kernel import cog_state_into, cog_state_still
from params.frames import rot_from_rpy
from params.robot_description import RobotDescription

from . import pose_control as pc, tick_kernel as tk, two_stage as ts
from .allocation import apply_limits, wrench_residual
from .cog_offset import CogOffsetTracker, offset_torque
from .degraded import capped_allocation, kin_rot
from .external import ExternalWrench, external_feedforward
from .gain_scaling import attitude_bandwidth_scale, joint_mode_frequencies, scale_attitude_gains
from .joint_load import tick_joint_rows
from .pose_feasibility import gimbal_limits
from .tick_io import CogState, ControlOutput, Targets, allocation_config, pose_gains
from .torque_observer import TorqueObserver
from .two_stage import (
    INFO_SATURATED,
    METHOD_CONVENTIONAL,
    N_INFO,
    N_SING,
)

JOINT_RESCALE_RAD = 0.02      # the attitude gains follow the pose when a joint has moved this far
_NO_RATES = np.zeros(0)       # cog_state without joint rates: the joints are still


class Controller:
    """Splitted pose control + two-stage allocation (or the conventional method), from the registry's values."""

    def __init__(self, desc: RobotDescription, registry):
        self.desc = desc
        self.registry = registry
        self.model = RobotModel(desc)
        n = self.n = desc.n_links
        self._free_minima_key, self._free_minima = None, (math.inf, math.inf)
        self.int_pos = np.zeros(3)
        self.int_att = np.zeros(3)
        self.f_ex_world = np.zeros(3)      # sum of the modelled external forces (world), eq 25
        self.tau_ff = np.zeros(3)          # eq 29 feed-forward ({CoG})
        self.f_ex_cog = np.zeros(3)        # sum of the external forces in {CoG} (for d p_ex / d(phi, theta))
        self.external: list[ExternalWrench] = []
        self.f_in = np.zeros((n, 3))       # internal vectored forces per rotor, link frames (eqs 70-74)
        self.sing_state = np.zeros(N_SING)
        self.dt = 0.01
        self.roll_lo, self.roll_hi, self.pitch_lo, self.pitch_hi = gimbal_limits(desc)
        self._phi_cmd = np.zeros(n)
        self._theta_cmd = np.zeros(n)
        self._params_version = -1
        self._body_rpy, self._R_body = (0.0, 0.0, 0.0), np.eye(3)
        self._rate_model = None
        # per-module thrust upper bound (N): below the rotor's thrust_max while the failsafe treats a module as
        # degraded (or 0: lost); the allocation then re-solves with the bounds (control/degraded.py)
        self.module_cap = np.full(n, float(desc.rotor.thrust_max))
        self.effectiveness = np.ones(n)
        self.collective_fraction = 1.0     # < 1: the degraded allocation gave up this much of the lift
        self.torque_short = False          # the torque asked was beyond the rotors even without lift
        self._F_prev = None                # last degraded command's link-frame forces (None: not degraded)
        self._Qt = np.zeros((6, 3 * n))
        self.att_gain_scale = 1.0            # attitude-loop frequency factor of the current pose (gain_scaling)
        self.joint_mode_min = math.inf       # slowest joint-compliance mode of the current pose, rad/s
        self._scale_q = None                 # joints at which att_gain_scale was computed
        self._ki_last = np.zeros(3)
        self.torque_observer = TorqueObserver()
        self._tau_cmd = np.zeros(3)          # torque commanded on the previous tick ({CoG})
        self._momentum_model = None          # second snapshot for d/dt of the joint momentum matrix
        self.joint_momentum = np.zeros(3)    # h of the planned joint motion ({CoG}, momentum.py)
        self.joint_reaction = np.zeros(3)    # dh/dt fed forward ({CoG})
        self.cog_tracker = CogOffsetTracker()    # the learned CoG offset carried by the links through a transform
        self.cog_offset_change = np.zeros(3)     # its predicted torque change ({CoG}), a modelled external torque
        self._moved_moment_root = np.zeros(3)    # M' (c' - c_free) of an Alg. 2 update not yet re-based
        self._mass_moved = False                 # _moved_moment_root.any(), kept as a flag (every tick reads it)
        self._no_delta = np.zeros(3)             # the tick kernel's zero vector (no cog-offset change, no h)
        self._scale_q_arr = np.zeros(desc.n_joints)   # joints at which att_gain_scale was computed
        self._learned_since = np.zeros(3)        # the observer's estimate before the newly modelled torque began
        self._unmodelled_fraction = 0.0          # of the newly modelled torque, the share the model still lacks
        self._refresh_params()

    # ------------------------------------------------------------------ parameters
    def _refresh_params(self) -> None:
        if self.registry.version == self._params_version:
            return
        self._params_version = self.registry.version
        self.gains_nominal = pose_gains(self.registry)
        self.gains = self.gains_nominal.copy()
        self._scale_q = None                 # rescale from the new nominal gains
        self.method = int(self.registry.get("CTRL_METHOD"))
        self.tol = float(self.registry.get("ALLOC_TOL"))
        self.iter_max = int(self.registry.get("ALLOC_ITER_MAX"))
        self.cfg = allocation_config(self.registry, self.desc, self.dt)
        self._obs_gain = float(self.registry.get("ATT_TORQUE_OBS_K"))
        self._obs_cog_max = float(self.registry.get("ATT_OBS_COG_MAX"))
        self._joint_reaction_ff = bool(self.registry.get("ATT_JOINT_FF"))
        self._reaction_in_stage2 = bool(self.registry.get("ATT_JOINT_FF_S2"))
        self._cog_track = bool(self.registry.get("ATT_COG_TRACK"))

    def reset_integrators(self) -> None:
        self.int_pos[:] = 0.0
        self.int_att[:] = 0.0
        self.torque_observer.reset()

    def model_mass_moved(self, cog_root_free, learned_since, unmodelled_fraction: float) -> None:
        """Alg. 2 put a grasped object into the model or re-weighed it (sec. 4.3); call after the change with the
        root-frame CoG of the model without the object (`cog_root_free`), the torque observer's estimate before the
        object's torque began (`learned_since`, {CoG}: at the grasp's contact) and the estimated share of the
        object's weight the model still lacks (`unmodelled_fraction` of the object's mass in the model).

        The object's torque, u = M' (c' - c_free) x g (the whole object's weight about the CoG without it: exact for
        any mass at any point), is the model's from the next step on. The observer has meanwhile learned x, the
        part of tau_hat - learned_since along u (in units of u). Model + observer then compensate (1 + x) u against
        a truth of about (1 + unmodelled_fraction) u, so the next step takes the excess, x - unmodelled_fraction
        (between none and all of u), out of the observer: otherwise that copy is compensated twice while the
        observer unlearns it (issue 13: the cylinder's attitude swung through zero, 1.23 s recovery). While the
        model still lags the object (a fast rise: a large unmodelled fraction) the observer's copy is no excess and
        stays; taking it out then, or all of u at each update (model + observer continuous), left the transient to
        the observer's rate and raised the error peak (cylinder 0.134 -> 0.19 rad, box 0.047 -> 0.159 rad)."""
        m = self.model
        self._moved_moment_root[:] = m.mass * (m.cog_root - np.asarray(cog_root_free, float))
        self._mass_moved = bool(self._moved_moment_root.any())
        self._learned_since = np.asarray(learned_since, float).copy()
        self._unmodelled_fraction = max(0.0, float(unmodelled_fraction))

    def _rebase_torque_observer(self, obs, state, k_obs: float, h) -> None:
        """model_mass_moved's re-basing, at the first step after the change (state.R needed for the torque)."""
        m = self.model
        u = offset_torque(m.R_des @ self._moved_moment_root, state.R, 1.0, self.desc.gravity)
        uu = float(u @ u)
        if uu > 0.0:
            learned = float((obs.tau_hat - self._learned_since) @ u) / uu
            excess = min(1.0, max(0.0, learned - self._unmodelled_fraction))
            if excess > 0.0:   # (re-anchored only then: a hold every update would freeze the observer's learning)
                obs.tau_hat -= excess * u
                obs.hold(m.inertia, state.omega, k_obs, h)
        self._moved_moment_root[:] = 0.0
        self._mass_moved = False

    # ------------------------------------------------------------------ external and internal wrenches
    def set_external_wrenches(self, wrenches) -> None:
        """Modelled external wrenches (sec. 3.5.1), compensated by feed-forward from the next tick on."""
        self.external = list(wrenches)
        if not self.external:
            self.f_ex_world = np.zeros(3)
            self.tau_ff = np.zeros(3)
            self.f_ex_cog = np.zeros(3)

    def set_internal_forces(self, f_in_link) -> None:
        """Internal vectored forces per rotor in link frames (sec. 3.5.2, eqs 70-74); zeros to clear."""
        f = np.asarray(f_in_link, dtype=float)
        if f.shape != (self.n, 3) or not np.all(np.isfinite(f)):
            raise ValueError(f"internal forces must be a finite {self.n} x 3 array (one link-frame force per rotor)")
        self.f_in = f.copy()

    # ------------------------------------------------------------------ model
    def update_model(self, q, phi, theta, body_rpy=(0.0, 0.0, 0.0)) -> RobotModel:
        """Snapshot from measured joints and gimbal angles (eqs 19-21); body_rpy is the pose's desired attitude."""
        key = tuple(body_rpy)
        if key != self._body_rpy:
            self._body_rpy, self._R_body = key, rot_from_rpy(*key)
        self.model.update(q, phi, theta, self._R_body)
        return self.model

    def cog_state(self, root_position, root_velocity, R_world_root, omega_root, joint_rates=None) -> CogState:
        """CoG state from the root link state by forward kinematics.

        Without joint_rates the joints are taken as still (the quasi-static assumption of eqs 19-20). With
        joint_rates = (q_dot, phi_dot, theta_dot) the CoG's own motion inside the root frame is added to its
        velocity: while transforming the CoG moves at up to |dc/dq| 0.31 rad/s (~0.1 m/s), which the D term of
        eq 23 would otherwise take for a velocity error. dc/dt is the directional derivative of the model's CoG
        along the rates (one more snapshot, on a second model); rates below 5e-3 rad/s count as still."""
        m = self.model
        v_root = np.asarray(root_velocity, float)
        R = np.asarray(R_world_root, float)
        p_root, w_root = np.asarray(root_position, float), np.asarray(omega_root, float)
        qd = _NO_RATES if joint_rates is None else np.asarray(joint_rates[0], float)
        if (type(qd) is np.ndarray and qd.ndim == 1 and type(v_root) is np.ndarray and type(R) is np.ndarray
                and R.shape == (3, 3)):
            # the common tick in one call: the state with the joints still, and the stillness test
            buf = np.empty(18)
            moving = cog_state_still(p_root, v_root, R, w_root, m.cog_root, m.R_des, qd, buf)
            if not moving:
                return CogState(buf[0:3], buf[3:6], buf[6:15].reshape(3, 3), buf[15:18])
        # plain floats for the stillness test: numpy's any/abs on six values costs more than the kinematics
        if joint_rates is not None and max(map(abs, np.asarray(joint_rates[0], float).tolist()), default=0.0) > 5e-3:
            qd, phid, thetad = (np.asarray(x, float) for x in joint_rates)
            h = 0.01
            if self._rate_model is None or self._rate_model.desc is not m.desc:
                # the same description as the snapshot's, payloads included (a grasped object, sec. 4.3): the
                # difference of two CoGs of different bodies would be a velocity of tens of cm/s per 0.1 kg
                self._rate_model = RobotModel(m.desc)
            self._rate_model.update(m.q + h * qd, m.phi + h * phid, m.theta + h * thetad)
            v_root = v_root + R @ ((self._rate_model.cog_root - m.cog_root) / h)
        out = CogState(np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(3))
        cog_state_into(p_root, v_root, R, w_root, m.cog_root, m.R_des, out.position, out.velocity, out.R, out.omega)
        return out

    # ------------------------------------------------------------------ control
    def step(self, state: CogState, targets: Targets, dt: float, integrate: bool = True,
             phi_guess=None, theta_guess=None) -> ControlOutput:
        """Pose control (eqs 40-44 / 23-29) then allocation (sections 3.3 / eqs 31-32) for one tick."""
        if dt != self.dt:
            self.dt = float(dt)
            self._params_version = -1
        self._refresh_params()
        m = self.model
        a = m.arrays
        self._rescale_attitude_gains()
        if self.external:
            self.f_ex_world, self.tau_ff, self.f_ex_cog = external_feedforward(m, state.R, self.external)
        w_des = np.zeros(6)
        w_tr = np.zeros(6)
        err = np.zeros(6)
        # the reference's acceleration enters eq 25's feed-forward beside gravity (m r_des'' - f_ex: not a D term,
        # so in w_tr too, and not clipped by the feedback's acceleration limits)
        acc = targets.acceleration
        f_ff = self.f_ex_world if not (acc[0] or acc[1] or acc[2]) else self.f_ex_world - m.mass * acc
        tau_ff = self.tau_ff
        h = self._joint_motion(targets)
        if h is not None:
            tau_ff = tau_ff + self.joint_reaction
        k_obs = self._obs_gain * self.att_gain_scale    # as much slower as the attitude loop (gain_scaling)
        obs = self.torque_observer
        obs_mode, delta, cog_torque = tk.OBS_NONE, self._no_delta, 0.0
        if k_obs > 0.0 and targets.in_air:
            # off the ground: learn the unmodelled torque and cancel it (torque_observer), also while the joints
            # move (the torque of a CoG offset turns with the links; the links' own momentum h is in the balance),
            # on every chain: on a compliant one (attitude gains scaled, gain_scaling) forgetting it while the
            # joints moved left the CoG offset's torque to the slowed P term for the whole transform (six-link,
            # realistic seeds 0-3: roll RMS 0.026-0.136 rad; learning: 0.009-0.017, docs/six_link.md).
            # Held while the integrators are frozen (allocation saturated); reset on the ground (the floor)
            if self._mass_moved:   # the model took over this torque (model_mass_moved)
                self._rebase_torque_observer(obs, state, k_obs, h)
            delta = self._track_cog_offset(targets, state)
            if not integrate:
                obs.hold(m.inertia, state.omega, k_obs, h)
                tau_ff = tau_ff - obs.tau_hat - delta
            else:
                # the observer's step runs in the tick kernel, clamped to I_MAX_ATT times the inertia's diagonal,
                # roll and pitch at least the torque of a CoG offset: it gives m g d about roll/pitch whatever the
                # inertia (20 % heavier, 3 cm off: 2.7 Nm on the quad, above its 10 rad/s^2 I clamp of 2.74 Nm once
                # the per-link spread adds to it).
                # The modelled external torque (-tau_ff, eq 29) is known: the observer learns only what is not
                # modelled, else it learns the modelled torque too and the pair compensates it twice (issue 14:
                # a plate's 3.5 N friction below the CoG tilted the robot 0.1 rad the wrong way); the predicted
                # change of the CoG offset's torque (delta) is modelled too: learned is what it misses
                obs_mode = tk.OBS_UPDATE
                cog_torque = self._obs_cog_max * m.mass * self.desc.gravity
        else:
            obs.reset()
            self._moved_moment_root[:] = 0.0
            self._mass_moved = False
            self.cog_tracker.reset()
            self.cog_offset_change[:] = 0.0
        n = self.n
        lam, phi, theta = np.zeros(n), np.zeros(n), np.zeros(n)
        lam_tr, theta_tr = np.zeros(n), np.zeros(n)
        info = np.zeros(N_INFO)
        post = tk.control_tick(
            obs_mode, k_obs, cog_torque, self._tau_cmd, self.tau_ff, delta, self._no_delta if h is None else h,
            h is not None, obs.anchored, obs.tau_hat, obs._p, obs._l0, self.gains, m.mass, m.inertia,
            self.desc.gravity, state.position, state.velocity, state.R, state.omega, targets.position,
            targets.velocity, targets.R, targets.omega, f_ff, tau_ff, self.int_pos, self.int_att, float(dt),
            bool(integrate), w_des, w_tr, err, self.method, self.f_ex_cog, m.cog_root, m.link_R_root, m.link_o_root,
            m.s_fixed, a.total_mass, a.gimbal, m.R_des,
            self._phi_cmd if phi_guess is None else np.asarray(phi_guess, float),
            self._theta_cmd if theta_guess is None else np.asarray(theta_guess, float), self.f_in, self.cfg,
            self.roll_lo, self.roll_hi, self.pitch_lo, self.pitch_hi, self.sing_state, self.module_cap, lam, phi,
            theta, lam_tr, theta_tr, info, tick_joint_rows(m, self.cfg, ts.CFG_S2_JOINT), self.joint_reaction,
            h is not None and self._reaction_in_stage2 and self.method == ts.METHOD_PROPOSED)
        if obs_mode == tk.OBS_UPDATE:
            obs.anchored = True
        self.collective_fraction = 1.0     # this tick's: lower only where _attitude_first gives up lift
        self.torque_short = False          # this tick's: no lift fraction fitted the torque (_attitude_first)
        if post == 1:       # a degraded module
            self._degraded(w_des, lam, phi, theta, info)
        elif post == 2:     # a healthy rotor clipped at thrust_max
            self._thrust_capped(w_des, lam, phi, theta, info)
        self._phi_cmd = phi
        self._theta_cmd = theta
        return ControlOutput(lam, phi, theta, lam_tr, theta_tr, w_des, w_tr, err, info)

    def _joint_motion(self, targets: Targets):
        """The planned joint motion's angular momentum h and its reaction dh/dt ({CoG}, momentum.py) into
        joint_momentum / joint_reaction; returns h (None when no joint trajectory is under way or the feed-forward
        is off: the quasi-static model alone). Holding the root still while the links swing takes dh/dt from the
        rotors, and the torque observer's momentum balance must count h too (else it learns -dh/dt as a
        disturbance and cancels the feed-forward, one observer time constant late)."""
        rate, acc = targets.joint_rate, targets.joint_acc
        m = self.model
        # on every chain: on a compliant one (gain_scaling) the joints swing on their servos' compliance about the
        # plan, but without the planned reaction (and h in the observer's balance) the observer learns -dh/dt
        # (six-link, realistic seeds 0-3, with the observer learning: roll RMS 0.009-0.017 rad with it, docs/six_link.md)
        if (not self._joint_reaction_ff or rate is None or acc is None or targets.joints_still
                or len(rate) != m.q.size or m.q.size == 0):
            self.joint_momentum[:] = 0.0
            self.joint_reaction[:] = 0.0
            return None
        rate, acc = np.asarray(rate, float), np.asarray(acc, float)
        if self._momentum_model is None or self._momentum_model.desc is not m.desc:
            self._momentum_model = RobotModel(m.desc)     # payloads included, as the snapshot's
        A = joint_momentum_matrix(m)
        self.joint_momentum[:] = m.R_des @ (A @ rate)
        self.joint_reaction[:] = m.R_des @ joint_reaction_torque(m, self._momentum_model, rate, acc, A=A)
        return self.joint_momentum

    def _track_cog_offset(self, targets: Targets, state: CogState) -> np.ndarray:
        """While a joint trajectory runs, the torque change of the learned CoG offset carried by the links
        (cog_offset.py), anchored at the trajectory's first tick; at its end the change is folded into the
        observer's estimate (the offset at the new pose is then the observer's constant again). {CoG}."""
        tracker, m, g = self.cog_tracker, self.model, self.desc.gravity
        moving = self._cog_track and targets.joint_rate is not None and not targets.joints_still
        if moving and not tracker.active:
            tracker.anchor(m, self.torque_observer.tau_hat, state.R, g)
        elif not moving and tracker.active:
            self.torque_observer.tau_hat += self.cog_offset_change
            self.torque_observer.hold(m.inertia, state.omega, self._obs_gain * self.att_gain_scale)
            tracker.release()
        self.cog_offset_change[:] = tracker.change(m, state.R, g) if tracker.active else 0.0
        return self.cog_offset_change

    def set_module_effectiveness(self, fraction) -> None:
        """Estimated thrust fraction per module (1 healthy, 0 lost; the thrust-loss failsafe's estimate): the
        allocation bounds a module's real thrust by fraction * thrust_max and commands real thrust / fraction."""
        r = np.asarray(fraction, dtype=float)
        if r.shape != (self.n,) or not np.all(np.isfinite(r)):
            raise ValueError(f"module effectiveness must be {self.n} finite values")
        self.effectiveness = np.clip(r, 0.0, 1.0)
        self.module_cap[:] = self.effectiveness * self.desc.rotor.thrust_max
        self._F_prev = None

    def _degraded(self, w_des, lam, phi, theta, info) -> None:
        """Re-solve the tick's allocation with the degraded modules' bounds (stage-1 vectored forces, eqs 48-53,
        on the snapshot's Q~), then turn real thrust into command (/ fraction; a lost module gets none); the
        limits and the reported residual are those of the re-solved command."""
        from flightstack.model import kinematics as kin
        m = self.model
        kin.vectored_force_matrix(m.R_des, m.link_R_root, m.rotor_p_root, m.cog_root, self._Qt)
        hold = self.cfg[ts.CFG_THRUST_MIN]
        # from the last degraded command, or on the first degraded tick from the nominal allocation without what
        # the degraded modules cannot give
        F0 = self._F_prev if self._F_prev is not None else self._forces(
            np.minimum(lam * self.effectiveness, self.module_cap), phi, theta)
        lift_short = not capped_allocation(self._Qt, w_des, self.module_cap, lam, phi, theta, hold, F0)
        if lift_short:
            self._attitude_first(w_des, lam, phi, theta, hold, F0)
        real = lam.copy()
        r = self.effectiveness
        for i in range(self.n):
            lam[i] = lam[i] / r[i] if r[i] > 1e-3 else 0.0
        clipped = apply_limits(lam, phi, theta, self.cfg[ts.CFG_THRUST_MIN], self.cfg[ts.CFG_THRUST_MAX],
                               self.roll_lo, self.roll_hi, self.pitch_lo, self.pitch_hi)
        for i in range(self.n):
            if r[i] <= 1e-3:
                lam[i] = 0.0          # a lost module: its fans off (thrust_min does not apply)
            real[i] = lam[i] * r[i]
        info[ts.INFO_SATURATED] = 1.0 if clipped else info[ts.INFO_SATURATED]
        # the real link-frame forces of this command: the next tick's solve changes them as little as it can
        self._F_prev = self._forces(real, phi, theta)
        if lift_short:
            self._report_lift(w_des, self._F_prev)
        a = m.arrays
        info[ts.INFO_RESIDUAL] = wrench_residual(w_des, self.f_ex_cog, m.cog_root, m.link_R_root, m.link_o_root,
                                                 m.s_fixed, a.total_mass, a.gimbal, m.R_des, real, phi, theta)

    def _thrust_capped(self, w_des, lam, phi, theta, info) -> None:
        """A rotor clipped at thrust_max by a healthy robot (a heavy robot, a CoG far off its model): clipping alone
        drops the wrench that rotor was to give (the torque of a CoG offset, at takeoff the lift too) and the
        saturation flag then freezes the integrators that would learn it. Instead the clipped rotors stay at the bound
        and the others take the rest (capped_allocation: the smallest change from the clipped command, so the
        command is continuous where the saturation begins and ends). The flag stays set only when the re-solve
        cannot meet w_des within the limits either (then lift is given up before attitude, as when degraded)."""
        from flightstack.model import kinematics as kin
        m = self.model
        kin.vectored_force_matrix(m.R_des, m.link_R_root, m.rotor_p_root, m.cog_root, self._Qt)
        hold = self.cfg[ts.CFG_THRUST_MIN]
        F0 = self._forces(lam, phi, theta)
        exact = capped_allocation(self._Qt, w_des, self.module_cap, lam, phi, theta, hold, F0)
        if not exact:
            self._attitude_first(w_des, lam, phi, theta, hold, F0)
        cap = self.cfg[ts.CFG_THRUST_MAX]
        for i in range(self.n):       # a rotor fixed at the bound comes back as |f| = cap (1 + 1e-16): not a clip
            if cap < lam[i] <= cap * (1.0 + 1e-9):
                lam[i] = cap
        clipped = apply_limits(lam, phi, theta, self.cfg[ts.CFG_THRUST_MIN], self.cfg[ts.CFG_THRUST_MAX],
                               self.roll_lo, self.roll_hi, self.pitch_lo, self.pitch_hi)
        if not exact:
            self._report_lift(w_des, self._forces(lam, phi, theta))
        a = m.arrays
        info[ts.INFO_RESIDUAL] = wrench_residual(w_des, self.f_ex_cog, m.cog_root, m.link_R_root, m.link_o_root,
                                                 m.s_fixed, a.total_mass, a.gimbal, m.R_des, lam, phi, theta)
        # BRANCH_SATURATED keeps the record that the two-stage command hit the bound; INFO_SATURATED is the final one
        info[INFO_SATURATED] = 1.0 if (clipped or not exact) else 0.0

    def _report_lift(self, w_des, forces) -> None:
        """collective_fraction: the {CoG} z force the final command gives (link-frame forces through Q~, eqs 48-49)
        per the z force asked, in [0, 1]. The bisection's own fraction is not it when no fraction fit (the torque
        asked is beyond the rotors even without lift: the command is then the unsolved one, whose lift is not 0)."""
        if w_des[2] > 1e-9:
            self.collective_fraction = min(1.0, max(0.0, float(self._Qt[2] @ forces) / float(w_des[2])))

    def _forces(self, lam, phi, theta) -> np.ndarray:
        """Link-frame vectored forces lambda R_x(phi) R_y(theta) e_z of every rotor (eq 51), stacked (3N)."""
        return np.concatenate([lam[i] * kin_rot(phi[i], theta[i])[:, 2] for i in range(self.n)])

    def _attitude_first(self, w_des, lam, phi, theta, hold: float, F0, steps: int = 12) -> None:
        """The remaining modules cannot give w_des within their bounds: keep the torque and the horizontal force
        and give up collective thrust, the largest fraction s of the {CoG} z force that still fits (bisection).
        The robot then descends level at the most lift it has instead of flipping."""
        lo, hi = 0.0, 1.0
        w = np.array(w_des, dtype=float)
        trial = (lam.copy(), phi.copy(), theta.copy())
        best = None
        for _ in range(steps):
            s = 0.5 * (lo + hi)
            w[2] = s * w_des[2]
            t = (lam.copy(), phi.copy(), theta.copy())
            if capped_allocation(self._Qt, w, self.module_cap, *t, hold, F0):
                lo, best = s, t
            else:
                hi = s
        # (the callers report the lift: _report_lift); none fitted: the torque asked is beyond the rotors even
        # without lift, and the unsolved command goes out
        lam[:], phi[:], theta[:] = best if best is not None else trial
        self.torque_short = best is None

    def _rescale_attitude_gains(self) -> None:
        """Attitude gains for the current pose: the loop's natural frequency at most 1/ATT_MODE_RATIO of the
        slowest joint-compliance mode (gain_scaling). Recomputed when a joint has moved by JOINT_RESCALE_RAD."""
        q = self.model.q
        if self._scale_q is not None and not tk.joints_moved(q, self._scale_q_arr, JOINT_RESCALE_RAD):
            return    # (a NaN joint rescales, as np.max's NaN did)
        self._scale_q = q.tolist()
        self._scale_q_arr[:] = q
        g0, g = self.gains_nominal, self.gains
        ratio = float(self.registry.get("ATT_MODE_RATIO"))
        modes = joint_mode_frequencies(self.model, self.desc.joint_servo.kp) if self.n > 1 else np.zeros(0)
        self.joint_mode_min = float(modes.min()) if modes.size else math.inf
        s = attitude_bandwidth_scale(g0[pc.KP_ATT:pc.KP_ATT + 3], self.joint_mode_min, ratio)
        self.att_gain_scale = s
        kp, ki, kd = scale_attitude_gains(g0[pc.KP_ATT:pc.KP_ATT + 3], g0[pc.KI_ATT:pc.KI_ATT + 3],
                                          g0[pc.KD_ATT:pc.KD_ATT + 3], s)
        g[pc.KP_ATT:pc.KP_ATT + 3], g[pc.KI_ATT:pc.KI_ATT + 3], g[pc.KD_ATT:pc.KD_ATT + 3] = kp, ki, kd
        # the stored attitude integral keeps its contribution K_i * int (no bump when the scale changes)
        for k in range(3):
            if g[pc.KI_ATT + k] > 0.0 and self._ki_last[k] > 0.0:
                self.int_att[k] *= self._ki_last[k] / g[pc.KI_ATT + k]
        self._ki_last = g[pc.KI_ATT:pc.KI_ATT + 3].copy()

    # ------------------------------------------------------------------ status
    def free_minima(self) -> tuple[float, float]:
        """(f_min, tau_min) of the pose with free gimbal angles (eqs 77-81); recomputed only when the rotor
        positions ({CoG}) have changed since the last call."""
        m = self.model
        key = m.rotor_p.tobytes()
        if self._free_minima_key != key:
            self._free_minima_key = key
            self._free_minima = (float(guaranteed_min_force(free_force_generators(m.n))),
                                 float(guaranteed_min_torque(free_torque_generators(m.rotor_p))))
        return self._free_minima

    def controllability(self, phi=None, theta=None) -> tuple[float, float, float, float]:
        """(f_min, tau_min) with free angles and (f'_min, tau'_min) with the rolls at phi (default: last command)."""
        m = self.model
        phi = self._phi_cmd if phi is None else phi
        theta = self._theta_cmd if theta is None else theta
        return (*self.free_minima(),
                float(guaranteed_min_force(fixed_roll_force_generators(m.link_R, phi, theta))),
                float(guaranteed_min_torque(fixed_roll_torque_generators(m.link_R, m.rotor_p, phi))))

    @property
    def is_conventional(self) -> bool:
        return self.method == METHOD_CONVENTIONAL
