"""A recorded lockstep SITL flight, reduced to one digest per stream, to prove that a change of the HAL boundary
changes no bit of a flight (issue 16: "recorded SITL flights replay bit-identical through the new interface").

`record_flight()` flies the in-process SITL (tools/sitl/inprocess.py, seed fixed): take-off, hover, a transform to
the "transformed" pose and back in flight. The digests are SHA-256 over every actuator command the bridge received
(frame_seq, time, armed, torque mask, every duty's and count's exact bytes) and over the ground truth of every
frame (float64 bytes). Run as a script, it writes tests/fixtures/hal_replay.json; the fixture in the repository
was recorded with the code of main before the HAL interface (commit 0c1471d).
"""
from __future__ import annotations

import hashlib
import json
import struct
import sys
from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).parent / "fixtures" / "hal_replay.json"
SEED = 7


def record_flight() -> dict:
    from flightstack.link.modes import FlightMode
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description
    from tools.sitl.inprocess import InProcessSitl

    registry = ParameterRegistry()
    # the fixture's flight predates the joint reaction feed-forward and the CoG offset tracker (issue 11 item 3,
    # cogxf), which change the transform's commands by design; off, the controller computes what it did then, so
    # the digests still prove the HAL boundary changes no bit
    registry.set("ATT_JOINT_FF", 0)
    registry.set("ATT_COG_TRACK", 0)
    # likewise stage 2's bounded force change (issue 12, cmp12; 0 = the paper's stage 2, which the fixture flew)
    registry.set("ALLOC_S2_GAIN", 0.0)
    # and stage 2's joint-load-aware increment and the reaction in stage 2 (issue 12, 0 = eq 65 / in w_tr)
    registry.set("ALLOC_S2_JOINT", 0.0)
    registry.set("ATT_JOINT_FF_S2", 0)
    # and the ESC driver's voltage blend (0 = the firmware's nearest table, which the fixture's driver used; the
    # in-process ideal world then inverts that map, as it did)
    registry.set("ESC_V_BLEND", 0)
    # and the torque observer from a pivot at lift-off (0 = from AIRBORNE_HEIGHT only, as the fixture flew)
    registry.set("TKOFF_PIVOT_TILT", 0.0)
    s = InProcessSitl(load_description(), registry, seed=SEED)
    commands, truth = hashlib.sha256(), hashlib.sha256()
    n = [0]
    read_command = s._read_command

    def recording_read():
        cmd = read_command()
        commands.update(struct.pack("<IQBI", cmd.frame_seq, cmd.time_usec, cmd.armed, cmd.servo_torque_enable))
        commands.update(np.ascontiguousarray(cmd.esc_duty, dtype=np.float64).tobytes())
        commands.update(np.ascontiguousarray(cmd.servo_target, dtype=np.int64).tobytes())
        n[0] += 1
        gt = s.sim.last_frame.truth
        for a in (gt.root_position, gt.root_q, gt.cog_position, gt.cog_velocity, gt.root_rates):
            truth.update(np.asarray(a, dtype=np.float64).tobytes())
        return cmd
    s._read_command = recording_read
    try:
        c = s.vehicle.commander
        s.run_for(0.5)
        assert c.arm(False).ok
        s.run_for(0.1)
        assert c.takeoff(1.0).ok
        assert s.run_for(20.0, until=lambda: c.mode == FlightMode.HOVER)
        s.run_for(2.0)
        assert c.transform("transformed", 0.0).ok
        s.run_for(6.0)
        gt = s.frame.ground_truth
        return {"seed": SEED, "commands": n[0], "commands_sha256": commands.hexdigest(),
                "truth_sha256": truth.hexdigest(), "final_cog_enu": [float(x) for x in gt.cog_position],
                "mode": c.mode.name}
    finally:
        s.close()


if __name__ == "__main__":
    out = record_flight()
    FIXTURE.write_text(json.dumps(out, indent=1) + "\n")
    json.dump(out, sys.stdout, indent=1)
