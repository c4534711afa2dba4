"""The allocation entry point of one control tick: proposed two-stage (sec. 3.3, with the strategies of sec. 3.6)
or conventional (eqs 31-32). One njit call per tick; both methods share every kernel.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .allocation import (
    apply_limits,
    conditioned_stage2_wrench,
    fixed_roll_minima,
    free_map_at,
    locked_rotors,
    refine_from_increment,
    refined_allocation,
    roll_fixed_map_and_points,
    rough_allocation_fixed,
    sr_inverse_allocation,
    vertical_rolls,
    wrench_residual,
)
from .joint_load import N_JR, internal_joint_torque_map, joint_aware_conditioned_increment, joint_aware_increment

METHOD_PROPOSED = 0
METHOD_CONVENTIONAL = 1

# branch bits (same values as the dialect's DRAGON_ALLOC_BRANCH)
BRANCH_TWO_STAGE = 1
BRANCH_CONVENTIONAL = 2
BRANCH_SR_INVERSE = 4
BRANCH_SINGULARITY = 8
BRANCH_SATURATED = 16
BRANCH_NOT_CONVERGED = 32

# cfg vector layout (AllocConfig.from_registry builds it)
CFG_TOL, CFG_ITER_MAX = 0, 1
CFG_SING_ENABLE, CFG_SING_F_MIN, CFG_SING_TAU_MIN, CFG_SING_DPHI, CFG_SING_DPHI_MAX = 2, 3, 4, 5, 6
CFG_SING_STEP, CFG_SING_HYST = 7, 8        # roll offset change per tick (rate * dt), hysteresis ticks
CFG_SR_ENABLE, CFG_SR_DLAM, CFG_SR_DW, CFG_SR_EPS0, CFG_SR_ITER = 9, 10, 11, 12, 13
CFG_THRUST_MIN, CFG_THRUST_MAX = 14, 15
CFG_LOCK_ANGLE = 16                        # gimbal-lock threshold (rad from theta = +-pi/2), 0 = no lock handling
CFG_S2_GAIN = 17                           # stage-2 force bound, times the free map's (0 = the paper's stage 2)
CFG_S2_JOINT = 18                          # joint-load weight mu of the stage-2 increment, 1/m^2 (0 = eq 65's)
CFG_S2_JOINT_BOUND = 19                    # 1: CFG_S2_GAIN's bound on the joint-aware cost, not the force alone
N_CFG = 20

# singularity-avoidance state carried across ticks
SING_ACTIVE, SING_SIGN, SING_OFFSET, SING_COUNTER, SING_TARGET = 0, 1, 2, 3, 4
N_SING = 5

# info vector layout
INFO_ITER = 0          # stage-1 Gauss-Newton steps
INFO_ITER_REFINED = 1  # stage-2 steps
INFO_RESIDUAL = 2      # ||w_des - Q lambda|| of the final (limited) command
INFO_SATURATED = 3     # 1 when a limit clipped the command
INFO_RESIDUAL_TR = 4   # stage-1 ||w_tr - Q lambda_tr||
INFO_CONVERGED = 5     # 1 when stage 1 reached the tolerance
INFO_BRANCH = 6        # BRANCH_* bits
INFO_F_FIXED = 7       # f'_min at the commanded rolls (stage-1 geometry: eqs 77-81 are functions of phi_des)
INFO_TAU_FIXED = 8     # tau'_min at the commanded rolls
INFO_F_FIXED_TR = 9    # f'_min at the stage-1 rolls before singularity avoidance
INFO_TAU_FIXED_TR = 10
INFO_SING_OFFSET = 11  # roll offset applied to rotor N_r/2 (rad, signed)
INFO_SR_EPS = 12       # eps_sr used by Alg. 1 (0 when not run)
INFO_SR_GAP = 13       # ||lambda - lambda_tr||_inf after Alg. 1
INFO_ITER_SING = 14    # Gauss-Newton steps of the fixed-roll re-solves (gimbal lock; eqs 87-89)
INFO_RESIDUAL_REFINED = 15  # stage-2 ||w_2 - Q lambda|| before Alg. 1 and limits (w_2: see INFO_S2_WITHHELD)
INFO_LOCKED = 16       # bitmask (as a float) of the gimbal-locked rotors whose rolls were fixed (bit i = rotor i)
INFO_SING_ROTOR = 17   # index of the rotor the roll offset of eq 86 was applied to (-1: none could be)
INFO_BOUND_UNMET = 18  # 1 when, with avoidance on, f'_min or tau'_min of the commanded rolls stays below its bound
INFO_S2_WITHHELD = 19  # ||w_des - w_2||: the part of the D terms the bounded stage 2 (CFG_S2_GAIN) did not realise
INFO_S2_JOINT_LOAD = 20  # ||J_int dF||, Nm: the stage-2 increment's joint torques beyond the rigid-body share (0: off)
N_INFO = 21

LOCK_ROLL_CANDIDATES = 12   # grid of locked-roll candidates over a half turn (phi and phi + pi span the same sets)


@njit(cache=True)
def _bound_score(f_fixed, tau_fixed, f_bound, tau_bound):
    """min of f'_min / f-bound and tau'_min / tau-bound: >= 1 when both bounds of eqs 82-83 hold."""
    return min(f_fixed / max(f_bound, 1e-9), tau_fixed / max(tau_bound, 1e-9))


@njit(cache=True)
def offset_rotor(locked):
    """The rotor eq 86 offsets: the N_r/2-th (index N_r/2 - 1), or, when its gimbal is locked (its roll moves no
    thrust), the unlocked rotor nearest to it (N_r/2, N_r/2 - 2, N_r/2 + 1, ...); -1 when every gimbal is locked."""
    n = locked.shape[0]
    k0 = n // 2 - 1 if n >= 2 else 0
    for d in range(n):
        for k in (k0 + d, k0 - d):
            if 0 <= k < n and not locked[k]:
                return k
    return -1


@njit(cache=True)
def _nearest_turn(c, ref, lo, hi):
    """c + j pi nearest to ref within [lo, hi] (c itself when no such turn fits)."""
    r = c + np.pi * np.round((ref - c) / np.pi)
    for cand in (r, r - np.pi, r + np.pi):
        if lo <= cand <= hi:
            return cand
    return c


@njit(cache=True)
def choose_locked_rolls(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, locked, phi_guess, cfg,
                        roll_lo, roll_hi, phi_lock):
    """Rolls for the gimbal-locked rotors (eq 52 leaves them undefined; their roll only turns the direction of the
    lateral force their pitch adds). As the lab's stack re-optimises locked rolls for the guaranteed minima
    (reference/jsk_dragon.md sec. 1.4, COBYLA on min FCT and FCF), each locked roll is chosen on a grid of
    LOCK_ROLL_CANDIDATES over a half turn to maximise min(f'_min / f-bound, tau'_min / tau-bound) of eqs 77-83 at the
    stage-1 geometry, one rotor after the other, two sweeps. The turn of the winner nearest the previous roll
    (phi_guess) within the roll limits is taken, approached by at most SING_STEP per tick. Writes phi_lock."""
    n = locked.shape[0]
    trial = phi.copy()
    f_bound, tau_bound = cfg[CFG_SING_F_MIN], cfg[CFG_SING_TAU_MIN]
    for i in range(n):
        if locked[i]:
            trial[i] = phi_guess[i]
    for _ in range(2):
        for i in range(n):
            if not locked[i]:
                continue
            best, best_c = -1.0, trial[i]
            for j in range(LOCK_ROLL_CANDIDATES):
                c = _nearest_turn(-0.5 * np.pi + np.pi * j / LOCK_ROLL_CANDIDATES, phi_guess[i], roll_lo[i],
                                  roll_hi[i])
                trial[i] = c
                f1, t1 = fixed_roll_minima(link_R, link_o, s_fixed, total_mass, gimbal, R_des, trial, theta)
                sc = _bound_score(f1, t1, f_bound, tau_bound)
                if sc > best + 1e-9:
                    best, best_c = sc, c
            trial[i] = best_c
    rate = cfg[CFG_SING_STEP]
    for i in range(n):
        phi_lock[i] = 0.0
        if locked[i]:
            d = trial[i] - phi_guess[i]
            phi_lock[i] = phi_guess[i] + min(max(d, -rate), rate)


@njit(cache=True)
def _fixed_solve(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess,
                 theta_guess, f_in, locked, phi_lock, k, phi_k, tol, iters, lam, phi, theta):
    """Stage 1 with the locked rolls fixed and rotor k's roll at phi_k (eqs 86-89)."""
    mask = locked.copy()
    vals = phi_lock.copy()
    mask[k] = True
    vals[k] = phi_k
    return rough_allocation_fixed(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des,
                                  phi_guess, theta_guess, f_in, mask, vals, tol, iters, lam, phi, theta)


