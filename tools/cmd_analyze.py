"""`dragon analyze volume|stability ...`: controllability and stability analysis of a robot pose."""
from __future__ import annotations

import json

from tools.cli import CommandError


def register(sub) -> None:
    p = sub.add_parser("analyze", help="controllability and stability analysis")
    asub = p.add_subparsers(dest="analysis", metavar="ANALYSIS")
    asub.required = True
    v = asub.add_parser("volume", help="feasible control force polygon / torque convex minima (eqs 5-10, 77-81)")
    v.add_argument("--pose", default="normal", help="named pose of the robot description")
    v.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    v.add_argument("--gimbal-roll", default=None, metavar="PHI1,..,PHIN",
                   help="frozen gimbal rolls (rad) for f'_min and tau'_min")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.set_defaults(handler=run_volume)


def _parse_rolls(text: str, n: int) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise CommandError(f"--gimbal-roll {text!r}: expected {n} comma-separated numbers (rad)") from None
    if len(vals) != n:
        raise CommandError(f"--gimbal-roll {text!r}: expected {n} values (one per rotor), got {len(vals)}")
    return vals


def volume_report(desc, pose_name: str, rolls=None) -> dict:
    import numpy as np

    from flightstack.model.controllability import controllability
    from flightstack.model.robot_model import RobotModel

    pose = desc.pose(pose_name)
    model = RobotModel(desc).update(pose.q, np.zeros(desc.n_links), np.zeros(desc.n_links))
    model.set_pose_attitude(pose.body_rpy)
    f_min, tau_min = controllability(model)
    out = {"pose": pose_name, "n_rotors": desc.n_rotors, "mass_kg": model.mass, "f_min": f_min, "tau_min": tau_min}
    if rolls is not None:
        f_fix, tau_fix = controllability(model, fixed_roll=True, phi=np.asarray(rolls, float))
        out.update(gimbal_roll=list(rolls), f_min_fixed_roll=f_fix, tau_min_fixed_roll=tau_fix)
    return out


def run_volume(args) -> int:
    from params.robot_description import load_description

    desc = load_description(args.robot)
    rolls = _parse_rolls(args.gimbal_roll, desc.n_links) if args.gimbal_roll else None
    rep = volume_report(desc, args.pose, rolls)
    if args.json:
        print(json.dumps(rep))
    else:
        print(f"pose {rep['pose']}: f_min = {rep['f_min']:.4f}, tau_min = {rep['tau_min']:.4f} Nm")
        if rolls is not None:
            print(f"  rolls frozen at {rolls}: f'_min = {rep['f_min_fixed_roll']:.4f}, "
                  f"tau'_min = {rep['tau_min_fixed_roll']:.4f} Nm")
    return 0
