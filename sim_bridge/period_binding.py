"""The Python side of the period kernel (sim_bridge/period_kernel.py): `PeriodKernel` binds the kernel's buffers
to one simulator and runs a period through it. No compiled code here (numba's cache is per source file: the
kernel and all its compiled helpers stay in one file).
"""
from __future__ import annotations

import math

import mujoco
import numba
import numpy as np

from sim_bridge import period_kernel as K
from sim_bridge.link_types import PoseSample, WireGroundTruth, WireImuSample, WireServoStates, fast_constructor
from sim_bridge.mj_guard import guarded_call_address, last_error
from sim_bridge.period_kernel import F_SECTIONS, I_SECTIONS, MOCAP_HEAD, N_SCALARS, esc_tables, mj_addresses, run_period
from sim_bridge.sensors import _S

_imu_sample, _pose_sample, _new_truth, _new_servo_states = (
    fast_constructor(c) for c in (WireImuSample, PoseSample, WireGroundTruth, WireServoStates))


class PeriodKernel:
    """The Simulator's period (`Simulator._run_physics`, realistic profile, MuJoCo) through `run_period`: binds
    its buffers once (F and I: the constants, the state it keeps between periods, room for every per-period
    input and output; `Simulator._rows` becomes a view of F; mjData's arrays and the random streams by address),
    per period writes what changed into them (the command, the torque-enable mask, the battery voltage; the
    world's fault state when an event or reset changed it) and turns the kernel's samples into what the Python
    path produces (IMU samples, servo captures, mocap samples), in the same order. The kernel draws the thrust,
    IMU and mocap noise itself from the simulator's numpy Generators (numpy's algorithms, the same streams in the
    same order as the Python path: its oracle, tests/test_period_kernel.py)."""

    def __init__(self, sim):
        b = sim.backend
        d = b.d
        self.b = b
        self._arrays = (d.ctrl, d.qpos, d.qvel, d.qacc, d.actuator_force, d.subtree_com, d.subtree_linvel)
        ns = self.ns = len(b.servo_act)
        nf, n_sub, nu = b.n_fans, sim.n_sub, b.nu
        self.n_objects = n_obj = len(b.object_names)
        self.mocap_cfg = sim.cfg.sensors
        max_imu = n_sub // sim.imu_steps + 1  # sample instants in n_sub consecutive steps, at most
        max_moc = n_sub // sim.mocap_steps + 1
        ro = sim.readout
        cap = int(ro.max_latency / (sim.imu_steps * sim.dt)) + 8  # > the at most latency / IMU period + 3 kept
        esc = sim.esc_curve
        tr = sim.servos
        # ServoTrajectory.receive keeps the targets newer than max delay + period and one before: at most one a
        # period (step() receives once)
        hcap = int(tr.max_delay / tr.period) + 4
        volts, pwm, xs, rpoly, rdpoly, c0 = esc_tables(esc.map)
        layout = np.array([b.root_qadr, b.root_vadr, nf, ns, *b.fan_act, *b.servo_qadr, *b.servo_act, b.root_body,
                           n_obj, *b.object_qadr], dtype=np.int64)
        sizes = {"out_imu": 7 * max_imu, "out_servo": 2 * ns * max_imu,
                 "out_mocap": max_moc * (MOCAP_HEAD + 7 * (1 + n_obj)), "truth": 17, "duty": nf,
                 "scalars": N_SCALARS, "filtered": 6, "bias": 6, "phase": nf, "vib_dir": 3 * nf, "ring_t": cap,
                 "ring_a": cap * ns, "ring_q": cap * ns, "ring_times": 3, "prev_counts": ns, "prev_vel": ns,
                 "servo_const": 6 * ns, "imu_const": 38, "volts": volts.size, "sorted_volts": volts.size,
                 "pwm": pwm.size, "xs": xs.size, "rpoly": rpoly.size, "rdpoly": rdpoly.size, "c0": c0.size,
                 "factor": nf, "fan_scale": nf, "stuck": ns, "thrust": nf, "counts": -(-2 * ns // 4), "velocity": ns,
                 "error": -(-ns // 8), "servo_cmd": ns, "enabled": ns, "servo_zero": ns, "servo_scale": ns, "range_lo": ns,
                 "range_hi": ns, "stuck_angle": ns, "init_target": ns, "delay": ns, "slew": n_sub * ns,
                 "hist_t": hcap, "hist_v": hcap * ns, "setpoint": ns, "rows": n_sub * nu}
        isizes = {"layout": layout.size, "ring_state": 5, "hist_state": 2}
        foff = np.cumsum([0] + [sizes[n] for n in F_SECTIONS])
        self.F = F = np.zeros(int(foff[-1]))
        self.f = {n: F[foff[k]:foff[k + 1]] for k, n in enumerate(F_SECTIONS)}
        head = K._H_FOFF + len(F_SECTIONS) + len(I_SECTIONS)
        ioff = head + np.cumsum([0] + [isizes[n] for n in I_SECTIONS])
        self.I = I = np.zeros(int(ioff[-1]), dtype=np.int64)
        self.i = {n: I[ioff[k]:ioff[k + 1]] for k, n in enumerate(I_SECTIONS)}
        I[K._H_MJ:K._H_MJ + 5] = mj_addresses()
        I[K._H_M], I[K._H_D], I[K._H_GUARD] = b.m._address, d._address, guarded_call_address()
        I[K._H_ARR:K._H_ARR + 7] = [a.ctypes.data for a in self._arrays]
        I[K._H_NU], I[K._H_NQ], I[K._H_NV], I[K._H_NBODY] = nu, b.m.nq, b.m.nv, b.m.nbody
        for h, v in ((K._H_INTERP, esc.kernel_mode), (K._H_NF, nf), (K._H_NS, ns), (K._H_NOBJ, n_obj),
                     (K._H_CAP, cap), (K._H_NTAB, pwm.shape[0]), (K._H_WIDTH, pwm.shape[1]),
                     (K._H_PP, rpoly.shape[1]), (K._H_HCAP, hcap), (K._H_IMU_STEPS, sim.imu_steps),
                     (K._H_MOCAP_STEPS, sim.mocap_steps), (K._H_NSUB, n_sub), (K._H_MAX_IMU, max_imu),
                     (K._H_MAX_MOC, max_moc)):
            I[h] = v
        I[K._H_FOFF:K._H_FOFF + len(F_SECTIONS)] = foff[:-1]
        I[K._H_FOFF + len(F_SECTIONS):head] = ioff[:-1]
        f = self.f
        self.sc = f["scalars"]
        self.i["layout"][:] = layout
        for n, v in (("volts", volts), ("sorted_volts", np.array(esc.volts, dtype=float)), ("pwm", pwm),
                     ("xs", xs), ("rpoly", rpoly), ("rdpoly", rdpoly), ("c0", c0), ("factor", esc.factor)):
            f[n][:] = np.ravel(v)
        self.sc[:9] = (0.0, float(sim.cfg.thrust_noise), sim.density_ratio, float(esc.map.esc.duty_idle),
                       float(esc.map.esc.duty_max), 0.0, tr.max_delay, tr.period, tr.dt)
        for n, v in (("servo_zero", sim.scales.zero), ("servo_scale", sim.scales.scale), ("range_lo", sim._range_lo),
                     ("range_hi", sim._range_hi), ("delay", tr.delay), ("slew", tr.slew)):
            f[n][:] = np.ravel(v)
        self.hist_v = f["hist_v"].reshape(hcap, ns)
        self._servo_times = None
        f["ring_times"][:] = (sim.dt, ro.max_latency, 0.0)
        f["servo_const"][:] = np.ravel([ro.count_scale, ro.lsb, sim._report_scale[:ns], sim._report_scale[ns:],
                                        sim._report_zero[:ns], sim._overload_torque])
        self.ring_a, self.ring_q = f["ring_a"].reshape(cap, ns), f["ring_q"].reshape(cap, ns)
        self.ring_state = self.i["ring_state"]
        # the period's control rows: the kernel's fan columns, the servo setpoints Simulator.step writes
        # (what step() wrote there already, when the kernel is built inside the first period)
        f["rows"][:] = np.ravel(sim._rows)
        sim._rows = f["rows"].reshape(n_sub, nu)
        sim._row_views = list(sim._rows)
        # the servo report's counts (int16) and errors (uint8) as the kernel writes them: int16 / uint8 views of
        # their F sections (sized in float64 words), copied per frame without a cast
        self._truth, self._velocity = f["truth"], f["velocity"]
        self._counts, self._error = f["counts"].view(np.int16)[:2 * ns], f["error"].view(np.uint8)[:ns]
        self.out_imu = f["out_imu"].reshape(max_imu, 7)
        self.out_mocap = f["out_mocap"].reshape(max_moc, MOCAP_HEAD + 7 * (1 + n_obj))
        self._imu = self._mocap = self._rng_thrust = None
        self._world_rev = None
        self._cmd = self._enabled = None
        self._armed = False
        self._check_arrays()
        # compiled (or loaded from numba's cache) here, not inside the first period: with a cold cache (a fresh
        # install, an edit of the kernel) that takes 20-60 s, and a flight stack that has its first frame then
        # gives up after its frame timeout (30 s; the sensor-link failsafe stopped a plate flight at t=0)
        run_period.compile((numba.typeof(self.F), numba.typeof(self.I)))

    def _check_arrays(self) -> None:
        """mjData's arrays, bound by address: C-contiguous float64 (the kernel's carray views assume it)."""
        for a in self._arrays:
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise RuntimeError("mjData arrays must be C-contiguous float64")

    def _bind_models(self, sim) -> None:
        """The IMU model's state into F (its arrays become F's views: the kernel updates them in place), its
        constants, and the three random streams' addresses, when reset() made new models."""
        f, I = self.f, self.I
        imu, mocap = sim.imu, sim.mocap
        if imu.filtered is None:  # reset() samples the IMU at t = 0 in Python, so the filter state exists
            raise RuntimeError("the IMU filter has no state yet (reset() takes the first sample)")
        for name in ("filtered", "bias", "phase"):
            f[name][:] = getattr(imu, name)
            setattr(imu, name, f[name])
        f["vib_dir"][:] = np.ravel(imu.vib_dir)
        for h, rng in ((K._H_RNG_THRUST, sim.rng_thrust), (K._H_RNG_IMU, imu.rng), (K._H_RNG_MOCAP, mocap.rng)):
            I[h:h + 4] = K.generator_addresses(rng)
        # the Generators stay referenced here while the kernel uses their state by address
        self._imu, self._mocap, self._rng_thrust = imu, mocap, sim.rng_thrust
        I[K._H_JITTER], I[K._H_ON_ARRIVAL] = mocap.jitter_mean > 0.0, mocap.stamp_on_arrival
        mc = mocap.cfg
        self.sc[K._S_MOC_LAT], self.sc[K._S_MOC_JITTER] = mc.mocap_latency, mocap.jitter_mean
        self.sc[K._S_MOC_LOSS] = mc.mocap_dropout_prob
        self._world_rev = None

    def _bind_world(self, sim) -> None:
        """The fault state events and reset() change (Simulator._world_rev counts the changes): rotor loss, stuck
        servos, noise scale, the IMU and mocap dropouts, extra mocap latency."""
        f, b, imu, mc, sc = self.f, self.b, sim.imu, self.mocap_cfg, self.sc
        f["fan_scale"][:] = sim.fan_scale
        f["stuck"][:] = sim.stuck
        f["stuck_angle"][:] = sim.stuck_angle
        self.ring_state[4] = sim._any_stuck
        f["imu_const"][:] = (*b.gravity_t, *b.fc_pos_t, *imu._alpha_t, *imu._sigma_t, *imu._rw_t, imu.f_max,
                             1.0 / imu.fan_fmax, imu._two_pi_dt, imu._amp_per_hz, imu.gyro_vib_ratio,
                             imu._inv_fa2, imu._inv_fg2, sim.noise_scale, _S, *b.mocap_pos_t,
                             mc.mocap_position_noise, mc.mocap_attitude_noise)
        sc[K._S_IMU_OFF], sc[K._S_MOC_OFF] = sim.imu_dropout_until, sim.mocap.dropout_until
        sc[K._S_MOC_EXTRA] = sim.mocap.extra_latency
        self._world_rev = sim._world_rev

    def _take_servos(self, sim) -> None:
        """Move the servo trajectory's state (reset() makes it anew) into the kernel's target history."""
        tr = sim.servos
        n = len(tr.times)
        if n > len(self.f["hist_t"]):
            raise RuntimeError("servo target history too small")
        f = self.f
        for k, (t, v) in enumerate(zip(tr.times, tr.targets)):
            f["hist_t"][k], self.hist_v[k] = t, v
        self.i["hist_state"][:] = (0, n)
        f["setpoint"][:] = tr.setpoint
        f["init_target"][:] = sim.initial_targets
        self._servo_times = tr.times

    def _take_readout(self, ro) -> None:
        """Move the Python readout's samples and previous read (reset() fills them) into the kernel's ring."""
        n = len(ro.samples)
        f = self.f
        if n > len(f["ring_t"]):
            raise RuntimeError("servo readout ring buffer too small")
        for k, (t, a, q) in enumerate(ro.samples):
            f["ring_t"][k], self.ring_a[k], self.ring_q[k] = t, a, q
        st = self.ring_state
        st[0], st[1], st[2] = 0, n, ro.prev is not None
        if ro.prev is not None:
            f["ring_times"][2], f["prev_counts"][:], f["prev_vel"][:] = ro.prev
        ro.samples, ro.prev = [], None

    def run(self, sim, s0: int, enabled: np.ndarray) -> None:
        """One period from physics step s0 with the servos' torque-enable mask (`Simulator._servo_mask`)."""
        if sim.readout.samples:
            self._take_readout(sim.readout)
        if sim.servos.times is not self._servo_times:
            self._take_servos(sim)
        mocap = sim.mocap
        if sim.imu is not self._imu or mocap is not self._mocap or sim.rng_thrust is not self._rng_thrust:
            self._bind_models(sim)
        if sim._world_rev != self._world_rev:
            self._bind_world(sim)
        f, I, sc = self.f, self.I, self.sc
        cmd = sim.command
        # a command is copied once: the codec's (validated, its arrays read-only: `_valid_for`) cannot change
        if cmd is not self._cmd or (cmd is not None and not cmd._valid_for):
            if cmd is not None:
                f["servo_cmd"][:] = cmd.servo_target
                f["duty"][:] = cmd.esc_duty
            I[K._H_HAS_CMD] = cmd is not None
            I[K._H_ARMED] = self._armed = cmd is not None and cmd.armed
            self._cmd = cmd
        if enabled is not self._enabled:
            f["enabled"][:] = enabled
            self._enabled = enabled
        sc[K._S_S0] = s0
        if self._armed:
            voltage = sim.battery.voltage
            if not math.isfinite(voltage) or voltage <= 0:
                raise ValueError(f"battery voltage must be positive and finite, got {voltage!r}")
            sc[K._S_VOLT] = voltage
        pending = mocap.pending
        sc[K._S_LAST] = pending[-1][0] if pending else -math.inf
        counts = run_period(self.F, I)
        if counts < 0:
            sim.step_count = s0 + int(I[K._H_ERROR])
            raise mujoco.FatalError(last_error())
        sim.step_count = s1 = s0 + sim.n_sub
        # the next frame's ground truth and servo report, made here (Simulator._truth's and _servo_states' objects
        # at the frame's time, the same expression as Simulator.time), and the sum of fan F^1.5 for the battery
        t = s1 * sim.dt
        x = self._truth.tolist()
        report = self._counts.copy()  # the frame's arrays, its own (a frame is kept by its receiver)
        ns = self.ns
        sim._kernel_frame = (x[16], _new_truth(t, (x[0], x[1], x[2]), (x[3], x[4], x[5], x[6]), (x[7], x[8], x[9]),
                                               (x[10], x[11], x[12]), (x[13], x[14], x[15])),
                             _new_servo_states(t, report[:ns], self._velocity.copy(), report[ns:],
                                               self._error.copy()))
        n_imu, n_moc = counts & 0xFFFF, (counts >> 16) & 0xFFFF
        if n_imu:
            out = sim._pending_imu
            for r in self.out_imu[:n_imu].tolist():
                out.append(_imu_sample(r[0], (r[1], r[2], r[3]), (r[4], r[5], r[6])))
        if n_moc:
            if counts >> 32:
                mocap.dropped += counts >> 32
            jitter = mocap.jitter_mean > 0.0
            for r in self.out_mocap[:n_moc].tolist():
                if r[0]:
                    stamp = r[2]
                    robot = _pose_sample(stamp, (r[4], r[5], r[6]), (r[7], r[8], r[9], r[10]))
                    objs = [(k, name, _pose_sample(stamp, (r[o], r[o + 1], r[o + 2]),
                                                   (r[o + 3], r[o + 4], r[o + 5], r[o + 6])))
                            for k, (name, o) in enumerate(zip(self.b.object_names, range(11, len(r), 7)))]
                    pending.append((r[1], robot, objs))
                    if jitter:
                        mocap.latencies.append(r[3])