@njit(cache=True)
def _offset_sign(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, theta_guess, f_in, cfg,
                 k, phi, locked, phi_lock):
    """Direction of the roll offset. Eq 84 keeps the side of the vertical roll v the stage-1 roll is on,
    sgn(phi - v); when phi sits almost on v (the singular poses themselves: |phi - v| of a few hundredths) that sign
    is decided by noise, so both directions are evaluated with Delta-phi and the one with the larger tau'_min
    (then f'_min) is taken; eq 84's sign wins ties and clear cases."""
    v = vertical_rolls(R_des, link_R)
    s84 = 1.0 if phi[k] - v[k] >= 0.0 else -1.0
    if abs(phi[k] - v[k]) > 0.1:
        return s84
    n = link_R.shape[0]
    cl, cp, ct = np.zeros(n), np.zeros(n), np.zeros(n)
    best, best_sign = -1.0, s84
    for sign in (s84, -s84):
        _fixed_solve(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_guess,
                     f_in, locked, phi_lock, k, phi[k] + sign * cfg[CFG_SING_DPHI], cfg[CFG_TOL],
                     int(cfg[CFG_ITER_MAX]), cl, cp, ct)
        f1, t1 = fixed_roll_minima(link_R, link_o, s_fixed, total_mass, gimbal, R_des, cp, ct)
        score = _bound_score(f1, t1, cfg[CFG_SING_F_MIN], cfg[CFG_SING_TAU_MIN])
        if score > best + 1e-9:
            best, best_sign = score, sign
    return best_sign


