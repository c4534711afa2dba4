"""Flight logs, figures: what an engineer looks at after a flight, one PNG each (`dragon log plot`,
`dragon sitl --plots`): position, attitude, rotors, body rates and their spectrum, joints, external wrench,
allocation, loop timing. Frames: ENU world / FLU body (MAVLink's NED/FRD converted here).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flightstack.link.encode import heading_enu
from params import frames

from .log_read import LogError, Tlog, read_tlog
from .log_summary import mode_timeline, param_events


@dataclass
class Figure:
    """A figure and the series it shows: {legend label: number of points} (written into the PNG's metadata)."""
    name: str
    fig: object
    series: dict[str, int] = field(default_factory=dict)


def _plot(ax, fig: Figure, t, y, label, **kw):
    ax.plot(t, y, label=label, **kw)
    fig.series[label] = int(len(t))


class Marks(list):
    """The mode timeline (a list, as mode_timeline returns it) plus the parameter changes, for marking plots."""

    def __init__(self, timeline: list[dict], params: list[dict] | None = None) -> None:
        super().__init__(timeline)
        self.params = list(params or [])


def _marks(ax, timeline, label: bool = False) -> None:
    """Mode changes as grey dotted lines and parameter changes as red dashed ones (named on the top axis when
    `label`), so the effect of a retuned gain lines up with the moment it was set."""
    prev = None
    for c in timeline:
        state = (c["mode"], c["armed"])
        if prev is not None and state != prev:
            ax.axvline(c["t"], color="0.6", lw=0.7, ls=":")
            if label:
                ax.text(c["t"], 1.0, f" {c['mode']}", transform=ax.get_xaxis_transform(), fontsize=7,
                        rotation=90, va="top", ha="left", color="0.35")
        prev = state
    groups: list[list[dict]] = []          # changes within 0.5 s of each other share one line (a file load)
    for p in getattr(timeline, "params", []):
        if groups and p["t"] - groups[-1][0]["t"] <= 0.5:
            groups[-1].append(p)
        else:
            groups.append([p])
    for g in groups:
        ax.axvline(g[0]["t"], color="tab:red", lw=0.8, ls="--", alpha=0.7)
        if label:
            text = ", ".join(f"{p['name']}={p['value']:g}" for p in g[:3]) + (f" +{len(g) - 3}" if len(g) > 3 else "")
            ax.text(g[0]["t"], 0.0, f" {text}", transform=ax.get_xaxis_transform(), fontsize=7,
                    rotation=90, va="bottom", ha="left", color="tab:red")


def _new(name: str, rows: int, title: str, height: float = 2.3):
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    f, axes = plt.subplots(rows, 1, figsize=(10, height * rows + 0.6), sharex=True, squeeze=False)
    f.suptitle(title)
    return Figure(name, f), [a[0] for a in axes]


def _finish(fig: Figure, axes, timeline) -> Figure:
    for i, ax in enumerate(axes):
        _marks(ax, timeline, label=(i == 0))
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7, ncol=4)
    axes[-1].set_xlabel("vehicle time t [s]")
    fig.fig.tight_layout()
    return fig


def _enu_rows(values) -> np.ndarray:
    a = np.asarray(values, dtype=float).reshape(-1, 3)
    return np.column_stack([a[:, 1], a[:, 0], -a[:, 2]])


def _flu_rows(values) -> np.ndarray:
    a = np.asarray(values, dtype=float).reshape(-1, 3)
    return np.column_stack([a[:, 0], -a[:, 1], -a[:, 2]])


def fig_position(log: Tlog, timeline) -> Figure | None:
    lp, cs = log.entries("LOCAL_POSITION_NED"), log.entries("DRAGON_CONTROL_STATUS")
    if not lp and not cs:
        return None
    fig, axes = _new("position", 4, "CoG position (ENU) with target and error e_r")
    if lp:
        t = np.array([e.t for e in lp])
        p = _enu_rows([(e.msg.x, e.msg.y, e.msg.z) for e in lp])
    if cs:
        tc = np.array([e.t for e in cs])
        tgt = _enu_rows([e.msg.cog_target for e in cs])
        err = _enu_rows([e.msg.pos_error for e in cs])
    else:
        pt = log.entries("POSITION_TARGET_LOCAL_NED")
        tc = np.array([e.t for e in pt])
        tgt = _enu_rows([(e.msg.x, e.msg.y, e.msg.z) for e in pt]) if pt else np.zeros((0, 3))
        err = None
    for i, axis in enumerate("xyz"):
        ax = axes[i]
        ax.set_ylabel(f"{axis} [m]")
        if lp:
            _plot(ax, fig, t, p[:, i], f"{axis}")
        if len(tc):
            _plot(ax, fig, tc, tgt[:, i], f"{axis} target", ls="--")
    axes[3].set_ylabel("e_r [m]")
    if err is not None:
        for i, axis in enumerate("xyz"):
            _plot(axes[3], fig, tc, err[:, i], f"e_r {axis}")
    return _finish(fig, axes, timeline)


