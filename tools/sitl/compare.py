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
    # --report is both flights' (run_compare writes it); --log and --keep-logs are refused (check_compare_args)
    explicit = {"scenario", "duration", "method", "robot", "params", "sets", "seed", "realtime", "progress",
                "report", "log", "keep_logs"}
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


# one file per flight would need a name per method: these are refused, with the form that gives them
PER_FLIGHT_OUTPUTS = (("log", "--log"), ("keep_logs", "--keep-logs"), ("plots", "--plots"))


def check_compare_args(args) -> None:
    """What `compare` cannot do is refused before either flight (CommandError), and --report is checked
    writable: the two reports are written there together (the --json object)."""
    from tools.errors import CommandError
    from tools.out_paths import check_output_file
    for name, option in PER_FLIGHT_OUTPUTS:
        if getattr(args, name, None):
            raise CommandError(f"{option} is one flight's; compare flies two: fly each method with dragon sitl "
                               f"--scenario {args.scenario} --method METHOD {option} ...")
    if getattr(args, "report", None):
        check_output_file(args.report, "--report")


def run_compare(args) -> int:
    """Both methods, one after the other; exit 0 when both flights ran to their end without a crash (the
    conventional method failing the paper's criteria in a singular pose is a result, not an error). --report:
    the --json object, both reports in it."""
    check_compare_args(args)
    reports = {m: run_scenario(options_for(args, m)) for m in METHODS}
    both = {"scenario": args.scenario, "seed": args.seed, **reports}
    if getattr(args, "report", None):
        try:
            with open(args.report, "w") as f:
                f.write(json.dumps(both, indent=2) + "\n")
        except OSError as e:     # checked before the flights; gone since: said, and the reports still printed
            print(f"dragon sitl: --report {args.report!r}: {e.strerror or e}; the reports are on stdout only",
                  file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps(both))
    else:
        print(compare_table(args.scenario, args.seed, reports))
    return 0 if all(r["completed"] and not r["crashed"] for r in reports.values()) else 1