@njit(cache=True)
def _singularity_avoidance(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, theta_guess,
                           f_in, cfg, sing, lam_tr, phi, theta_tr, info, locked, phi_lock):
    """Sec. 3.6.2: with f'_min / tau'_min of the stage-1 rolls below the bounds (eqs 82-83), offset the roll of rotor
    N_r/2 by Delta-phi sgn(phi - v) (eqs 84-86), re-solve the others with that roll fixed (eqs 87-89), enlarging
    Delta-phi until both bounds hold (up to SING_DPHI_MAX). Switching on/off needs SING_HYST consecutive ticks, and
    the applied offset ramps by at most SING_STEP per tick, so phi never jumps. A gimbal-locked rotor N_r/2 (its
    roll turns no thrust) is replaced by the nearest unlocked one (offset_rotor); the locked rolls stay fixed at
    phi_lock in every re-solve. Updates lam_tr, phi, theta_tr."""
    n = link_R.shape[0]
    k = offset_rotor(locked)
    info[INFO_SING_ROTOR] = k
    if k < 0:
        return
    f_bound, tau_bound = cfg[CFG_SING_F_MIN], cfg[CFG_SING_TAU_MIN]
    need = info[INFO_F_FIXED_TR] < f_bound or info[INFO_TAU_FIXED_TR] < tau_bound
    active = sing[SING_ACTIVE] > 0.5
    if need != active:
        sing[SING_COUNTER] += 1.0
        if sing[SING_COUNTER] >= cfg[CFG_SING_HYST]:
            active = need
            sing[SING_ACTIVE] = 1.0 if active else 0.0
            sing[SING_COUNTER] = 0.0
            if active and sing[SING_OFFSET] <= 1e-12:
                sing[SING_TARGET] = 0.0
                sing[SING_SIGN] = _offset_sign(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal,
                                               R_des, theta_guess, f_in, cfg, k, phi, locked, phi_lock)
    else:
        sing[SING_COUNTER] = 0.0
    base = phi[k]
    cl, cp, ct = np.zeros(n), np.zeros(n), np.zeros(n)
    tol, iters = cfg[CFG_TOL], int(cfg[CFG_ITER_MAX])
    evaluated = -1.0
    if active and sing[SING_TARGET] >= 0.0:
        step = 0.5 * cfg[CFG_SING_DPHI]
        score0 = _bound_score(info[INFO_F_FIXED_TR], info[INFO_TAU_FIXED_TR], f_bound, tau_bound)
        if sing[SING_TARGET] == 0.0:
            # fresh activation: enlarge Delta-phi from SING_DPHI until both bounds hold (step 3 of sec. 3.6.2);
            # if none does, take the best candidate, and none at all if no offset improves on the plain rolls
            best, best_score = -1.0, score0
            cand = cfg[CFG_SING_DPHI]
            last = -1.0
            while cand <= cfg[CFG_SING_DPHI_MAX] + 1e-12:
                _fixed_solve(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi,
                             theta_guess, f_in, locked, phi_lock, k, base + sing[SING_SIGN] * cand, tol, iters, cl, cp,
                             ct)
                f1, t1 = fixed_roll_minima(link_R, link_o, s_fixed, total_mass, gimbal, R_des, cp, ct)
                sc = _bound_score(f1, t1, f_bound, tau_bound)
                last = cand
                if sc > best_score + 1e-9:
                    best, best_score = cand, sc
                if sc >= 1.0:
                    break
                cand += step
            sing[SING_TARGET] = best          # -1: searched, no offset helps (until the need goes away)
            evaluated = best if last == best else -1.0   # cl, cp, ct hold the last candidate evaluated
        else:
            # keep the found Delta-phi; refresh its allocation (the command once the ramp is done)
            _fixed_solve(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi,
                         theta_guess, f_in, locked, phi_lock, k, base + sing[SING_SIGN] * sing[SING_TARGET], tol,
                         iters, cl, cp, ct)
            evaluated = sing[SING_TARGET]
    elif not active:
        sing[SING_TARGET] = 0.0
    target = max(sing[SING_TARGET], 0.0)
    delta = target - sing[SING_OFFSET]
    rate = cfg[CFG_SING_STEP]
    sing[SING_OFFSET] += min(max(delta, -rate), rate)
    if sing[SING_OFFSET] > 1e-9:
        off = sing[SING_SIGN] * sing[SING_OFFSET]
        if abs(sing[SING_OFFSET] - evaluated) < 1e-12:      # ramp finished: the evaluated candidate is the command
            lam_tr[:] = cl
            phi[:] = cp
            theta_tr[:] = ct
            steps = 0
        else:
            steps, _ = _fixed_solve(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi,
                                    theta_guess, f_in, locked, phi_lock, k, base + off, tol, iters, lam_tr, phi,
                                    theta_tr)
        info[INFO_ITER_SING] += steps
        info[INFO_SING_OFFSET] = off
        info[INFO_BRANCH] += BRANCH_SINGULARITY
    else:
        sing[SING_OFFSET] = 0.0