def _attitude_rows(log: Tlog):
    aq = log.entries("ATTITUDE_QUATERNION")
    if aq:
        t = np.array([e.t for e in aq])
        rpy = np.array([frames.rpy_from_rot(frames.rot_ned_frd_to_enu_flu(frames.quat_to_rot(
            (e.msg.q1, e.msg.q2, e.msg.q3, e.msg.q4)))) for e in aq])
        return t, rpy
    at = log.entries("ATTITUDE")
    if at:
        t = np.array([e.t for e in at])
        rpy = np.array([frames.rpy_from_rot(frames.rot_ned_frd_to_enu_flu(frames.rot_from_rpy(
            e.msg.roll, e.msg.pitch, e.msg.yaw))) for e in at])
        return t, rpy
    return None


def fig_attitude(log: Tlog, timeline) -> Figure | None:
    att = _attitude_rows(log)
    cs = log.entries("DRAGON_CONTROL_STATUS")
    if att is None and not cs:
        return None
    fig, axes = _new("attitude", 4, "{CoG} attitude (ENU/FLU, ZYX) with target and error e_R")
    if cs:
        tc = np.array([e.t for e in cs])
        yaw_t = np.array([heading_enu(e.msg.yaw_target) for e in cs])
        err = _flu_rows([e.msg.att_error for e in cs])
    for i, name in enumerate(("roll", "pitch", "yaw")):
        ax = axes[i]
        ax.set_ylabel(f"{name} [deg]")
        if att is not None:
            _plot(ax, fig, att[0], np.degrees(att[1][:, i]), name)
        if cs:
            target = np.degrees(yaw_t) if i == 2 else np.zeros(len(tc))
            _plot(ax, fig, tc, target, f"{name} target" + ("" if i == 2 else " (level {CoG})"), ls="--")
    axes[3].set_ylabel("e_R [deg]")
    if cs:
        for i, name in enumerate(("roll", "pitch", "yaw")):
            _plot(axes[3], fig, tc, np.degrees(err[:, i]), f"e_R {name}")
    return _finish(fig, axes, timeline)


def fig_rotors(log: Tlog, timeline) -> Figure | None:
    cs = log.entries("DRAGON_CONTROL_STATUS")
    if not cs:
        return None
    n = max(int(e.msg.n_rotors) for e in cs)
    if n == 0:
        return None
    fig, axes = _new("rotors", 3, "Per-rotor thrust and vectoring angles (cf. paper Fig. 13 a/b)")
    t = np.array([e.t for e in cs])
    thrust = np.array([e.msg.thrust[:n] for e in cs])
    phi = np.degrees(np.array([e.msg.phi[:n] for e in cs]))
    theta = np.degrees(np.array([e.msg.theta[:n] for e in cs]))
    axes[0].set_ylabel("thrust lambda [N]")
    axes[1].set_ylabel("phi [deg]")
    axes[2].set_ylabel("theta [deg]")
    for i in range(n):
        _plot(axes[0], fig, t, thrust[:, i], f"lambda_{i + 1}")
        _plot(axes[1], fig, t, phi[:, i], f"phi_{i + 1}")
        _plot(axes[2], fig, t, theta[:, i], f"theta_{i + 1}")
    axes[0].set_title("(a) thrust", fontsize=9, loc="left")
    axes[1].set_title("(b) gimbal roll phi", fontsize=9, loc="left")
    axes[2].set_title("(b) gimbal pitch theta", fontsize=9, loc="left")
    return _finish(fig, axes, timeline)


def gyro_series(log: Tlog):
    """(t, rates FLU [N x 3], source) from ATTITUDE (or ATTITUDE_QUATERNION), None without either."""
    for mtype in ("ATTITUDE", "ATTITUDE_QUATERNION"):
        es = log.entries(mtype)
        if len(es) >= 2:
            t = np.array([e.t for e in es])
            rates = _flu_rows([(e.msg.rollspeed, e.msg.pitchspeed, e.msg.yawspeed) for e in es])
            return t, rates, mtype
    return None


