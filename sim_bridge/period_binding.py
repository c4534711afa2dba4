"""The Python side of the period kernel (sim_bridge/period_kernel.py): `PeriodKernel` binds the kernel's buffers
to one simulator and runs a period through it. No compiled code here (numba's cache is per source file: the
kernel and all its compiled helpers stay in one file).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from sim_bridge.link_types import PoseSample, WireImuSample
from sim_bridge.period_kernel import (
    _H_ARMED,
    _H_CAP,
    _H_FOFF,
    _H_HAS_CMD,
    _H_HCAP,
    _H_INTERP,
    _H_NCH,
    _H_NF,
    _H_NIMU,
    _H_NMOC,
    _H_NOBJ,
    _H_NS,
    _H_NTAB,
    _H_PP,
    _H_WIDTH,
    _S_T0,
    _S_VOLT,
    F_SECTIONS,
    I_SECTIONS,
    N_SCALARS,
    esc_tables,
    mj_addresses,
    run_period,
)
from sim_bridge.sensors import _S


class PeriodKernel:
    """The Simulator's period (`Simulator._run_physics`, realistic profile, MuJoCo) through `run_period`: binds
    its buffers once (F and I: the constants, the state it keeps between periods, room for every per-period
    input and output; `Simulator._rows` becomes a view of F), per period writes the inputs into them (the duties,
    the noise drawn straight into F from the same streams, in the same order), and turns the kernel's samples
    into what the Python path produces (IMU samples, servo captures, mocap samples), in the same order."""

    def __init__(self, sim):
        b = sim.backend
        d = b.d
        self.b = b
        self.views = (d.ctrl, d.qpos, d.qvel, d.qacc, d.actuator_force, d.subtree_com, d.subtree_linvel)
        ns = self.ns = len(b.servo_act)
        nf, n_sub, nu = b.n_fans, sim.n_sub, b.nu
        self.n_objects = n_obj = len(b.object_names)
        self.mocap_cfg = sim.cfg.sensors
        chunks = [sim._chunks(s) for s in range(0, sim.imu_steps * sim.mocap_steps * n_sub, n_sub)]
        max_ch = max(len(c) for c in chunks)
        max_imu = max(sum(1 for c in cs if c[2]) for cs in chunks)
        max_moc = max(sum(1 for c in cs if c[3]) for cs in chunks)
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
        sizes = {"thrust_noise": n_sub * nf, "noise": 12 * max_imu, "mocap_noise": max_moc * 6 * (1 + n_obj),
                 "out_imu": 6 * max_imu, "out_servo": 2 * ns * max_imu, "out_pose": max_moc * (1 + n_obj) * 7,
                 "truth": 17, "duty": nf, "scalars": N_SCALARS, "filtered": 6, "bias": 6, "phase": nf, "vib_dir": 3 * nf,
                 "ring_t": cap, "ring_a": cap * ns, "ring_q": cap * ns, "ring_times": 3, "prev_counts": ns,
                 "prev_vel": ns, "servo_const": 6 * ns, "imu_const": 38, "volts": volts.size,
                 "sorted_volts": volts.size, "pwm": pwm.size, "xs": xs.size, "rpoly": rpoly.size,
                 "rdpoly": rdpoly.size, "c0": c0.size, "factor": nf, "fan_scale": nf, "stuck": ns, "thrust": nf,
                 "counts": 2 * ns, "velocity": ns, "error": ns, "servo_cmd": ns, "enabled": ns, "servo_zero": ns,
                 "servo_scale": ns, "range_lo": ns, "range_hi": ns, "stuck_angle": ns, "init_target": ns,
                 "delay": ns, "slew": n_sub * ns, "hist_t": hcap, "hist_v": hcap * ns, "setpoint": ns,
                 "rows": n_sub * nu}
        isizes = {"layout": layout.size, "schedule": 3 * max_ch, "mocap_keep": max_moc, "ring_state": 5,
                  "hist_state": 2}
        names = (*F_SECTIONS, "rows")
        foff = np.cumsum([0] + [sizes[n] for n in names])
        self.F = F = np.zeros(int(foff[-1]))
        self.f = {n: F[foff[k]:foff[k + 1]] for k, n in enumerate(names)}
        head = _H_FOFF + len(F_SECTIONS) + len(I_SECTIONS)
        ioff = head + np.cumsum([0] + [isizes[n] for n in I_SECTIONS])
        self.I = I = np.zeros(int(ioff[-1]), dtype=np.int64)
        self.i = {n: I[ioff[k]:ioff[k + 1]] for k, n in enumerate(I_SECTIONS)}
        I[0:5] = mj_addresses()
        I[5], I[6] = b.m._address, d._address
        I[_H_INTERP], I[_H_NF], I[_H_NS], I[_H_NOBJ], I[_H_CAP] = esc.interpolate, nf, ns, n_obj, cap
        I[_H_NTAB], I[_H_WIDTH], I[_H_PP], I[_H_HCAP] = pwm.shape[0], pwm.shape[1], rpoly.shape[1], hcap
        I[_H_FOFF:_H_FOFF + len(F_SECTIONS)] = foff[:len(F_SECTIONS)]
        I[_H_FOFF + len(F_SECTIONS):head] = ioff[:-1]
        f = self.f
        self.i["layout"][:] = layout
        for n, v in (("volts", volts), ("sorted_volts", np.array(esc.volts, dtype=float)), ("pwm", pwm),
                     ("xs", xs), ("rpoly", rpoly), ("rdpoly", rdpoly), ("c0", c0), ("factor", esc.factor)):
            f[n][:] = np.ravel(v)
        f["scalars"][:] = (0.0, float(sim.cfg.thrust_noise), sim.density_ratio, float(esc.map.esc.duty_idle),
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
        self.out_imu_all = f["out_imu"].reshape(max_imu, 6)
        self.out_pose_all = f["out_pose"].reshape(max_moc, 1 + n_obj, 7)
        self.mocap_noise_all = f["mocap_noise"].reshape(max_moc, 6 * (1 + n_obj))
        self.thrust_noise = f["thrust_noise"].reshape(n_sub, nf)
        self._schedules: dict = {}
        self._const_key = None
        self._imu = None
        # compiled (or loaded from numba's cache) here, not inside the first period: with a cold cache (a fresh
        # install, an edit of the kernel) that takes 20-60 s, and a flight stack that has its first frame then
        # gives up after its frame timeout (30 s; the sensor-link failsafe stopped a plate flight at t=0)
        run_period.compile(tuple(numba.typeof(a) for a in (*self.views, sim._rows, self.F, self.I)))

    def _bind_imu(self, imu, noise_scale: float) -> None:
        """The IMU model's state into F (its arrays become F's views: the kernel updates them in place) and its
        constants, when the model (reset() makes a new one) or the noise scale changed."""
        f = self.f
        if imu is not self._imu:
            if imu.filtered is None:  # reset() samples the IMU at t = 0 in Python, so the filter state exists
                raise RuntimeError("the IMU filter has no state yet (reset() takes the first sample)")
            for name in ("filtered", "bias", "phase"):
                f[name][:] = getattr(imu, name)
                setattr(imu, name, f[name])
            f["vib_dir"][:] = np.ravel(imu.vib_dir)
            self._imu = imu
        key = (id(imu), noise_scale)
        if key != self._const_key:
            b, mc = self.b, self.mocap_cfg
            f["imu_const"][:] = (*b.gravity_t, *b.fc_pos_t, *imu._alpha_t, *imu._sigma_t, *imu._rw_t, imu.f_max,
                                 1.0 / imu.fan_fmax, imu._two_pi_dt, imu._amp_per_hz, imu.gyro_vib_ratio,
                                 imu._inv_fa2, imu._inv_fg2, noise_scale, _S, *b.mocap_pos_t,
                                 mc.mocap_position_noise, mc.mocap_attitude_noise)
            self._const_key = key

    def _schedule(self, sim, s0: int, chunks) -> tuple[np.ndarray, list, int, int]:
        """(end row, sample IMU, capture mocap) per chunk, the IMU dropout applied, as the kernel's array and as
        a list; and the counts of both."""
        dropout = sim.imu_dropout_until
        key = s0 % (sim.imu_steps * sim.mocap_steps * sim.n_sub) if dropout == -math.inf else None
        hit = self._schedules.get(key) if key is not None else None
        if hit is None:
            dt = sim.dt
            rows = [(j1, 1 if imu and (s0 + j1) * dt >= dropout else 0, 1 if mocap else 0)
                    for _, j1, imu, mocap in chunks]
            hit = (np.array(rows, dtype=np.int64).ravel(), rows, sum(r[1] for r in rows), sum(r[2] for r in rows),
                   [p[0] for p in rows if p[1]])
            if key is not None:
                self._schedules[key] = hit
        return hit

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
        f, I = self.f, self.I
        st = self.ring_state
        st[3], st[4] = s0, sim._any_stuck
        if sim._any_stuck:
            f["stuck"][:] = sim.stuck
            f["stuck_angle"][:] = sim.stuck_angle
        cmd = sim.command
        f["scalars"][_S_T0] = s0 * sim.dt
        if cmd is not None:
            f["servo_cmd"][:] = cmd.servo_target
        I[_H_HAS_CMD] = cmd is not None
        f["enabled"][:] = enabled
        armed = cmd is not None and cmd.armed
        I[_H_ARMED] = armed
        if armed:
            voltage = sim.battery.voltage
            if not math.isfinite(voltage) or voltage <= 0:
                raise ValueError(f"battery voltage must be positive and finite, got {voltage!r}")
            f["scalars"][_S_VOLT] = voltage
            f["duty"][:] = cmd.esc_duty
        f["fan_scale"][:] = sim.fan_scale
        sim.rng_thrust.standard_normal(out=self.thrust_noise)
        schedule, plan, n_imu, n_mocap, imu_rows = self._schedule(sim, s0, sim._chunks(s0))
        self.i["schedule"][:len(schedule)] = schedule
        I[_H_NCH], I[_H_NIMU], I[_H_NMOC] = len(plan), n_imu, n_mocap
        imu = sim.imu
        self._bind_imu(imu, sim.noise_scale)
        if n_imu:
            imu.rng.standard_normal(out=f["noise"][:12 * n_imu])
        # the motion capture's random draws, in its stream's order (they do not depend on the state): lost or
        # not, delivery time, normals; an entry in its queue at once (a later sample's no-overtaking rule)
        drawn = []
        if n_mocap:
            mocap, dt, n_obj, keep = sim.mocap, sim.dt, self.n_objects, self.i["mocap_keep"]
            i = 0
            for j1, _, mocap_on in plan:
                if mocap_on:
                    d = mocap.draw((s0 + j1) * dt, n_obj)
                    keep[i] = d is not None
                    if d is not None:
                        self.mocap_noise_all[i] = d[2]
                        mocap.pending.append((d[0], None, None))
                        drawn.append((i, len(mocap.pending) - 1, d[0], d[1]))
                    i += 1
        ctrl, qpos, qvel, qacc, force, com, linvel = self.views
        run_period(ctrl, qpos, qvel, qacc, force, com, linvel, sim._rows, self.F, I)
        sim._kernel_truth = f["truth"]
        sim._kernel_servo = (f["counts"].astype(np.int16), f["velocity"].copy(), f["error"].astype(np.uint8))
        sim.step_count = s0 + sim.n_sub
        if n_imu:
            pending, dt = sim._pending_imu, sim.dt
            for j1, (g0, g1, g2, a0, a1, a2) in zip(imu_rows, self.out_imu_all[:n_imu].tolist()):
                pending.append(WireImuSample((s0 + j1) * dt, (g0, -g1, -g2), (a0, -a1, -a2)))
        for i, slot, deliver, stamp in drawn:
            poses = self.out_pose_all[i].tolist()
            r = poses[0]
            robot = PoseSample(stamp, (r[0], r[1], r[2]), (r[3], r[4], r[5], r[6]))
            objs = [(k, name, PoseSample(stamp, (o[0], o[1], o[2]), (o[3], o[4], o[5], o[6])))
                    for k, (name, o) in enumerate(zip(self.b.object_names, poses[1:]))]
            sim.mocap.pending[slot] = (deliver, robot, objs)