@njit(cache=True)
def allocate(method, w_des, w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess,
             theta_guess, f_in, cfg, roll_lo, roll_hi, pitch_lo, pitch_hi, sing, lam, phi, theta, lam_tr, theta_tr,
             info, joint_rows=None):
    """Allocate (lambda, phi, theta) for the tick.

    proposed: stage 1 on w_tr gives phi (phi_des = phi_tr) and (lambda_tr, theta_tr); gimbal-locked rotors
    (CFG_LOCK_ANGLE) get their undefined rolls fixed (choose_locked_rolls) and stage 1 is re-solved around them;
    singularity avoidance may offset a roll (sec. 3.6.2; INFO_BOUND_UNMET when eqs 82-83 still fail); stage 2
    refines (lambda, theta) against the full w_des with phi fixed (eqs 62-69), so the D terms never move the rolls;
    with CFG_S2_GAIN > 0 (beyond the paper) against w_2, the part of w_des it can realise with at most that multiple
    of the free map's force change (conditioned_stage2_wrench); Alg. 1 (sec. 3.6.1) bounds the thrust gap to
    stage 1 (on w_2). INFO_RESIDUAL is always against w_des, the withheld part included. With CFG_S2_JOINT = mu > 0
    and the tick's joint rows (joint_load.joint_load_rows; beyond the paper) stage 2's initial increment is the one
    of the 2N - 6 dimensional family realising w_2 - w_tr that also keeps the joint torques beyond the rigid-body
    share small (joint_load.joint_aware_increment); omitted or empty rows, or mu = 0: eq 65's, bit for bit.
    conventional: all of (lambda, phi, theta) from w_des (eqs 31-32); lambda_tr/theta_tr = the same.
    Then the command is limited and the residual of what will actually be commanded is reported (info)."""
    tol, iters = cfg[CFG_TOL], int(cfg[CFG_ITER_MAX])
    info[:] = 0.0
    n = link_R.shape[0]
    if joint_rows is None:      # (a plain `is None` on the argument: numba prunes the branch it does not take)
        rows = np.zeros((0, N_JR))
    else:
        rows = joint_rows
    no_fixed = np.zeros(n, dtype=np.bool_)
    locked = no_fixed
    phi_lock = np.zeros(n)
    info[INFO_SING_ROTOR] = -1.0
    if method == METHOD_CONVENTIONAL:
        steps, err = rough_allocation_fixed(w_des, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal,
                                            R_des, phi_guess, theta_guess, f_in, no_fixed, phi_lock, tol, iters, lam,
                                            phi, theta)
        lam_tr[:] = lam
        theta_tr[:] = theta
        info[INFO_BRANCH] = BRANCH_CONVENTIONAL
    else:
        steps, err = rough_allocation_fixed(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal,
                                            R_des, phi_guess, theta_guess, f_in, no_fixed, phi_lock, tol, iters,
                                            lam_tr, phi, theta_tr)
        info[INFO_BRANCH] = BRANCH_TWO_STAGE
        locked = locked_rotors(R_des, link_R, cfg[CFG_LOCK_ANGLE])
        bits = 0.0
        for i in range(n):
            if locked[i]:
                bits += 2.0 ** i
        if bits > 0.0:
            # gimbal lock: eq 52 left these rolls undefined; fix them where the guaranteed minima are best
            choose_locked_rolls(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr, locked, phi_guess,
                                cfg, roll_lo, roll_hi, phi_lock)
            s1, err = rough_allocation_fixed(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal,
                                             R_des, phi_guess, theta_guess, f_in, locked, phi_lock, tol, iters,
                                             lam_tr, phi, theta_tr)
            info[INFO_ITER_SING] = s1      # a fixed-roll re-solve (with avoidance's, if any, added to it)
        info[INFO_LOCKED] = bits
    info[INFO_ITER] = steps
    info[INFO_RESIDUAL_TR] = err
    info[INFO_CONVERGED] = 1.0 if err <= tol else 0.0
    if err > tol:
        info[INFO_BRANCH] += BRANCH_NOT_CONVERGED
    f0, t0 = fixed_roll_minima(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr)
    info[INFO_F_FIXED_TR] = f0
    info[INFO_TAU_FIXED_TR] = t0
    if method != METHOD_CONVENTIONAL:
        if cfg[CFG_SING_ENABLE] > 0.5:
            _singularity_avoidance(w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des,
                                   theta_guess, f_in, cfg, sing, lam_tr, phi, theta_tr, info, locked, phi_lock)
        # w_2 = w_des (the paper), or with the stage-2 force change bounded (CFG_S2_GAIN; beyond the paper)
        w2 = conditioned_stage2_wrench(w_des, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi,
                                       theta_tr, cfg[CFG_S2_GAIN])
        info[INFO_S2_WITHHELD] = np.sqrt(np.sum((w_des - w2) ** 2))
        if cfg[CFG_S2_JOINT] > 0.0 and rows.shape[0] > 0:
            # the joint-load-aware increment of the same w_2 (beyond the paper; docs/gyro_bands.md sec. 7)
            Qt2, rotor_p = roll_fixed_map_and_points(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi,
                                                     theta_tr)
            J_int = internal_joint_torque_map(rows, R_des, rotor_p, Qt2, 2)
            if cfg[CFG_S2_JOINT_BOUND] > 0.5 and cfg[CFG_S2_GAIN] > 0.0:
                # the bound itself measured on the joint-aware cost against the free map's (w_2 changes with it)
                Qt = free_map_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr)
                J_free = internal_joint_torque_map(rows, R_des, rotor_p, Qt, 3)
                dF = joint_aware_conditioned_increment(Qt, Qt2, J_free, J_int, w_des - w_tr, cfg[CFG_S2_GAIN],
                                                       cfg[CFG_S2_JOINT])
                w2 = w_tr + Qt2 @ dF
                info[INFO_S2_WITHHELD] = np.sqrt(np.sum((w_des - w2) ** 2))
            else:
                dF = joint_aware_increment(Qt2, J_int, w2 - w_tr, cfg[CFG_S2_JOINT])
            info[INFO_S2_JOINT_LOAD] = np.sqrt(np.sum((J_int @ dF) ** 2))
            steps2, err2 = refine_from_increment(w2, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal,
                                                 R_des, phi, lam_tr, theta_tr, dF, tol, iters, lam, theta)
        else:
            steps2, err2 = refined_allocation(w2, w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass,
                                              gimbal, R_des, phi, lam_tr, theta_tr, tol, iters, lam, theta)
        info[INFO_ITER_REFINED] = steps2
        info[INFO_RESIDUAL_REFINED] = err2
        if cfg[CFG_SR_ENABLE] > 0.5:
            gap = 0.0
            for i in range(lam.shape[0]):
                gap = max(gap, abs(lam[i] - lam_tr[i]))
            if gap > cfg[CFG_SR_DLAM]:
                eps, gap2, _, _ = sr_inverse_allocation(w2, w_tr, link_R, link_o, s_fixed, total_mass, gimbal,
                                                        R_des, phi, lam_tr, theta_tr, cfg[CFG_SR_DLAM],
                                                        cfg[CFG_SR_DW], cfg[CFG_SR_EPS0], int(cfg[CFG_SR_ITER]),
                                                        lam, theta)
                info[INFO_BRANCH] += BRANCH_SR_INVERSE
                info[INFO_SR_EPS] = eps
                info[INFO_SR_GAP] = gap2
    if int(info[INFO_BRANCH]) & BRANCH_SINGULARITY:
        f1, t1 = fixed_roll_minima(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr)
    else:   # the rolls are the stage-1 rolls: same minima
        f1, t1 = f0, t0
    info[INFO_F_FIXED] = f1
    info[INFO_TAU_FIXED] = t1
    if method != METHOD_CONVENTIONAL and cfg[CFG_SING_ENABLE] > 0.5:
        info[INFO_BOUND_UNMET] = 1.0 if (f1 < cfg[CFG_SING_F_MIN] or t1 < cfg[CFG_SING_TAU_MIN]) else 0.0
    clipped = apply_limits(lam, phi, theta, cfg[CFG_THRUST_MIN], cfg[CFG_THRUST_MAX], roll_lo, roll_hi, pitch_lo,
                           pitch_hi)
    info[INFO_SATURATED] = 1.0 if clipped else 0.0
    if clipped:
        info[INFO_BRANCH] += BRANCH_SATURATED
    info[INFO_RESIDUAL] = wrench_residual(w_des, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des,
                                          lam, phi, theta)


def controllability_bound_text(info, f_bound: float, tau_bound: float, was_unmet: bool) -> tuple[bool, str | None]:
    """(unmet now, STATUSTEXT to announce or None) for the bounds of eqs 82-83 after singularity avoidance: the
    guaranteed minima of the commanded rolls (INFO_F_FIXED, INFO_TAU_FIXED) below f-/tau-underbar are announced
    once when they fall below and once when they recover, never silently."""
    unmet = bool(info[INFO_BOUND_UNMET] > 0.5)
    if unmet == was_unmet:
        return unmet, None
    if unmet:
        locked = int(info[INFO_LOCKED])
        lock = f", gimbal lock on rotor(s) {[i + 1 for i in range(64) if locked >> i & 1]}" if locked else ""
        return unmet, (f"ALLOC: tau'_min {info[INFO_TAU_FIXED]:.3f} Nm / f'_min {info[INFO_F_FIXED]:.3f} N "
                       f"below bounds {tau_bound:.3f} / {f_bound:.3f}{lock}")
    return unmet, "ALLOC: controllability bounds met again"