def spectrum(t: np.ndarray, y: np.ndarray):
    """(frequencies Hz, amplitude spectral density per sqrt(Hz), sample rate Hz) of `y` resampled to a uniform
    grid at its median sampling interval (Welch, Hann windows); None with fewer than 16 samples."""
    from scipy.signal import welch
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, y = t[keep], y[keep]
    if len(t) < 16:
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return None
    grid = np.arange(t[0], t[-1], dt)
    yu = np.interp(grid, t, y)
    fs = 1.0 / dt
    f, pxx = welch(yu - yu.mean(), fs=fs, nperseg=min(256, len(yu)))
    return f, np.sqrt(pxx), fs


def fig_gyro(log: Tlog, timeline) -> Figure | None:
    g = gyro_series(log)
    if g is None:
        return None
    t, rates, source = g
    import matplotlib.pyplot as plt
    fig = Figure("gyro", plt.figure(figsize=(10, 7.5)))
    fig.fig.suptitle(f"Body rates (FLU, from {source}) and their spectrum (cf. paper Fig. 14)")
    ax1 = fig.fig.add_subplot(2, 1, 1)
    ax2 = fig.fig.add_subplot(2, 1, 2)
    armed = [c for c in timeline if c["armed"]]
    sel = np.ones(len(t), bool)
    if armed:   # the spectrum of the flight, not of the vehicle sitting on the ground
        t0 = armed[0]["t"]
        after = [c["t"] for c in timeline if c["t"] > t0 and not c["armed"]]
        sel = (t >= t0) & (t <= (after[0] if after else t[-1]))
        if sel.sum() < 16:
            sel = np.ones(len(t), bool)
    ax1.set_ylabel("rate [deg/s]")
    ax1.set_xlabel("vehicle time t [s]")
    fs = None
    for i, axis in enumerate(("x (roll)", "y (pitch)", "z (yaw)")):
        _plot(ax1, fig, t, np.degrees(rates[:, i]), f"omega_{axis}")
        sp = spectrum(t[sel], rates[sel, i])
        if sp is not None:
            f, asd, fs = sp
            ax2.semilogy(f[1:], np.degrees(asd[1:]), label=f"omega_{axis}")
            fig.series[f"spectrum: omega_{axis}"] = int(len(f) - 1)
    _marks(ax1, timeline, label=True)
    ax2.set_xlabel("frequency [Hz]" + (f" (samples at {fs:.1f} Hz; Nyquist {fs / 2:.1f} Hz)" if fs else ""))
    ax2.set_ylabel("ASD [deg/s/sqrt(Hz)]")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7, ncol=3)
    fig.fig.tight_layout()
    return fig


def fig_joints(log: Tlog, timeline) -> Figure | None:
    js = log.entries("DRAGON_JOINT_STATUS")
    if not js:
        return None
    n = max(int(e.msg.n_joints) for e in js)
    if n == 0:
        return None
    from tools.gcs.state import joint_names
    names = joint_names(n)
    fig, axes = _new("joints", 2, "Joint angles and torques")
    t = np.array([e.t for e in js])
    q = np.degrees(np.array([e.msg.q[:n] for e in js]))
    qt = np.degrees(np.array([e.msg.q_target[:n] for e in js]))
    tq = np.array([e.msg.torque[:n] for e in js])
    ts = np.array([e.msg.torque_static[:n] for e in js])
    axes[0].set_ylabel("angle [deg]")
    axes[1].set_ylabel("torque [Nm]")
    for i, name in enumerate(names):
        line = axes[0].plot(t, q[:, i], label=name)[0]
        fig.series[f"angle: {name}"] = len(t)
        axes[0].plot(t, qt[:, i], ls="--", color=line.get_color(), lw=0.8)
        fig.series[f"angle: {name} target"] = len(t)
        line = axes[1].plot(t, tq[:, i], label=name)[0]
        fig.series[f"torque: {name}"] = len(t)
        axes[1].plot(t, ts[:, i], ls="--", color=line.get_color(), lw=0.8)
        fig.series[f"torque: {name} static (eq 21)"] = len(t)
    axes[0].set_title("measured (solid), commanded (dashed)", fontsize=9, loc="left")
    axes[1].set_title("measured (solid), static model eq 21 (dashed)", fontsize=9, loc="left")
    return _finish(fig, axes, timeline)


