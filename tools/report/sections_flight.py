"""Report sections of the paper's flight experiments (sec. 5.2): `transform` (5.2.1, Figs. 13-14) and `singular`
(5.2.2, Figs. 15-16), each flown with every method of the report (same seed, same world)."""
from __future__ import annotations

from .registry import Figure, ReportContext, Row, SectionResult, section

PAPER_RMS = {   # (e_r m, e_R rad) of the real robot, sec. 5.2.1 / 5.2.2
    ("transform", "proposed"): ([0.07, 0.05, 0.03], [0.04, 0.03, 0.04]),
    ("transform", "conventional"): ([0.09, 0.05, 0.03], [0.03, 0.03, 0.05]),
    ("singular", "proposed"): ([0.06, 0.08, 0.02], [0.05, 0.03, 0.07]),
}


def _vec(v) -> str:
    return "-" if v is None else "[" + ", ".join(f"{x:.3f}" for x in v) + "]"


def _within(ours, paper) -> bool:
    return ours is not None and all(a <= b for a, b in zip(ours, paper))


def _plot_spectra(ctx: ReportContext, scenario: str, reports: dict, png: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2))
    for method, rep in reports.items():
        psd = rep.get("gyro_psd")
        if psd:
            a1.semilogy(psd["freq_hz"][1:], psd["psd_rad2_s2_hz"][1:], label=method)
    a1.set_xlabel("frequency (Hz)")
    a1.set_ylabel("gyro PSD, x+y+z ((rad/s)^2/Hz)")
    a1.set_title(f"{scenario}: gyro spectrum (cf. Fig. 14)")
    a1.legend()
    width = 0.8 / max(1, len(reports))
    for k, (method, rep) in enumerate(reports.items()):
        bands = rep.get("gyro_band_power") or []
        xs = [i + k * width for i in range(len(bands))]
        a2.bar(xs, [b["power"] or 0.0 for b in bands], width=width, label=method)
        a2.set_xticks([i + 0.4 - width / 2 for i in range(len(bands))],
                      [f"{b['band_hz'][0]:g}-{b['band_hz'][1]:g}" for b in bands])
    a2.set_yscale("log")
    a2.set_xlabel("band (Hz)")
    a2.set_ylabel("gyro power ((rad/s)^2)")
    a2.set_title("band power")
    a2.legend()
    fig.tight_layout()
    fig.savefig(ctx.out / png, dpi=90)
    plt.close(fig)


def _method_rows(scenario: str, reports: dict) -> list[Row]:
    rows = []
    for method, rep in reports.items():
        flown = rep["completed"] and not rep["crashed"]
        paper = PAPER_RMS.get((scenario, method))
        ours = f"{_vec(rep['rms_pos_err_m'])} m / {_vec(rep['rms_att_err_rad'])} rad"
        if not flown:
            verdict = f"did not complete: {rep.get('error')}"
        elif paper is None:
            verdict = "no real-robot RMS in the paper (it oscillated)"
        else:
            ok = _within(rep["rms_pos_err_m"], paper[0]) and _within(rep["rms_att_err_rad"], paper[1])
            verdict = "at or below the paper's real-robot RMS" if ok else "above the paper's real-robot RMS"
        rows.append(Row(f"{scenario}, {method}: RMS e_r / e_R", ours,
                        f"{_vec(paper[0])} m / {_vec(paper[1])} rad" if paper else "oscillates (Fig. 16b)", verdict))
    if {"proposed", "conventional"} <= reports.keys():
        p, c = reports["proposed"], reports["conventional"]
        rp, rc = p.get("gimbal_roll_rate_rms_rad_s"), c.get("gimbal_roll_rate_rms_rad_s")
        rows.append(Row(f"{scenario}: RMS gimbal roll rate, proposed / conventional",
                        f"{rp} / {rc} rad/s", "proposed smaller (Fig. 13a/b)",
                        "agrees" if rp is not None and rc is not None and rp < rc else "differs"))
        bp, bc = p.get("gyro_band_power") or [], c.get("gyro_band_power") or []
        for b1, b2 in zip(bp, bc):
            lo, hi = b1["band_hz"]
            if b1["power"] is None or b2["power"] is None:
                continue
            less = b1["power"] < b2["power"]
            rows.append(Row(f"{scenario}: gyro power {lo:g}-{hi:g} Hz, proposed / conventional",
                            f"{b1['power']:.3g} / {b2['power']:.3g} (rad/s)^2", "proposed less in every band (Fig. 14)",
                            "agrees" if less else ("differs (below 1 Hz: not part of the claim)" if hi <= 1.0
                                                   else "differs")))
    return rows


