"""Report sections of the controllability analysis (Figs. 4, 7, 8 and the gimbal-locked vertical pose)."""
from __future__ import annotations

from .registry import Figure, ReportContext, Row, SectionResult, section


def _volume(ctx: ReportContext, pose: str, png: str):
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description
    from tools.analyze_volume import plot_volume, volume_at_hover

    rep = volume_at_hover(load_description(ctx.robot), pose, ParameterRegistry())
    plot_volume(rep, str(ctx.out / png))
    return rep, {k: v for k, v in rep.items() if not k.startswith("_")}


def _close(ours: float, paper: float, rel: float) -> bool:
    return abs(ours - paper) <= rel * abs(paper)


@section("fig4", "Feasible control volume, normal form", "Fig. 4 (eqs 5-10)")
def fig4(ctx: ReportContext) -> SectionResult:
    rep, data = _volume(ctx, "normal", "fig4_normal_volume.png")
    return SectionResult(
        rows=[Row("f_min, tau_min with free angles, normal form (Fig. 4)",
                  f"{rep['f_min']:.3f} N (normalised), {rep['tau_min']:.3f} Nm",
                  "drawn, no number given",
                  "shape only: the paper's polygon is the square of eq 5's unit generators, as ours"),
              Row("f'_min, tau'_min with the rolls frozen, normal form",
                  f"{rep['f_min_fixed_roll']:.3f}, {rep['tau_min_fixed_roll']:.3f} Nm",
                  "not singular (sec. 3.6.2)",
                  "agrees: above the bounds, no avoidance" if not rep["avoidance_active"] else
                  "differs: avoidance ran in the normal form")],
        figures=[Figure("fig4_normal_volume.png", "Normal form: force polygons and torque convexes (free angles, "
                                                  "rolls frozen at hover, after avoidance)")],
        data=data)


@section("fig7_8", "Singular rhombus: rolls frozen, then singularity avoidance", "Figs. 7-8 (eqs 77-89)")
def fig7_8(ctx: ReportContext) -> SectionResult:
    rep, data = _volume(ctx, "rhombus", "fig7_8_rhombus_volume.png")
    t0, t1 = rep["tau_min_fixed_roll"], rep["tau_min_after_avoidance"]
    f0, f1 = rep["f_min_fixed_roll"], rep["f_min_after_avoidance"]
    e0, e1 = rep["f_min_fixed_roll_eq79"], rep["f_min_after_avoidance_eq79"]
    rows = [
        Row("tau'_min rhombus, rolls frozen at hover (Fig. 7)", f"{t0:.3f} Nm", "0.02 Nm",
            "agrees: singular about x and z" if _close(t0, 0.02, 0.5) else "differs"),
        Row("tau'_min after singularity avoidance (Fig. 8)", f"{t1:.3f} Nm", "0.26 Nm",
            ("agrees" if _close(t1, 0.26, 0.2) else
             ("lower" if t1 < 0.26 else "higher") + ": our search stops at the first Delta-phi meeting tau- = "
             f"{rep['bounds']['tau_min']:g} Nm (Delta-phi {abs(rep['avoidance_roll_offset']):.2f} rad), the "
             "paper does not give its bound; both lift tau'_min by an order of magnitude")),
        Row("f'_min rolls frozen -> after avoidance, exact d u/d theta generators", f"{f0:.3f} -> {f1:.3f} N",
            "0.41 -> 0.31 N", "differs: exact form; ours rises where the paper's falls (see eq 79 row)"),
        Row("f'_min rolls frozen -> after avoidance, eq 79 as written", f"{e0:.3f} -> {e1:.3f} N",
            "0.41 -> 0.31 N",
            "differs: eq 79 takes the lateral direction from link yaw + roll only, valid for level links; the "
            "rhombus links lie in a vertical plane, where neither form reproduces the paper's polygon without its "
            "exact geometry (the rhombus joint angles and mass layout are not given)"),
    ]
    return SectionResult(rows=rows, figures=[Figure("fig7_8_rhombus_volume.png",
                                                    "Rhombus: free angles, rolls frozen at hover (Fig. 7), after "
                                                    "singularity avoidance (Fig. 8)")], data=data)


@section("vertical", "Gimbal lock in the vertical pose", "sec. 3.6.2, eq 52 undefined")
def vertical(ctx: ReportContext) -> SectionResult:
    rep, data = _volume(ctx, "vertical", "vertical_volume.png")
    ok = rep["bounds_met_after_avoidance"]
    return SectionResult(
        rows=[Row("vertical: tau'_min locked rolls -> after avoidance",
                  f"{rep['tau_min_fixed_roll']:.3f} -> {rep['tau_min_after_avoidance']:.3f} Nm "
                  f"(locked rotors {[i + 1 for i in rep['locked_rotors']]}, offset rotor {rep['offset_rotor'] + 1})",
                  f"bound tau- {rep['bounds']['tau_min']:g} Nm (lab fctmin_thresh)",
                  "meets the bound" if ok else "below the bound: announced by STATUSTEXT in flight")],
        figures=[Figure("vertical_volume.png", "Vertical pose with the gimbal-locked rolls fixed")], data=data)