def fig_wrench(log: Tlog, timeline) -> Figure | None:
    we = log.entries("DRAGON_WRENCH_ESTIMATE")
    if not we:
        return None
    fig, axes = _new("wrench", 3, "Estimated external wrench (eq 104) and object mass (eq 105)")
    t = np.array([e.t for e in we])
    f = _enu_rows([e.msg.force for e in we])
    tq = _flu_rows([e.msg.torque for e in we])
    axes[0].set_ylabel("force ENU [N]")
    axes[1].set_ylabel("torque FLU [Nm]")
    axes[2].set_ylabel("object mass [kg]")
    for i, axis in enumerate("xyz"):
        _plot(axes[0], fig, t, f[:, i], f"f_ex {axis}")
        _plot(axes[1], fig, t, tq[:, i], f"tau_ex {axis}")
    _plot(axes[2], fig, t, np.array([e.msg.object_mass for e in we]), "m_obj")
    return _finish(fig, axes, timeline)


def fig_allocation(log: Tlog, timeline) -> Figure | None:
    cs = log.entries("DRAGON_CONTROL_STATUS")
    if not cs:
        return None
    from tools.gcs.state import branch_mode
    fig, axes = _new("allocation", 4, "Allocation: guaranteed control force/torque, branch, stage 2 and eq 86")
    t = np.array([e.t for e in cs])
    axes[0].set_ylabel("force [N]")
    axes[1].set_ylabel("torque [Nm]")
    _plot(axes[0], fig, t, np.array([e.msg.f_min for e in cs]), "f_min")
    _plot(axes[0], fig, t, np.array([e.msg.f_min_fixed_roll for e in cs]), "f'_min (rolls fixed)", ls="--")
    _plot(axes[1], fig, t, np.array([e.msg.tau_min for e in cs]), "tau_min")
    _plot(axes[1], fig, t, np.array([e.msg.tau_min_fixed_roll for e in cs]), "tau'_min (rolls fixed)", ls="--")
    levels = {"normal": 0, "sr_inverse": 1, "singularity_avoidance": 2}
    _plot(axes[2], fig, t, np.array([levels[branch_mode(e.msg.branch)] for e in cs]), "branch", drawstyle="steps-post")
    axes[2].set_yticks([0, 1, 2], ["normal", "SR-inverse", "sing. avoid."])
    axes[2].set_ylim(-0.5, 2.5)
    # the D terms the bounded stage 2 withheld (||w_des - w_2||) and singularity avoidance's roll offset (rad)
    _plot(axes[3], fig, t, np.array([e.msg.s2_withheld for e in cs]), "s2 withheld")
    _plot(axes[3], fig, t, np.array([e.msg.sing_offset for e in cs]), "eq 86 offset [rad]", ls="--")
    return _finish(fig, axes, timeline)


def fig_loop(log: Tlog, timeline) -> Figure | None:
    ls = log.entries("DRAGON_LOOP_STATUS")
    if not ls:
        return None
    fig, axes = _new("loop", 2, "Control loop timing (per 1 s window)")
    t = np.array([e.t for e in ls])
    axes[0].set_ylabel("tick [us]")
    for fieldname, label in (("tick_us_p50", "p50"), ("tick_us_p99", "p99"), ("tick_us_max", "max")):
        _plot(axes[0], fig, t, np.array([getattr(e.msg, fieldname) for e in ls]), label)
    axes[1].set_ylabel("count per window")
    _plot(axes[1], fig, t, np.array([e.msg.long_loops for e in ls]), "long loops", drawstyle="steps-post")
    _plot(axes[1], fig, t, np.array([e.msg.overruns for e in ls]), "overruns", drawstyle="steps-post")
    return _finish(fig, axes, timeline)


FIGURES = (fig_position, fig_attitude, fig_rotors, fig_gyro, fig_joints, fig_wrench, fig_allocation, fig_loop)


def build_figures(log: Tlog) -> list[Figure]:
    """Every figure the log has data for (matplotlib figures; close them with matplotlib.pyplot.close)."""
    marks = Marks(mode_timeline(log), param_events(log)[0])
    return [f for f in (build(log, marks) for build in FIGURES) if f is not None]


def plot_log(tlog, out_dir, dpi: int = 110) -> list[Path]:
    """Read `tlog` (a path or a Tlog) and write one PNG per figure into `out_dir`; returns the paths. Each PNG's
    metadata holds its series and their point counts ("Series", JSON). LogError for an unreadable tlog."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    log = tlog if isinstance(tlog, Tlog) else read_tlog(tlog)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise LogError(f"cannot create {out}: {e.strerror or e}") from None
    paths = []
    for fig in build_figures(log):
        path = out / f"{fig.name}.png"
        try:
            fig.fig.savefig(path, dpi=dpi, metadata={"Title": f"{fig.name} - {log.path.name}",
                                                     "Software": "dragon log plot",
                                                     "Series": json.dumps(fig.series)})
        finally:
            plt.close(fig.fig)
        paths.append(path)
    return paths