def _flights(ctx: ReportContext, scenario: str) -> dict:
    return {m: ctx.flight(scenario, m) for m in ctx.methods}


def _strip(rep: dict) -> dict:
    return {k: v for k, v in rep.items() if k not in ("events", "log_tail")}


@section("transform", "Aerial transformation, proposed against conventional", "sec. 5.2.1, Figs. 12-14",
         needs_flight=True)
def transform(ctx: ReportContext) -> SectionResult:
    reports = _flights(ctx, "transform")
    _plot_spectra(ctx, "transform", reports, "transform_gyro_spectrum.png")
    return SectionResult(rows=_method_rows("transform", reports),
                         figures=[Figure("transform_gyro_spectrum.png",
                                         "transform: gyro PSD and band powers of both methods (Fig. 14)")],
                         data={m: _strip(r) for m, r in reports.items()})


def stability_margins(ctx: ReportContext, pose: str = "rhombus") -> dict:
    """Routh-Hurwitz (Appendices C-D) of the conventional method in `pose`, with the k_phi,d interval it is stable
    on (dragon analyze stability --kd-sweep)."""
    from flightstack.analysis.stability import analyze_stability
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description

    desc = load_description(ctx.robot)
    rep = analyze_stability(desc, ParameterRegistry(), pose, sweep_kd_max=1000.0, sweep_tol=1e-4)
    conv = rep["kd_sweep"]["conventional"]
    return {"pose": pose, "k_phi_p": rep["servo"]["k_phi_p"], "k_phi_d": rep["servo"]["k_phi_d"],
            "conventional_stable": rep["conventional"]["stable"], "pole_condition": rep["conventional"]["pole_condition"],
            "conventional_kd_stable_interval": [conv["lower"], conv["upper"]],
            "proposed_kd_stable_interval": [rep["kd_sweep"]["proposed"]["lower"], rep["kd_sweep"]["proposed"]["upper"]]}


@section("singular", "Hover in the singular rhombus pose", "sec. 5.2.2, Figs. 15-16", needs_flight=True)
def singular(ctx: ReportContext) -> SectionResult:
    reports = _flights(ctx, "singular")
    _plot_spectra(ctx, "singular", reports, "singular_gyro_spectrum.png")
    rows = _method_rows("singular", reports)
    notes, data = [], {m: _strip(r) for m, r in reports.items()}
    conv = reports.get("conventional")
    if conv is not None:
        osc = conv.get("oscillation")
        if osc:
            rows.append(Row("singular, conventional: sustained oscillation (Fig. 16b)",
                            f"{osc['amplitude_rad']:.3f} rad at {osc['frequency_hz']:.2f} Hz",
                            "significant oscillation about x", "agrees: the conventional method oscillates"))
        else:
            m = stability_margins(ctx)
            data["stability_margins"] = m
            lo, hi = m["conventional_kd_stable_interval"]
            rows.append(Row("singular, conventional: sustained oscillation (Fig. 16b)", "none detected",
                            "significant oscillation about x",
                            f"differs: with this world's servo (k_phi,p {m['k_phi_p']:g}, k_phi,d {m['k_phi_d']:g}) "
                            f"Routh-Hurwitz finds the conventional method stable for k_phi,d in [{lo:.3g}, {hi:.3g}]"))
            notes.append(f"The conventional method did not oscillate in the rhombus. Appendices C-D "
                         f"(dragon analyze stability --pose rhombus --kd-sweep): stable for k_phi,d in "
                         f"[{lo:.4g}, {hi:.4g}] 1/s against the servo's {m['k_phi_d']:g}; the pole condition "
                         f"k_phi,d - k' > 0 (eqs 38-39) per rotor {[round(x, 3) for x in m['pole_condition']]}. "
                         f"To oscillate, the servo's damping would have to fall below {lo:.3g} 1/s (or exceed "
                         f"{hi:.3g}), or unmodelled servo dynamics (delay, backlash, torque limits) would have to "
                         f"remove that margin; the world was not tuned toward either.")
    return SectionResult(rows=rows, figures=[Figure("singular_gyro_spectrum.png",
                                                    "singular: gyro PSD and band powers of both methods")],
                         notes=notes, data=data)
