"""Report section of the plate manipulation (paper sec. 5.3, Table 3): the four SITL scenarios of
tools/sitl/scenario_plate.py flown with the proposed control, the final object yaw error beside Table 3's (Case 2:
previous planning, Case 3: Appendix E), and the plate trajectories (cf. Figs. 18 and 20)."""
from __future__ import annotations

from .registry import Figure, ReportContext, Row, SectionResult, section

# Table 3: final |psi_obj - psi_obj^des| (rad) with the proposed control (sec. 3)
PAPER_YAW = {("side", True): 0.03, ("side", False): 0.26, ("bottom", True): 0.02, ("bottom", False): 0.10}
POS_LIMIT = 0.05     # m along n_1 (the bound; the paper shows the goal reached in Figs. 18c, 20c)


def _fmt(v, unit: str, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f} {unit}"


def plate_rows(style: str, reports: dict) -> list[Row]:
    """Rows for one contact style; reports: feedback (bool) -> scenario report."""
    rows = []
    for feedback in (True, False):
        rep = reports.get(feedback)
        if rep is None:
            continue
        label = "Appendix E (object feedback)" if feedback else "previous planning (no object feedback)"
        paper = PAPER_YAW[(style, feedback)]
        yaw = rep.get("plate_final_yaw_err_rad")
        done = rep.get("manipulation_done", False) and not rep.get("crashed")
        if not done:
            verdict = (f"differs: the manipulation did not complete ({rep.get('error') or 'aborted'}; contact lost "
                       f"{rep.get('contact_lost_count')}x)")
        elif feedback:
            other = reports.get(False, {}).get("plate_final_yaw_err_rad")
            better = other is None or (yaw is not None and yaw < other)
            verdict = ("agrees" if yaw is not None and yaw <= paper + 1e-9 and better else
                       f"differs: {_fmt(yaw, 'rad')} vs the paper's {paper:g} rad"
                       + ("" if better else ", not better than without feedback"))
        else:
            verdict = "previous planning: larger than with feedback" if (
                yaw is not None and reports.get(True, {}).get("plate_final_yaw_err_rad") is not None
                and yaw > reports[True]["plate_final_yaw_err_rad"]) else "for comparison"
        rows.append(Row(f"{style} contact, {label}: final |psi - psi_des| (Table 3)", _fmt(yaw, "rad"),
                        f"{paper:g} rad", verdict))
        pos = rep.get("plate_final_pos_err_m")
        rows.append(Row(f"{style} contact, {label}: plate at its goal along n_1", _fmt(pos, "m"),
                        "reached (Figs. 18c / 20c)",
                        "agrees" if pos is not None and pos <= POS_LIMIT else f"differs: more than {POS_LIMIT} m"))
        rows.append(Row(f"{style} contact, {label}: end-effector height deviation, contact lost, QP p50/p99",
                        f"{_fmt(rep.get('ee_height_dev_m'), 'm')}, {rep.get('contact_lost_count')}x, "
                        f"{_fmt(rep.get('qp_us_p50'), 'us', 0)} / {_fmt(rep.get('qp_us_p99'), 'us', 0)}",
                        "small (Fig. 18d), steady contact", "for comparison"))
    return rows


def _plot(ctx: ReportContext, flights: dict, png: str) -> bool:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 7))
    drawn = False
    for col, style in enumerate(("side", "bottom")):
        for feedback in (True, False):
            rep = flights.get((style, feedback))
            traj = (rep or {}).get("plate_trajectory")
            if not traj or not traj.get("rows"):
                continue
            rows = traj["rows"]
            t = [r[0] for r in rows]
            lab = "object feedback" if feedback else "previous planning"
            axes[0][col].plot(t, [r[3] for r in rows], label=lab)
            axes[1][col].plot(t, [r[2] for r in rows], label=f"y, {lab}")
            axes[1][col].plot(t, [r[1] for r in rows], "--", label=f"x, {lab}")
            drawn = True
        axes[0][col].set_title(f"plate-{style}: object yaw (cf. Fig. {18 if style == 'side' else 20}a)")
        axes[0][col].set_ylabel("psi_obj (rad)")
        axes[1][col].set_title("object position (cf. Figs. 18b-c / 20b-c)")
        axes[1][col].set_ylabel("m")
        axes[1][col].set_xlabel("time since the command (s)")
        for a in (axes[0][col], axes[1][col]):
            a.grid(True, alpha=0.3)
            a.legend(fontsize=7)
    fig.tight_layout()
    if drawn:
        fig.savefig(ctx.out / png, dpi=90)
    plt.close(fig)
    return drawn


@section("plate", "Plate manipulation (sec. 5.3, Table 3)", "sec. 5.3, Table 3, Figs. 17-20, Appendix E",
         needs_flight=True)
def plate_section(ctx: ReportContext) -> SectionResult:
    res = SectionResult()
    flights = {}
    for style in ("side", "bottom"):
        for feedback in (True, False):
            name = f"plate-{style}" + ("" if feedback else "-prev")
            flights[(style, feedback)] = ctx.flight(name, "proposed")
        res.rows += plate_rows(style, {fb: flights[(style, fb)] for fb in (True, False)})
    if _plot(ctx, flights, "plate_trajectories.png"):
        res.figures.append(Figure("plate_trajectories.png", "Plate yaw and position during the manipulation "
                                                            "(object mocap pose as the flight stack sees it)"))
    res.notes.append("plate-bottom flies the `hatch` scene (sim_bridge/scenes.py; sec. 5.3.2, Fig. 19): the plate "
                     "rests at its two edges on raised 0.05 m rails, open underneath, its bottom face at 1.2 m (the "
                     "paper gives no height: ours lets the quad hover under the rails); the ball presses its bottom "
                     "face 0.05 m inside the leading edge with f_eta = 5 N, lifting that end off the rails, and pulls "
                     "the plate (sec. 5.3.2: \"pull the bottom surface\"); the body is planned clear under the "
                     "rails. A pulled plate trails the ball and is yaw-stable by itself, so the previous planning "
                     "turns it little too. Its sideways motion (n_2) is not controlled (Appendix E), and the rails "
                     "carry it only within their width of its start: plate_final_lateral_err_m is in each report.")
    res.notes.append("Table 3's Case 1 (the conventional control of Zhao et al. 2018a) is not flown here: our "
                     "scenarios use the proposed control (sec. 3) with both planning methods (Cases 2 and 3).")
    res.data = {f"plate-{s}{'' if fb else '-prev'}": {k: rep.get(k) for k in (
        "completed", "crashed", "manipulation_done", "plate_final_yaw_err_rad", "plate_final_pos_err_m",
        "ee_height_dev_m", "contact_lost_count", "qp_us_p50", "qp_us_p99")} for (s, fb), rep in flights.items()}
    return res
