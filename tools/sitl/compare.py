"""`dragon sitl compare --scenario NAME`: fly a scenario with both control methods, same seed and world, and put the
two reports side by side (paper sec. 5.2: proposed against conventional)."""
from __future__ import annotations

import dataclasses
import json
import sys

from .runner import SitlOptions, run_scenario

METHODS = ("proposed", "conventional")


def options_for(args, method: str) -> SitlOptions:
    """SitlOptions for one method from the `dragon sitl` arguments. Any other argument named like a SitlOptions
    field (e.g. a world option such as --profile, where this build has it) is passed through unchanged."""
    opt = SitlOptions(scenario=args.scenario, duration=args.duration, method=method, robot=args.robot,
                      params=args.params, sets=list(args.set), seed=args.seed, realtime=args.realtime,
                      progress=sys.stderr.isatty() and not args.quiet)
    explicit = {"scenario", "duration", "method", "robot", "params", "sets", "seed", "realtime", "progress",
                "report", "log", "gcs", "keep_logs"}
    for f in dataclasses.fields(SitlOptions):
        if f.name not in explicit and hasattr(args, f.name):
            setattr(opt, f.name, getattr(args, f.name))
    return opt


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict) and "amplitude_rad" in v:
        return f"{v['amplitude_rad']:.3g} rad @ {v['frequency_hz']:.3g} Hz"
    return str(v)


def comparison_rows(reports: dict) -> list[tuple[str, list]]:
    """(label, [value per method]) of the figures the paper compares."""
    keys = ("completed", "passed", "crashed", "rms_pos_err_m", "rms_att_err_rad", "max_att_err_rad",
            "gimbal_roll_rate_rms_rad_s", "oscillation", "max_true_tilt_rad", "sim_time_s", "wall_time_s")
    rows = [(k, [reports[m].get(k) for m in METHODS]) for k in keys]
    bands = [reports[m].get("gyro_band_power") or [] for m in METHODS]
    for i, b in enumerate(bands[0]):
        lo, hi = b["band_hz"]
        rows.append((f"gyro power {lo:g}-{hi:g} Hz", [bb[i]["power"] if i < len(bb) else None for bb in bands]))
    return rows


def compare_table(scenario: str, seed: int, reports: dict) -> str:
    rows = comparison_rows(reports)
    w0 = max(len(r[0]) for r in rows)
    cells = [[_fmt(v) for v in vals] for _, vals in rows]
    w = [max(len(METHODS[i]), *(len(c[i]) for c in cells)) for i in range(len(METHODS))]
    lines = [f"scenario {scenario}, seed {seed}",
             "  ".join([" " * w0] + [m.ljust(w[i]) for i, m in enumerate(METHODS)])]
    for (label, _), c in zip(rows, cells):
        lines.append("  ".join([label.ljust(w0)] + [c[i].ljust(w[i]) for i in range(len(METHODS))]))
    return "\n".join(lines)


def run_compare(args) -> int:
    """Both methods, one after the other; exit 0 when both flights ran to their end without a crash (the
    conventional method failing the paper's criteria in a singular pose is a result, not an error)."""
    reports = {m: run_scenario(options_for(args, m)) for m in METHODS}
    if args.json:
        print(json.dumps({"scenario": args.scenario, "seed": args.seed, **reports}))
    else:
        print(compare_table(args.scenario, args.seed, reports))
    return 0 if all(r["completed"] and not r["crashed"] for r in reports.values()) else 1
