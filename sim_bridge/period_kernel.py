"""One compiled kernel for the physics of one sensor period of the realistic profile (issue 11 item 4).

Per period the bridge steps MuJoCo n_sub times (1 kHz) and samples its sensors between the steps: the board IMU
at its rate (`BoardImu.sample`: low-pass, noise, bias walk, rotor vibration; the true rates and specific force of
`MujocoBackend.imu_truth`), the servo bus capture of `ServoReadout.capture` and the state the motion capture
sees. In Python that is a few hundred microseconds of interpreter work per 10 ms frame, more than MuJoCo's own
steps; here it is one call: the kernel writes each step's control row into mjData, calls MuJoCo's `mj_step`
through its C entry point (the model and data of the Python bindings, by address: the same library, the same
structs, bit-identical physics), and does the sensor arithmetic in compiled code.

Numerics: the operations and their order are those of the Python path (`Simulator._run_physics` with
`BoardImu.sample`, `MujocoBackend.imu_truth`), except the vibration's sum over the fans, which numpy hands to
BLAS (its own blocking and FMA) and the kernel sums in fan order: the samples agree with the Python path to
round-off (tests/test_period_kernel.py holds the Python path as the oracle, to 1e-12), the physics bit for bit.
The kernel draws the noise itself, from the simulator's numpy Generators (thrust, IMU, mocap streams) bound by
address (`_generator`): numba runs numpy's own algorithms on the bit generator's state, so the same numbers in
the same order as the Python path (n_sub x fans thrust normals at the period's start; 12 normals per IMU sample;
per mocap sample: lost or not, the latency jitter, then 6 normals per pose).

Its two arguments (F, I) are bound once per simulator (sim_bridge/period_binding.py, `PeriodKernel`: buffers
whose sections hold the inputs, the state and the outputs; mjData's arrays by address). MuJoCo is called
through sim_bridge/mj_guard.py, so that a fatal error inside mj_step (an exhausted arena) raises
mujoco.FatalError as the Python path does, instead of ending the process. Imported lazily (numba's import and
cache load take ~1-2 s): `Simulator.prepare_kernel`, called by the bridge server after its ports are bound.

One file on purpose (past 500 lines): numba's on-disk cache is invalidated per source file, so a cached kernel
calling compiled helpers of another file would keep their old code after an edit there (the Python side that
binds the buffers, no compiled code, is sim_bridge/period_binding.py).
"""
from __future__ import annotations

import ctypes
import glob
import math
import os

import mujoco
import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from sim_bridge.hardware import blend_indices, blended_newton

_MJ_FNS = []
# MuJoCo functions the kernel calls, each `void f(const mjModel*, mjData*)`: the step, then what
# `MujocoBackend.cog` refreshes after it for the ground truth
MJ_FUNCTIONS = ("mj_step", "mj_kinematics", "mj_comPos", "mj_comVel", "mj_subtreeVel")


def mj_addresses() -> np.ndarray:
    """Addresses of MJ_FUNCTIONS in the library the Python bindings loaded (dlopen of the same file returns the
    same handle, so the same code and the same structs as `mujoco.mj_step`)."""
    if not _MJ_FNS:
        libs = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")))
        if not libs:
            raise RuntimeError(f"libmujoco.so.{mujoco.__version__} not found beside the mujoco package")
        lib = ctypes.CDLL(libs[0])
        _MJ_FNS.append(np.array([ctypes.cast(getattr(lib, n), ctypes.c_void_p).value for n in MJ_FUNCTIONS],
                                dtype=np.int64))
    return _MJ_FNS[0]


@intrinsic
def _call_guarded(typingctx, guard_addr, fn_addr, a_addr, b_addr):
    """`guarded_call(fn, a, b)` at guard_addr (sim_bridge/mj_guard.py): MuJoCo's `void f(mjModel*, mjData*)` at
    fn_addr, 1 if MuJoCo reported a fatal error inside it (else 0).

    A ctypes function object as a kernel argument costs a ctypes.cast per call in numba's dispatcher, and as a
    global it makes the kernel uncacheable; an address is a plain integer."""
    sig = types.int32(types.intp, types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(ir.IntType(32), [i64, i64, i64])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [args[1], args[2], args[3]])
    return sig, codegen


@intrinsic
def _f64_at(typingctx, addr):
    """A float64 pointer from an address (an mjData array, bound by address: no array argument to unbox)."""
    sig = types.CPointer(types.float64)(types.intp)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return sig, codegen


_BITGEN = types.NumPyRandomBitGeneratorType("bit_generator")


