"""`dragon analyze volume|stability ...`: controllability and stability analysis of a robot pose."""
from __future__ import annotations

import json

from tools.errors import CommandError


def register(sub) -> None:
    p = sub.add_parser("analyze", help="controllability and stability analysis")
    asub = p.add_subparsers(dest="analysis", metavar="ANALYSIS")
    asub.required = True
    v = asub.add_parser("volume", help="feasible control force polygon / torque convex minima (eqs 5-10, 77-81)")
    v.add_argument("--pose", default="normal", help="named pose of the robot description")
    v.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    v.add_argument("--gimbal-roll", default=None, metavar="PHI1,..,PHIN",
                   help="frozen gimbal rolls (rad) for f'_min and tau'_min")
    v.add_argument("--params", default=None, metavar="FILE",
                   help="flight parameter file for the singularity-avoidance bounds (default: the defaults)")
    v.add_argument("--plot", default=None, metavar="FILE.png",
                   help="draw the force polygons and torque convexes with their inscribed circle/sphere (Figs. 4, 7, 8)")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.set_defaults(handler=run_volume)
    s = asub.add_parser("stability", help="Routh-Hurwitz stability of the proposed and conventional methods "
                                          "(Appendices C-D: eqs 137, 147, 163; eqs 38-39)")
    s.add_argument("--pose", default="normal", help="named pose of the robot description")
    s.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    s.add_argument("--params", default=None, metavar="FILE",
                   help="flight parameter file (.parm/.params) for the gains (default: Table 2 defaults)")
    s.add_argument("--kd", default=None, metavar="K_PHI_D",
                   help="analyse with this servo damping k_phi,d (1/s) instead of the description's kd_roll")
    s.add_argument("--kd-sweep", action="store_true",
                   help="find by bisection the k_phi,d below which each method loses stability")
    s.add_argument("--kd-max", default=None, metavar="K", help="upper end of the k_phi,d sweep (1/s, default 1000)")
    s.add_argument("--kd-tol", default=None, metavar="TOL", help="bisection tolerance on k_phi,d (default 1e-6)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(handler=run_stability)
    g = asub.add_parser("grasp-force", help="maximum contact force of a two-point grasp with and without the vectored "
                                            "thrust as internal wrench (eqs 98-102, sec. 5.4.1)")
    g.add_argument("--width", required=True, metavar="W", help="object width (m) between the end-effector surfaces")
    g.add_argument("--q", default=None, metavar="Q1,..",
                   help="grasp joint angles (rad): all joints [q1_pitch, q1_yaw, ...] or the yaw joints only (pitch 0);"
                        " default: the planar trapezoid form for --width")
    g.add_argument("--f-bar", default=None, metavar="F",
                   help="lateral force bound f-bar of eq 101 (N; default GRASP_F_MAX, Table 2: 30; the paper's "
                        "sec. 5.4.1 case uses 10)")
    g.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    g.add_argument("--params", default=None, metavar="FILE",
                   help="flight parameter file for GRASP_* (default: Table 2 defaults)")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    g.set_defaults(handler=run_grasp_force)
    ml = asub.add_parser("module-loss", help="which poses can hover with one rotor module lost (level lift LP, "
                                             "vectored inner/outer bounds, tau_min of eqs 9-10 without it)")
    ml.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    ml.add_argument("--json", action="store_true", help="print one JSON object")
    ml.set_defaults(handler=run_module_loss)


def run_module_loss(args) -> int:
    from flightstack.control.degraded import module_loss_table
    from params.robot_description import load_description
    rows = module_loss_table(load_description(args.robot))
    if args.json:
        print(json.dumps({"module_loss": rows}))
        return 0
    print(f"{'pose':12s} {'lost':>4s} {'level lift N':>12s} {'max module N':>12s} {'vectored N (suff..nec)':>22s} "
          f"{'weight N':>8s} {'tau_min/N':>9s}  verdict")
    for r in rows:
        worst = r["hover_max_module_thrust_n"]
        print(f"{r['pose']:12s} {r['lost'] + 1:4d} {r['max_vertical_thrust_n']:12.1f} "
              f"{f'{worst:.1f}' if worst is not None else 'none':>12s} "
              f"{r['vectored_lift_inner_n']:10.1f} .. {r['vectored_lift_outer_n']:8.1f} {r['weight_n']:8.1f} "
              f"{r['tau_min_per_n']:9.3f}  {r['verdict']}")
    return 0


def _parse_rolls(text: str, n: int) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise CommandError(f"--gimbal-roll {text!r}: expected {n} comma-separated numbers (rad)") from None
    if len(vals) != n:
        raise CommandError(f"--gimbal-roll {text!r}: expected {n} values (one per rotor), got {len(vals)}")
    return vals


def volume_report(desc, pose_name: str, rolls=None, registry=None) -> dict:
    """Free-angle minima, the minima with the rolls frozen at the hover allocation and after singularity avoidance
    (tools.analyze_volume), and with --gimbal-roll the minima for the given frozen rolls."""
    import numpy as np

    from flightstack.model.controllability import controllability
    from flightstack.model.robot_model import RobotModel
    from flightstack.parameters import ParameterRegistry
    from tools.analyze_volume import volume_at_hover

    rep = volume_at_hover(desc, pose_name, registry or ParameterRegistry())
    if rolls is not None:
        pose = desc.pose(pose_name)
        model = RobotModel(desc).update(pose.q, np.asarray(rolls, float), np.zeros(desc.n_links))
        model.set_pose_attitude(pose.body_rpy)
        f_fix, tau_fix = controllability(model, fixed_roll=True, phi=np.asarray(rolls, float))
        rep.update(gimbal_roll=list(rolls), f_min_given_roll=f_fix, tau_min_given_roll=tau_fix)
    return rep


def run_volume(args) -> int:
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description

    desc = load_description(args.robot)
    desc.pose(args.pose)   # unknown pose: DescriptionError naming the known ones
    rolls = _parse_rolls(args.gimbal_roll, desc.n_links) if args.gimbal_roll else None
    registry = ParameterRegistry()
    if args.params:
        registry.load_file(args.params)
    if args.plot:
        from tools.out_paths import check_output_file
        check_output_file(args.plot, "--plot")
    rep = volume_report(desc, args.pose, rolls, registry)
    if args.plot:
        from tools.analyze_volume import plot_volume
        plot_volume(rep, args.plot)
        rep["plot"] = args.plot
    public = {k: v for k, v in rep.items() if not k.startswith("_")}
    if args.json:
        print(json.dumps(public))
    else:
        print(f"pose {rep['pose']}: free angles f_min = {rep['f_min']:.4f}, tau_min = {rep['tau_min']:.4f} Nm")
        if rep["locked_rotors"]:
            print(f"  gimbal lock (roll undefined by eq 52, fixed): rotor(s) "
                  f"{[i + 1 for i in rep['locked_rotors']]}; eq 86 offsets rotor {rep['offset_rotor'] + 1}")
        print(f"  rolls frozen at hover: f'_min = {rep['f_min_fixed_roll']:.4f} "
              f"(eq 79 as written: {rep['f_min_fixed_roll_eq79']:.4f}), "
              f"tau'_min = {rep['tau_min_fixed_roll']:.4f} Nm")
        state = (f"roll offset {rep['avoidance_roll_offset']:+.3f} rad" if rep["avoidance_active"]
                 else "not needed" if rep["f_min_fixed_roll"] >= rep["bounds"]["f_min"]
                 and rep["tau_min_fixed_roll"] >= rep["bounds"]["tau_min"] else "no offset helps")
        print(f"  after singularity avoidance ({state}): f'_min = {rep['f_min_after_avoidance']:.4f} "
              f"(eq 79 as written: {rep['f_min_after_avoidance_eq79']:.4f}), "
              f"tau'_min = {rep['tau_min_after_avoidance']:.4f} Nm")
        if not rep["bounds_met_after_avoidance"]:
            print(f"  WARNING: below the bounds f- = {rep['bounds']['f_min']:g} N, tau- = "
                  f"{rep['bounds']['tau_min']:g} Nm (eqs 82-83) after singularity avoidance")
        if rolls is not None:
            print(f"  rolls frozen at {rolls}: f'_min = {rep['f_min_given_roll']:.4f}, "
                  f"tau'_min = {rep['tau_min_given_roll']:.4f} Nm")
        if args.plot:
            print(f"  plot written to {args.plot}")
    return 0


def _positive(option: str, text: str, allow_zero: bool = False) -> float:
    import math
    try:
        v = float(text)
    except ValueError:
        raise CommandError(f"{option} {text!r}: expected a number") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise CommandError(f"{option} {text!r}: expected a finite number {'>= 0' if allow_zero else '> 0'}")
    return v


def _g(x: float) -> str:
    """A number for the text report; finite-difference noise below 1e-9 prints as 0."""
    return "0" if abs(x) < 1e-9 else f"{x:.4g}"


def _fmt_poles(pairs) -> str:
    out = []
    for re, im in pairs:
        out.append(f"{re:.4g}" if abs(im) < 1e-12 else f"{re:.4g}{'+' if im > 0 else '-'}{abs(im):.4g}j")
    return ", ".join(out)


def _print_stability(rep: dict) -> None:
    sv = rep["servo"]
    print(f"pose {rep['pose']}: k_phi,p = {sv['k_phi_p']:g} 1/s^2, k_phi,d = {sv['k_phi_d']:g} 1/s, "
          f"I_phi = {', '.join(f'{x:.4g}' for x in sv['I_phi'])} kg m^2")
    for name in ("beta", "gamma"):
        unit = " (rad/Nm)" if name == "beta" else ""
        rows = "; ".join(f"{ax} [{', '.join(_g(x) for x in v)}]" for ax, v in rep[name].items())
        print(f"  {name}{unit} per rotor: {rows}")
    c = ", ".join(f"{ax} {_g(v)}" for ax, v in rep["c"].items())
    print(f"  c (eq 157, rad/Nm): {c}; eq 168 bound |c| <= {rep['c_bound_eq168']:.4g}")
    sing = [i + 1 for i, s in enumerate(rep["hover"]["gimbal_singular"]) if s]
    if sing:
        print(f"  note: gimbal pitch ~ 90 deg at rotor(s) {sing}: their beta is an allocation singularity")
    for method in ("proposed", "conventional"):
        m = rep[method]
        print(f"{method}: {'STABLE' if m['stable'] else 'UNSTABLE'}")
        for ax, a in m["axes"].items():
            print(f"  {ax:<5} {'stable  ' if a['stable'] else 'UNSTABLE'} poles {_fmt_poles(m['poles'][ax])}")
        if method == "conventional":
            cond = ", ".join(f"{x:.4g}" for x in m["pole_condition"])
            print(f"  pole condition k_phi,d - k' > 0 (eqs 38-39) per rotor: [{cond}] "
                  f"{'holds' if m['pole_condition_ok'] else 'VIOLATED'}")
    sw = rep.get("kd_sweep")
    if sw:
        for method in ("conventional", "proposed"):
            r = sw[method]
            if r["lower"] is None:
                print(f"k_phi,d sweep, {method}: unstable at the nominal k_phi,d = {sw['nominal']:g}; "
                      f"stable intervals {r['stable_intervals']}")
                continue
            line = (f"k_phi,d sweep, {method}: loses stability below k_phi,d = {r['lower']:.6g} "
                    f"(stable on [{r['lower']:.6g}, {r['upper']:.6g}]")
            line += ")" if r["upper"] < sw["range"][1] else ", the end of the sweep)"
            if method == "conventional":
                line += f"; pole condition alone: k_phi,d > {r['pole_condition_lower']:.4g}"
            if r["lower_without_inertia_coupling"] is not None:
                line += f"; without the I_phi coupling: {r['lower_without_inertia_coupling']:.6g}"
            print(line)


def run_stability(args) -> int:
    from flightstack.analysis.stability import analyze_stability
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description

    desc = load_description(args.robot)
    desc.pose(args.pose)   # unknown pose: DescriptionError before any work
    registry = ParameterRegistry()
    if args.params:
        registry.load_file(args.params)
    kd = _positive("--kd", args.kd, allow_zero=True) if args.kd is not None else None
    kd_max = tol = None
    if args.kd_sweep:
        kd_max = _positive("--kd-max", "1000" if args.kd_max is None else args.kd_max)
        tol = _positive("--kd-tol", "1e-6" if args.kd_tol is None else args.kd_tol)
        nominal = desc.gimbal_servo.kd_roll if kd is None else kd
        if kd_max <= nominal:
            raise CommandError(f"--kd-max {args.kd_max}: must exceed the analysed k_phi,d = {nominal:g}")
        if tol >= kd_max:
            raise CommandError(f"--kd-tol {args.kd_tol}: must be smaller than --kd-max {kd_max:g}")
    elif args.kd_max is not None or args.kd_tol is not None:
        raise CommandError("--kd-max and --kd-tol only apply with --kd-sweep")
    rep = analyze_stability(desc, registry, args.pose, kd=kd, sweep_kd_max=kd_max, sweep_tol=tol or 1e-6)
    if not rep["hover"]["converged"]:
        raise CommandError(f"pose {args.pose!r}: the hover allocation did not converge; no linearisation to analyse")
    if args.json:
        print(json.dumps(rep))
    else:
        _print_stability(rep)
    return 0


def _parse_grasp_q(text: str, desc) -> list[float]:
    import math
    nj, ny = desc.n_joints, len(desc.joints)
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise CommandError(f"--q {text!r}: expected {nj} (all joints) or {ny} (yaw joints) comma-separated "
                           f"numbers (rad)") from None
    if not all(math.isfinite(v) for v in vals):
        raise CommandError(f"--q {text!r}: every joint angle must be finite")
    if len(vals) == ny:
        vals = [x for y in vals for x in (0.0, y)]
    elif len(vals) != nj:
        raise CommandError(f"--q {text!r}: expected {nj} values (all joints) or {ny} (yaw joints), got {len(vals)}")
    for j, joint in enumerate(desc.joints):
        for k, (name, lim) in enumerate((("pitch", joint.pitch_limit), ("yaw", joint.yaw_limit))):
            v = vals[2 * j + k]
            if not lim[0] <= v <= lim[1]:
                raise CommandError(f"--q: {joint.name} {name} {v:g} rad is outside its limits [{lim[0]:g}, {lim[1]:g}]")
    return vals


def run_grasp_force(args) -> int:
    from flightstack.grasp.config import GraspConfig
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description
    from tools.analyze_grasp import GraspInputError, grasp_force_report

    desc = load_description(args.robot)
    width = _positive("--width", args.width)
    registry = ParameterRegistry()
    if args.params:
        registry.load_file(args.params)
    cfg = GraspConfig.from_registry(registry)
    f_bar = _positive("--f-bar", args.f_bar, allow_zero=True) if args.f_bar is not None else cfg.f_bar
    if len(desc.end_effectors) < 2:
        raise CommandError(f"robot {desc.name!r}: a grasp needs two end effectors, the description has "
                           f"{len(desc.end_effectors)}")
    q = _parse_grasp_q(args.q, desc) if args.q is not None else None
    try:
        rep = grasp_force_report(desc, width, q, f_bar=f_bar, tau_max=cfg.tau_max, f_c_ref=cfg.f_c_ref,
                                 w1=cfg.w1, w2=cfg.w2)
    except (GraspInputError, ValueError) as e:
        raise CommandError(str(e)) from None
    if args.json:
        print(json.dumps(rep))
        return 0
    qs = ", ".join(f"{x:.4g}" for x in rep["q"])
    form = " (trapezoid form for the width)" if rep["q_from_width"] else ""
    print(f"grasp of a {width:g} m object, q = [{qs}] rad{form}; contact gap {rep['contact_gap_m']:.4g} m")
    if abs(rep["contact_gap_m"] - width) > 5e-3:
        print(f"  note: at these joint angles this robot's end-effector surfaces are {rep['contact_gap_m']:.4g} m "
              f"apart, not {width:g} m (its end effectors sit elsewhere than the paper's); the figures are for the "
              f"given angles")
    print(f"  f-bar {rep['f_bar_n']:g} N (eq 101), tau_max {rep['tau_max_nm']:g} Nm (eq 102)")
    ratio = rep["assisted_over_joint_only"]
    print(f"  max contact force, thrust assisted: {rep['f_c_max_thrust_assisted_n']:.4g} N; joint torques only: "
          f"{rep['f_c_max_joint_only_n']:.4g} N" + (f" (x{ratio:.3g})" if ratio else ""))
    if not rep["solver"]["success"]:
        print(f"  warning: SLSQP did not converge: {rep['solver']['message']}")
    jo = ", ".join(f"{x:.3f}" for x in rep["joint_torque_planned_joint_only_nm"]).replace("-0.000", "0.000")
    pa = ", ".join(f"{x:.3f}" for x in rep["joint_torque_planned_assisted_nm"]).replace("-0.000", "0.000")
    w = rep["weights"]
    print(f"  at f_c^ref = {rep['f_c_ref_n']:g} N (eq 93, W1 = {w['w1']:g}E, W2 = {w['w2']:g}E):"
          f" joint torques [{jo}] Nm joint-only, [{pa}] Nm with the internal wrench")
    return 0