@intrinsic
def _generator(typingctx, state, next_u64, next_u32, next_double):
    """A numpy Generator inside the kernel from its bit generator's C interface (`bit_generator.ctypes`: the
    state and the next_uint64 / next_uint32 / next_double functions, as addresses). numba's Generator methods run
    numpy's own algorithms on it (the same numbers, the stream advanced in place); passing the Generator object
    instead costs ~11 us of unboxing per call (its ctypes interface is rebuilt every time)."""
    sig = types.npy_rng(types.intp, types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        bits = cgutils.create_struct_proxy(_BITGEN)(context, builder)
        bits.state_address, bits.state = args[0], args[0]
        bits.fnptr_next_uint64, bits.fnptr_next_uint32, bits.fnptr_next_double = args[1], args[2], args[3]
        gen = cgutils.create_struct_proxy(types.npy_rng)(context, builder)
        gen.bit_generator = bits._getvalue()  # meminfo and parent stay null: the Python side keeps it alive
        return gen._getvalue()
    return sig, codegen


def generator_addresses(rng: np.random.Generator) -> list[int]:
    """What `_generator` takes: the state and function addresses of rng's bit generator."""
    c = rng.bit_generator.ctypes
    return [c.state_address] + [ctypes.cast(f, ctypes.c_void_p).value for f in (c.next_uint64, c.next_uint32,
                                                                                 c.next_double)]


# ------------------------------------------------------------------------------------------------ ESC
@njit(cache=True)
def _table_thrust(duty, k_ref, scale, pwm, xs, rpoly, rdpoly, c0, idle, dmax):
    """`EscThrustMap.thrust` of one duty with reference k_ref (tables padded: leading zero coefficients in Horner
    order change no bit): clamp, table look-up, linear interpolation, two Newton steps, times `scale`."""
    target = 100.0 * (dmax if dmax < duty else duty)
    if duty <= idle or target <= c0[k_ref]:
        return 0.0
    table = pwm[k_ref]
    last = table.shape[0] - 2
    k = np.searchsorted(table, target, side="right") - 1
    k = 0 if k < 0 else (last if k > last else k)
    p0, p1 = table[k], table[k + 1]
    x = xs[k_ref, k] + (xs[k_ref, k + 1] - xs[k_ref, k]) * (target - p0) / (p1 - p0)
    for _ in range(2):
        f = 0.0
        for c in rpoly[k_ref]:
            f = f * x + c
        g = 0.0
        for c in rdpoly[k_ref]:
            g = g * x + c
        x -= (f - target) / g
    return scale * (0.0 if x < 0.0 else x)


# the flight stack's table choice and the blended inverse's Newton steps: hardware.py's plain functions, compiled
_blend = njit(cache=True)(blend_indices)
_blended_newton = njit(cache=True)(blended_newton)


@njit(cache=True)
def _map_thrust(duties, voltage, out, volts, pwm, xs, rpoly, rdpoly, c0, idle, dmax, blend=False):
    """`EscThrustMap.thrust` (nearest table, scaled by (V/V_ref)^1.5; blended with the other table around V
    when `blend`, as `EscThrustMap._blended_thrust`) for every duty, into out."""
    k_ref, k_far, w = _blend(volts, voltage, blend)
    if w == 0.0:
        scale = 10.0 * (voltage / volts[k_ref]) ** 1.5
        for i in range(duties.shape[0]):
            out[i] = _table_thrust(duties[i], k_ref, scale, pwm, xs, rpoly, rdpoly, c0, idle, dmax)
        return
    si, sj = (voltage / volts[k_ref]) ** 1.5, (voltage / volts[k_far]) ** 1.5
    vi, vj = 0.1 / si, 0.1 / sj
    c0b = c0[k_ref] + w * (c0[k_far] - c0[k_ref])
    for n in range(duties.shape[0]):
        d = duties[n]
        target = 100.0 * (dmax if dmax < d else d)
        if d <= idle or target <= c0b:
            out[n] = 0.0
            continue
        fi = _table_thrust(d, k_ref, 10.0, pwm, xs, rpoly, rdpoly, c0, idle, dmax) * si
        fj = _table_thrust(d, k_far, 10.0, pwm, xs, rpoly, rdpoly, c0, idle, dmax) * sj
        f = _blended_newton(fi + w * (fj - fi), target, w, vi, vj, rpoly[k_ref], rpoly[k_far], rdpoly[k_ref],
                            rdpoly[k_far])
        out[n] = 0.0 if f < 0.0 else f


@njit(cache=True)
def fan_targets(duties, voltage, interpolate, factor, fan_scale, density, volts, sorted_volts, pwm, xs, rpoly,
                rdpoly, c0, idle, dmax, out):
    """`EscCurve.thrust` x fan_scale (x density when != 1), as `Simulator._fan_rows` computes it, into out."""
    nf = duties.shape[0]
    v = sorted_volts
    nv = v.shape[0]
    if interpolate != 1:   # 0: the flight stack's map with the nearest table, 2: blended (EscCurve.mode)
        _map_thrust(duties, voltage, out, volts, pwm, xs, rpoly, rdpoly, c0, idle, dmax, interpolate == 2)
        for i in range(nf):
            out[i] = out[i] * factor[i]
    elif voltage <= v[0] or voltage >= v[nv - 1]:
        ref = v[0] if voltage <= v[0] else v[nv - 1]
        _map_thrust(duties, ref, out, volts, pwm, xs, rpoly, rdpoly, c0, idle, dmax)
        r = (voltage / ref) ** 1.5
        for i in range(nf):
            out[i] = out[i] * r * factor[i]
    else:
        k = 0
        while not (v[k] <= voltage <= v[k + 1]):
            k += 1
        w = (voltage - v[k]) / (v[k + 1] - v[k])
        lo = np.empty(nf)
        _map_thrust(duties, v[k], lo, volts, pwm, xs, rpoly, rdpoly, c0, idle, dmax)
        _map_thrust(duties, v[k + 1], out, volts, pwm, xs, rpoly, rdpoly, c0, idle, dmax)
        for i in range(nf):
            out[i] = ((1.0 - w) * lo[i] + w * out[i]) * factor[i]
    for i in range(nf):
        out[i] = out[i] * fan_scale[i]
        if density != 1.0:
            out[i] = out[i] * density


def esc_tables(esc_map) -> tuple:
    """An EscThrustMap's tables as the kernel's arrays: reference voltages (description order), pwm and x tables,
    Horner coefficients and their derivative's (front-padded with zeros to a common length), constant terms."""
    n = len(esc_map.tables)
    width = len(esc_map.tables[0][0])
    if any(len(t[0]) != width for t in esc_map.tables):
        raise ValueError("ESC inverse tables of different lengths")
    pp = max(len(t[2]) for t in esc_map.tables)
    pwm, xs = np.empty((n, width)), np.empty((n, width))
    rpoly, rdpoly = np.zeros((n, pp)), np.zeros((n, pp - 1))
    for k, (pt, xt, rp, rdp, _) in enumerate(esc_map.tables):
        pwm[k], xs[k] = pt, xt
        rpoly[k, pp - len(rp):] = rp
        rdpoly[k, pp - 1 - len(rdp):] = rdp
    c0 = np.array([t[4] for t in esc_map.tables], dtype=float)
    return np.array(esc_map.voltages, dtype=float), pwm, xs, rpoly, rdpoly, c0


# layout (int64): root_qadr, root_vadr, n_fans, n_servos, then fan actuator ids, servo qpos addresses, servo
# actuator ids. imu_const (float64): gravity (3), flight-controller position (3), alpha (6), sigma (6), random-walk
# step (6), then f_max, 1/F_max, 2 pi dt, 2 pi vib_gain, gyro_vib_ratio, f_3dB,a^-2, f_3dB,g^-2, noise_scale,
# sqrt(0.5), the mocap marker's position on the root link (3), mocap position and attitude noise. layout ends
# with the root body id, the number of scene objects and their qpos addresses.
_C_GRAV, _C_FC, _C_ALPHA, _C_SIGMA, _C_RW, _C_SCAL = 0, 3, 6, 12, 18, 24


@njit(cache=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


# The kernel's two arguments, bound once per simulator (numba's dispatcher pays per argument it unboxes): F
# (float64) and I (int64), whose sections hold the inputs, the state and the outputs; mjData's arrays are read and
# written by address. I's header (_H_*): addresses (MuJoCo's functions, model, data, the guarded call, mjData's
# arrays, the three random streams' bit generators), sizes and per-period values; then the offsets of F's
# sections and of I's.
_H_MJ, _H_M, _H_D, _H_GUARD = 0, 5, 6, 7  # MJ_FUNCTIONS (5), mjModel*, mjData*, mj_guard.guarded_call
_H_ARR = 8  # mjData's ctrl, qpos, qvel, qacc, actuator_force, subtree_com, subtree_linvel (7 addresses)
_H_NU, _H_NQ, _H_NV, _H_NBODY = 15, 16, 17, 18
_H_RNG_THRUST, _H_RNG_IMU, _H_RNG_MOCAP = 19, 23, 27  # 4 addresses each (`generator_addresses`)
_H_ARMED, _H_HAS_CMD = 32, 33  # per period: armed, a command received
_H_ERROR = 37  # out: the physics step (1-based) a MuJoCo error stopped the period at
_H_INTERP, _H_NF, _H_NS, _H_NOBJ, _H_CAP, _H_NTAB, _H_WIDTH, _H_PP, _H_HCAP = 39, 40, 41, 42, 43, 44, 45, 46, 47
_H_IMU_STEPS, _H_MOCAP_STEPS, _H_NSUB, _H_JITTER, _H_ON_ARRIVAL, _H_MAX_IMU, _H_MAX_MOC = (48, 49, 50, 51, 52,
                                                                                           53, 54)
_H_FOFF = 64  # offsets of F's sections (F_SECTIONS order), then of I's (I_SECTIONS order)
F_SECTIONS = ("out_imu", "out_servo", "out_mocap", "truth", "duty", "scalars", "filtered", "bias", "phase",
              "vib_dir", "ring_t", "ring_a", "ring_q", "ring_times", "prev_counts", "prev_vel", "servo_const",
              "imu_const", "volts", "sorted_volts", "pwm", "xs", "rpoly", "rdpoly", "c0", "factor", "fan_scale",
              "stuck", "thrust", "counts", "velocity", "error", "servo_cmd", "enabled", "servo_zero", "servo_scale",
              "range_lo", "range_hi", "stuck_angle", "init_target", "delay", "slew", "hist_t", "hist_v", "setpoint",
              "rows")
I_SECTIONS = ("layout", "ring_state", "hist_state")
(_F_OIMU, _F_OSERVO, _F_OMOC, _F_TRUTH, _F_DUTY, _F_SCAL, _F_FILT, _F_BIAS, _F_PHASE, _F_VIB, _F_RT, _F_RA, _F_RQ,
 _F_RTIMES, _F_PC, _F_PV, _F_SC, _F_IC, _F_VOLTS, _F_SVOLTS, _F_PWM, _F_XS, _F_RP, _F_RDP, _F_C0, _F_FACTOR,
 _F_FSCALE, _F_STUCK, _F_THRUST, _F_COUNTS, _F_VEL, _F_ERR, _F_SCMD, _F_ENABLED, _F_SZERO, _F_SSCALE, _F_LO, _F_HI,
 _F_STUCK_ANGLE, _F_INIT, _F_DELAY, _F_SLEW, _F_HT, _F_HV, _F_SETPOINT, _F_ROWS) = range(len(F_SECTIONS))
_I_LAYOUT, _I_RSTATE, _I_HIST = range(len(F_SECTIONS), len(F_SECTIONS) + len(I_SECTIONS))
# scalars: battery voltage, thrust noise std, density ratio, ESC idle and maximum duty, (unused), the servos'
# longest delay, the period, the physics step; the IMU dropout's end; the motion capture's dropout end, latency,
# extra latency (fault), jitter mean, loss probability, and the delivery time of its queue's newest sample (-inf:
# the queue is empty); the period's first physics step (a whole number: a float64 store costs less than int64's)
(_S_VOLT, _S_STD, _S_DENS, _S_IDLE, _S_DMAX, _S_UNUSED, _S_MAXDELAY, _S_PERIOD, _S_DT, _S_IMU_OFF, _S_MOC_OFF,
 _S_MOC_LAT, _S_MOC_EXTRA, _S_MOC_JITTER, _S_MOC_LOSS, _S_LAST, _S_S0) = range(17)
N_SCALARS = 17
MOCAP_HEAD = 4  # out_mocap row: kept, delivery time, stamp, latency; then the poses (7 each: robot, objects)


@njit(cache=True)
def _f(F, I, sec, n):
    o = I[_H_FOFF + sec]
    return F[o:o + n]


@njit(cache=True)
def _f2(F, I, sec, n, m):
    o = I[_H_FOFF + sec]
    return F[o:o + n * m].reshape((n, m))


@njit(cache=True)
def _i(I, sec, n):
    o = I[_H_FOFF + sec]
    return I[o:o + n]


@njit(cache=True)
def _servo_rows(t0, has_cmd, cmd_counts, enabled, qpos, servo_qadr, init_target, zero, scale, lo, hi, any_stuck,
                stuck, stuck_angle, delay, max_delay, period, dt, slew, hist_t, hist_v, hist, setpoint, out):
    """The servos' setpoints of every physics step of the period from t0 into out (n_sub x servos), as
    `Simulator._servo_inputs` then `ServoTrajectory.receive` and `.setpoints` compute them: the commanded counts
    as angles within the joint range (the initial targets without a command; a stuck servo's held angle), into
    the target history (a ring: hist = first entry, entries) when they changed, trimmed to what the longest
    delay still reaches; then each step's target in effect (received `delay` before it), slewed at the speed
    limit from where the segment of constant targets starts (a limp servo, not enabled: from its angle now,
    and its setpoint stays that angle)."""
    ns = out.shape[1]
    cap = hist_t.shape[0]
    target = np.empty(ns)
    for i in range(ns):
        if has_cmd:
            x = (cmd_counts[i] - zero[i]) * scale[i]
            if x < lo[i]:  # np.maximum / np.minimum (a NaN stays NaN)
                x = lo[i]
            if x > hi[i]:
                x = hi[i]
        else:
            x = init_target[i]
        target[i] = stuck_angle[i] if any_stuck and stuck[i] else x
    last = (hist[0] + hist[1] - 1) % cap
    same = True
    for i in range(ns):
        if not (target[i] == hist_v[last, i]):
            same = False
    if not same:  # ServoTrajectory.receive
        if hist[1] == cap:
            raise RuntimeError("servo target history full")
        w = (hist[0] + hist[1]) % cap
        hist_t[w] = t0
        hist_v[w] = target
        hist[1] += 1
        horizon = t0 - max_delay - period
        k = -1  # bisect_right(times, horizon) - 1
        for e in range(hist[1]):
            if hist_t[(hist[0] + e) % cap] <= horizon:
                k = e
        if k > 0:
            hist[0] = (hist[0] + k) % cap
            hist[1] -= k
    sp = np.empty(ns)
    angles = np.empty(ns)
    for i in range(ns):
        angles[i] = qpos[servo_qadr[i]]
        sp[i] = setpoint[i] if enabled[i] else angles[i]
    eff = np.empty(ns)
    prev = np.empty(ns)
    seg = 0
    for j in range(out.shape[0]):
        tj = t0 + dt * j
        changed = False
        for i in range(ns):
            due = tj - delay[i] + 1e-9
            idx = 0  # the newest entry received by due (bisect_right - 1), the oldest if none
            for e in range(hist[1]):
                if hist_t[(hist[0] + e) % cap] <= due:
                    idx = e
            eff[i] = hist_v[(hist[0] + idx) % cap, i]
            if j > 0 and eff[i] != prev[i]:
                changed = True
        if changed:  # a new segment, slewed from where the last one ended
            seg = j
            for i in range(ns):
                sp[i] = out[j - 1, i]
        for i in range(ns):
            s = slew[j - seg, i]
            c = eff[i] - sp[i]
            c = -s if c < -s else c  # np.maximum(., -slew) then np.minimum(., slew)
            c = s if c > s else c
            out[j, i] = sp[i] + c
            prev[i] = eff[i]
    n = out.shape[0]
    for i in range(ns):
        setpoint[i] = out[n - 1, i] if enabled[i] else angles[i]


@njit(cache=True)
def run_period(F, I):
    """One period of `Simulator.step` (realistic profile, MuJoCo), its inputs, state and outputs the sections
    of F and I (`PeriodKernel`): the servo rows (`_servo_rows`), `fan_targets` of the duties (zero unless armed),
    then `step_period`. Returns step_period's counts, or -1 if MuJoCo reported a fatal error (its message:
    mj_guard.last_error; the period stopped there)."""
    nf, ns, n_obj, n_sub = I[_H_NF], I[_H_NS], I[_H_NOBJ], I[_H_NSUB]
    nu, nbody = I[_H_NU], I[_H_NBODY]
    cap, hcap = I[_H_CAP], I[_H_HCAP]
    nt, width, pp = I[_H_NTAB], I[_H_WIDTH], I[_H_PP]
    a = I[_H_ARR:_H_ARR + 7]
    ctrl, qpos, qvel = carray(_f64_at(a[0]), nu), carray(_f64_at(a[1]), I[_H_NQ]), carray(_f64_at(a[2]), I[_H_NV])
    qacc, force = carray(_f64_at(a[3]), I[_H_NV]), carray(_f64_at(a[4]), nu)
    subtree_com, subtree_linvel = carray(_f64_at(a[5]), (nbody, 3)), carray(_f64_at(a[6]), (nbody, 3))
    rows = _f2(F, I, _F_ROWS, n_sub, nu)
    sc = _f(F, I, _F_SCAL, N_SCALARS)
    s0 = np.int64(sc[_S_S0])
    _servo_rows(s0 * sc[_S_DT], I[_H_HAS_CMD] != 0, _f(F, I, _F_SCMD, ns), _f(F, I, _F_ENABLED, ns) != 0.0, qpos,
                _i(I, _I_LAYOUT, 4 + nf + ns)[4 + nf:], _f(F, I, _F_INIT, ns), _f(F, I, _F_SZERO, ns),
                _f(F, I, _F_SSCALE, ns), _f(F, I, _F_LO, ns), _f(F, I, _F_HI, ns), _i(I, _I_RSTATE, 5)[4] != 0,
                _f(F, I, _F_STUCK, ns) != 0.0, _f(F, I, _F_STUCK_ANGLE, ns), _f(F, I, _F_DELAY, ns),
                sc[_S_MAXDELAY], sc[_S_PERIOD], sc[_S_DT], _f2(F, I, _F_SLEW, n_sub, ns), _f(F, I, _F_HT, hcap),
                _f2(F, I, _F_HV, hcap, ns), _i(I, _I_HIST, 2), _f(F, I, _F_SETPOINT, ns), rows[:, nf:])
    thrust = _f(F, I, _F_THRUST, nf)
    if I[_H_ARMED]:
        fan_targets(_f(F, I, _F_DUTY, nf), sc[_S_VOLT], I[_H_INTERP], _f(F, I, _F_FACTOR, nf),
                    _f(F, I, _F_FSCALE, nf), sc[_S_DENS], _f(F, I, _F_VOLTS, nt), _f(F, I, _F_SVOLTS, nt),
                    _f2(F, I, _F_PWM, nt, width), _f2(F, I, _F_XS, nt, width), _f2(F, I, _F_RP, nt, pp),
                    _f2(F, I, _F_RDP, nt, pp - 1), _f(F, I, _F_C0, nt), sc[_S_IDLE], sc[_S_DMAX], thrust)
    else:
        thrust[:] = 0.0
    n_layout = 4 + nf + 2 * ns + 2 + n_obj
    max_imu, max_moc = I[_H_MAX_IMU], I[_H_MAX_MOC]
    r = _H_RNG_THRUST
    rng_thrust = _generator(I[r], I[r + 1], I[r + 2], I[r + 3])
    r = _H_RNG_IMU
    rng_imu = _generator(I[r], I[r + 1], I[r + 2], I[r + 3])
    r = _H_RNG_MOCAP
    rng_mocap = _generator(I[r], I[r + 1], I[r + 2], I[r + 3])
    return step_period(I, ctrl, qpos, qvel, qacc, force, subtree_com, subtree_linvel, rows, thrust, sc,
                       rng_thrust, rng_imu, rng_mocap, _i(I, _I_LAYOUT, n_layout), _f(F, I, _F_IC, 24 + 14),
                       _f(F, I, _F_FILT, 6), _f(F, I, _F_BIAS, 6), _f(F, I, _F_PHASE, nf), _f2(F, I, _F_VIB, nf, 3),
                       _f2(F, I, _F_OIMU, max_imu, 7), _f2(F, I, _F_OSERVO, max_imu, 2 * ns),
                       _f(F, I, _F_TRUTH, 17), _f(F, I, _F_RT, cap), _f2(F, I, _F_RA, cap, ns),
                       _f2(F, I, _F_RQ, cap, ns), _i(I, _I_RSTATE, 5), _f(F, I, _F_RTIMES, 3), _f(F, I, _F_PC, ns),
                       _f(F, I, _F_PV, ns), _f2(F, I, _F_SC, 6, ns),
                       _f(F, I, _F_COUNTS, (2 * ns + 3) // 4).view(np.int16)[:2 * ns], _f(F, I, _F_VEL, ns),
                       _f(F, I, _F_ERR, (ns + 7) // 8).view(np.uint8)[:ns],
                       _f2(F, I, _F_OMOC, max_moc, MOCAP_HEAD + 7 * (1 + n_obj)))


@njit(cache=True)
def step_period(I, ctrl, qpos, qvel, qacc, force, subtree_com, subtree_linvel, rows, thrust, sc, rng_thrust,
                rng_imu, rng_mocap, layout, imu_const, filtered, bias, phase, vib_dir, out_imu, out_servo, out_truth,
                ring_t, ring_a, ring_q, ring_state, ring_times, prev_counts, prev_vel, servo_const,
                out_counts, out_vel, out_err, out_mocap):
    """One period of `Simulator.step` (realistic profile, MuJoCo).

    In order:

    1. the fan columns of rows: thrust + noise std x standard normals of the thrust stream, row by row
       (`Simulator._fan_rows`);
    2. per physics step s of the period: the row into ctrl, mj_step (through mj_guard's guarded call); at an IMU
       instant (s a multiple of the IMU's steps, not in an IMU dropout), the IMU sample k
       (`MujocoBackend.imu_truth` + `BoardImu.sample` with its 12 normals of the IMU stream, out_imu[k]: time,
       gyro, specific force, FRD) and the servo capture (`ServoReadout.capture` into the ring); at a mocap instant,
       `MocapModel.draw`'s random draws from the mocap stream in its order (lost, delivery jitter, normals) and,
       if kept, the poses (`MocapModel._noisy`, out_mocap);
    3. at the end: `MujocoBackend.cog`'s refresh and the ground truth of `Simulator._truth` (out_truth[0:16]),
       the fans' sum of F^1.5 for the battery (out_truth[16]), the servo bus read and report (`_servo_read`).

    Returns the IMU samples + 2^16 the mocap instants + 2^32 the mocap samples lost (each < 2^16: at most n_sub + 1),
    or -1 after a MuJoCo error (I[_H_ERROR]: the physics step it stopped at, 1-based)."""
    nu = ctrl.shape[0]
    qa, va, nf, ns = layout[0], layout[1], layout[2], layout[3]
    fan_act = layout[4:4 + nf]
    servo_qadr = layout[4 + nf:4 + nf + ns]
    servo_act = layout[4 + nf + ns:4 + nf + 2 * ns]
    objects = layout[4 + nf + 2 * ns + 1:]
    n_obj = objects[0]
    c = imu_const
    f_max, inv_fmax, c_ph, amp_hz = c[_C_SCAL], c[_C_SCAL + 1], c[_C_SCAL + 2], c[_C_SCAL + 3]
    ratio, ia2, ig2, s = c[_C_SCAL + 4], c[_C_SCAL + 5], c[_C_SCAL + 6], c[_C_SCAL + 7]
    guard, m_addr, d_addr = I[_H_GUARD], I[_H_M], I[_H_D]
    dt, s0, imu_steps, mocap_steps = sc[_S_DT], np.int64(sc[_S_S0]), I[_H_IMU_STEPS], I[_H_MOCAP_STEPS]
    two_pi = 2.0 * math.pi
    k = 0
    i_mocap = 0
    dropped = 0
    acc = np.empty(nf)
    gyr = np.empty(nf)
    n = np.empty(12)
    normals = np.empty(6 * (1 + n_obj))
    noise_std = sc[_S_STD]
    for j in range(rows.shape[0]):
        for i in range(nf):
            rows[j, i] = thrust[i] + rng_thrust.standard_normal() * noise_std
    I[_H_ERROR] = 0
    for j in range(rows.shape[0]):
        for u in range(nu):
            ctrl[u] = rows[j, u]
        if _call_guarded(guard, I[_H_MJ], m_addr, d_addr):
            I[_H_ERROR] = j + 1
            return -1
        step = s0 + j + 1
        t = step * dt  # Simulator.time
        imu_on = t >= sc[_S_IMU_OFF]
        if step % imu_steps == 0 and imu_on:
            # MujocoBackend.imu_truth: w, f = R^T (a_0 - g) + alpha x r + w x (w x r)
            w0, w1, w2 = qvel[va + 3], qvel[va + 4], qvel[va + 5]
            vx, vy, vz = qacc[va] - c[_C_GRAV], qacc[va + 1] - c[_C_GRAV + 1], qacc[va + 2] - c[_C_GRAV + 2]
            qw, ux, uy, uz = qpos[qa + 3], -qpos[qa + 4], -qpos[qa + 5], -qpos[qa + 6]  # rotate by q^-1
            t0, t1, t2 = _cross(ux, uy, uz, vx, vy, vz)
            t0, t1, t2 = 2 * t0, 2 * t1, 2 * t2
            e0, e1, e2 = _cross(ux, uy, uz, t0, t1, t2)
            f0, f1, f2 = vx + qw * t0 + e0, vy + qw * t1 + e1, vz + qw * t2 + e2
            r0, r1, r2 = c[_C_FC], c[_C_FC + 1], c[_C_FC + 2]
            ar0, ar1, ar2 = _cross(qacc[va + 3], qacc[va + 4], qacc[va + 5], r0, r1, r2)
            x0, x1, x2 = _cross(w0, w1, w2, r0, r1, r2)
            ww0, ww1, ww2 = _cross(w0, w1, w2, x0, x1, x2)
            truth = (w0, w1, w2, f0 + ar0 + ww0, f1 + ar1 + ww1, f2 + ar2 + ww2)
            # BoardImu.sample: low-pass, bias walk, vibration, white noise
            for i in range(6):
                filtered[i] = filtered[i] + c[_C_ALPHA + i] * (truth[i] - filtered[i])
            for i in range(12):
                n[i] = rng_imu.standard_normal()
            for i in range(6):
                bias[i] = bias[i] + c[_C_RW + i] * n[6 + i]
            for i in range(nf):
                F = force[fan_act[i]]
                f = f_max * math.sqrt((F if F > 0.0 else 0.0) * inv_fmax)
                p = (phase[i] + c_ph * f) % two_pi
                phase[i] = p
                amp = amp_hz * f
                ff = f * f
                acc[i] = math.sin(p) * amp / math.sqrt(1.0 + ff * ia2)
                gyr[i] = math.cos(p) * amp * ratio / math.sqrt(1.0 + ff * ig2)
            out_imu[k, 0] = t
            for a in range(3):
                sa = 0.0
                sg = 0.0
                for i in range(nf):
                    sa += acc[i] * vib_dir[i, a]
                    sg += gyr[i] * vib_dir[i, a]
                g = filtered[a] + s * ((bias[a] + c[_C_SIGMA + a] * n[a]) + sg)
                f = filtered[3 + a] + s * ((bias[3 + a] + c[_C_SIGMA + 3 + a] * n[3 + a]) + sa)
                out_imu[k, 1 + a] = g if a == 0 else -g  # FLU -> FRD
                out_imu[k, 4 + a] = f if a == 0 else -f
        if step % imu_steps == 0:
            # the servo bus capture (ServoReadout.capture) at the IMU's instants, also while the IMU is silent: an
            # IMU dropout does not freeze the servo states (row k is scratch until an IMU sample takes it)
            for i in range(ns):
                out_servo[k, i] = qpos[servo_qadr[i]]
                out_servo[k, ns + i] = force[servo_act[i]]
            _ring_capture(t, out_servo[k, :ns], out_servo[k, ns:], ring_t, ring_a, ring_q, ring_state,
                          ring_times[1])
            if imu_on:
                k += 1
        if step % mocap_steps == 0:  # MocapModel.draw, then its poses
            row = out_mocap[i_mocap]
            row[0] = 0.0
            lost = rng_mocap.random() < sc[_S_MOC_LOSS]
            if t < sc[_S_MOC_OFF] or lost:
                dropped += 1
            else:
                deliver = t + sc[_S_MOC_LAT] + sc[_S_MOC_EXTRA]
                if I[_H_JITTER]:
                    deliver += rng_mocap.exponential(sc[_S_MOC_JITTER])
                    if deliver < sc[_S_LAST]:
                        deliver = sc[_S_LAST]  # one stream: a sample never overtakes the one before it
                row[0], row[1], row[2], row[3] = 1.0, deliver, deliver if I[_H_ON_ARRIVAL] else t, deliver - t
                for i in range(normals.shape[0]):
                    normals[i] = rng_mocap.standard_normal()
                _mocap_poses(qpos, qa, objects, c, normals, row[MOCAP_HEAD:].reshape((1 + n_obj, 7)))
                sc[_S_LAST] = deliver
            i_mocap += 1
    for fn in range(1, 5):  # MujocoBackend.cog: kinematics, CoM frames, velocities at the period's end
        if _call_guarded(guard, I[_H_MJ + fn], m_addr, d_addr):
            I[_H_ERROR] = rows.shape[0]
            return -1
    root = layout[4 + nf + 2 * ns]
    out_truth[0], out_truth[1], out_truth[2] = qpos[qa + 1], qpos[qa], -qpos[qa + 2]
    qw, qx, qy, qz = qpos[qa + 3], qpos[qa + 4], qpos[qa + 5], qpos[qa + 6]
    h = c[_C_SCAL + 8]  # sqrt(0.5): sensors.ned_frd_quat
    q0, q1, q2, q3 = h * (qw + qz), h * (qx + qy), h * (qx - qy), h * (qw - qz)
    if q0 < 0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    out_truth[3], out_truth[4], out_truth[5], out_truth[6] = q0 / nq, q1 / nq, q2 / nq, q3 / nq
    out_truth[7], out_truth[8], out_truth[9] = subtree_com[root, 1], subtree_com[root, 0], -subtree_com[root, 2]
    out_truth[10], out_truth[11] = subtree_linvel[root, 1], subtree_linvel[root, 0]
    out_truth[12] = -subtree_linvel[root, 2]
    out_truth[13], out_truth[14], out_truth[15] = qvel[va + 3], -qvel[va + 4], -qvel[va + 5]
    for i in range(nf):  # BatteryModel.current_for: sum of F^1.5, in numpy's pairwise order
        F = force[fan_act[i]]
        F = F if (F >= 0.0 or F != F) else 0.0  # np.maximum(F, 0)
        acc[i] = F * math.sqrt(F)
    out_truth[16] = _pairwise_sum(acc)
    _servo_read((s0 + rows.shape[0]) * dt, ring_t, ring_a, ring_q, ring_state, ring_times, prev_counts, prev_vel,
                servo_const, out_counts, out_vel, out_err)
    return k | (i_mocap << 16) | (dropped << 32)


@njit(cache=True)
def _quat_mul(w1, x1, y1, z1, w2, x2, y2, z2):
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


@njit(cache=True)
def _noisy_pose(x, y, z, qw, qx, qy, qz, n, sp, sa, s, h, out):
    """MocapModel._noisy: NED position with noise, attitude times the body-frame noise rotation (quat_exp), as
    ned_frd_quat; out = position (3), quaternion (4)."""
    rx, ry, rz = sa * (n[3] * s), sa * (n[4] * s), sa * (n[5] * s)
    th = math.sqrt(rx * rx + ry * ry + rz * rz)
    if th < 1e-12:
        ew, ex, ey, ez = 1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz
    else:
        k = math.sin(0.5 * th) / th
        ew, ex, ey, ez = math.cos(0.5 * th), k * rx, k * ry, k * rz
    w, a, b, c = _quat_mul(qw, qx, qy, qz, ew, ex, ey, ez)
    out[0], out[1], out[2] = y + sp * (n[1] * s), x + sp * (n[0] * s), -(z + sp * (n[2] * s))
    q0, q1, q2, q3 = h * (w + c), h * (a + b), h * (a - b), h * (w - c)
    if q0 < 0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    out[3], out[4], out[5], out[6] = q0 / nq, q1 / nq, q2 / nq, q3 / nq


@njit(cache=True)
def _mocap_poses(qpos, qa, objects, c, n, out):
    """The marker pose (MujocoBackend.mocap_marker_pose: root origin + R(q) marker offset) and every scene
    object's (objects = count, then qpos addresses), each through _noisy_pose with its 6 normals of n."""
    qw, qx, qy, qz = qpos[qa + 3], qpos[qa + 4], qpos[qa + 5], qpos[qa + 6]
    v0, v1, v2 = c[_C_SCAL + 9], c[_C_SCAL + 10], c[_C_SCAL + 11]
    t0, t1, t2 = _cross(qx, qy, qz, v0, v1, v2)  # sensors.rotate
    t0, t1, t2 = 2 * t0, 2 * t1, 2 * t2
    e0, e1, e2 = _cross(qx, qy, qz, t0, t1, t2)
    sp, sa, s, h = c[_C_SCAL + 12], c[_C_SCAL + 13], c[_C_SCAL + 7], c[_C_SCAL + 8]
    _noisy_pose(qpos[qa] + (v0 + qw * t0 + e0), qpos[qa + 1] + (v1 + qw * t1 + e1),
                qpos[qa + 2] + (v2 + qw * t2 + e2), qw, qx, qy, qz, n[:6], sp, sa, s, h, out[0])
    for k in range(objects[0]):
        a = objects[1 + k]
        _noisy_pose(qpos[a], qpos[a + 1], qpos[a + 2], qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6],
                    n[6 + 6 * k:12 + 6 * k], sp, sa, s, h, out[1 + k])


@njit(cache=True)
def _pairwise_sum(a):
    """np.add.reduce of a 1-D float64 array, the same bits: numpy's pairwise summation (below 8 elements in
    order; up to 128 in 8 interleaved partial sums; beyond, halves at a multiple of 8)."""
    n = a.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r = a[:8].copy()
        i = 8
        while i < n - n % 8:
            for j in range(8):
                r[j] += a[i + j]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a[:n2]) + _pairwise_sum(a[n2:])


# ------------------------------------------------------------------------------------------------ servo bus
# ring_state (int64): first entry, entries, has a previous read, the period's first physics step, any servo stuck.
# ring_times (float64): physics dt, read latency (the largest), time of the previous read.
# servo_const rows: count scale, velocity LSB, position report scale, load report scale, position zero, overload.

@njit(cache=True)
def _ring_capture(t, angles, torques, ring_t, ring_a, ring_q, st, max_latency):
    """`ServoReadout.capture` on a ring buffer: append, then drop the oldest while more than two are kept and
    the second is at least the latency old."""
    cap = ring_t.shape[0]
    if st[1] == cap:
        raise RuntimeError("servo readout ring buffer full")
    w = (st[0] + st[1]) % cap
    ring_t[w] = t
    ring_a[w] = angles
    ring_q[w] = torques
    st[1] += 1
    while st[1] > 2 and ring_t[(st[0] + 1) % cap] <= t - max_latency - 1e-9:
        st[0] = (st[0] + 1) % cap
        st[1] -= 1


@njit(cache=True)
def _servo_read(t, ring_t, ring_a, ring_q, st, times, prev_counts, prev_vel, sc, out_counts, out_vel, out_err):
    """`ServoReadout.read` then `Simulator._servo_states`: the newest sample at least the read latency old (the
    oldest kept if none is), its encoder counts, the velocity from the count difference since the previous read
    in the servo's LSB; positions and loads in counts (int16), errors (2 overloaded; a Dynamixel has no stuck
    flag: Simulator.reports_stuck)."""
    cap = ring_t.shape[0]
    ns = out_vel.shape[0]
    due = t - times[1] + 1e-9
    pick = st[0]
    for e in range(st[1]):
        r = (st[0] + e) % cap
        if ring_t[r] <= due:
            pick = r
    ts = ring_t[pick]
    fresh = st[2] != 0 and ts > times[2]
    for i in range(ns):
        a, q = ring_a[pick, i], ring_q[pick, i]
        counts = np.rint(a / sc[0, i])
        if fresh:
            raw = (counts - prev_counts[i]) * sc[0, i] / (ts - times[2])
            prev_vel[i] = np.rint(raw / sc[1, i]) * sc[1, i]
        elif st[2] == 0:
            prev_vel[i] = 0.0
        prev_counts[i] = counts
        out_vel[i] = prev_vel[i]
        out_err[i] = 2 if abs(q) >= sc[5, i] else 0    # no stuck flag (1) in a profile's world: reports_stuck
        p = np.rint(a / sc[2, i]) + sc[4, i]
        out_counts[i] = np.int16(min(max(p, -32768.0), 32767.0))
        p = np.rint(q / sc[3, i]) + 0.0
        out_counts[ns + i] = np.int16(min(max(p, -32768.0), 32767.0))
    times[2] = ts
    st[2] = 1
