"""`dragon bench lockstep` (tools/bench_lockstep.py): the lockstep period split into the bridge, the two hand-offs and
the flight stack from the three parties' wall-clock stamps. Oracle: synthetic timelines whose parts are known, and a
real hover whose parts must add up to its periods and whose markers come once per 0.1 s."""
import json

import pytest

from tools.bench_lockstep import PARTS, period_parts, timeline_figures
from tools.cli import main

from .test_bad_input import refused

US = 1000   # ns


def _timelines(n=40, bridge=300, handoff=10, flight=400, command=50, marker_every=10, marker_extra=500):
    """n periods; in each marker period the frame waits `marker_extra` us longer for the flight stack (its marker
    work), and the driver reads a datagram just after the frame of that period went out."""
    b = {"command_in": [], "frame_out": []}
    f = {"bytes_in": [], "command_out": []}
    d = {"wait": [], "datagram_in": []}
    t = 1_000_000 * US
    for k in range(n + 1):
        b["command_in"].append(t)
        b["frame_out"].append(t + bridge * US)
        extra = marker_extra if k % marker_every == 0 else 0
        read = t + (bridge + handoff + extra) * US
        f["bytes_in"].append(read)
        f["command_out"].append(read + flight * US)
        if k % marker_every == 0:
            d["datagram_in"].append(t + (bridge + 1) * US)
            d["wait"].append(t + (bridge + 1 + 200) * US)      # 200 us of driver work
        t = read + (flight + command) * US
    return b, f, d


def test_parts_add_up_to_the_periods_and_are_the_ones_put_in():
    b, f, d = _timelines()
    parts = period_parts(b, f)
    assert parts.shape == (40, 4)
    periods = [b["command_in"][k + 1] - b["command_in"][k] for k in range(40)]
    assert parts.sum(axis=1).tolist() == periods
    fig = timeline_figures(b, f, d, bare_us_per_period=190.0)
    assert (fig["bridge_us_p50"], fig["frame_handoff_us_p50"], fig["flight_us_p50"],
            fig["command_handoff_us_p50"]) == (300.0, 10.0, 400.0, 50.0)
    assert fig["marker_periods"] == 4 and fig["quiet_period_us_p50"] == 760.0
    assert fig["marker_excess_us_per_period"] == 4 * 500 / 40       # only the marker periods cost more
    assert fig["driver_us_per_marker_p50"] == 200.0
    assert fig["period_vs_bare"] == round(fig["period_us_mean"] / 190.0, 3)
    assert sum(fig[f"{p}_vs_bare"] for p in PARTS) == pytest.approx(fig["period_vs_bare"], abs=0.003)


def test_a_read_that_beats_the_frames_stamp_is_a_handoff_of_zero_and_empty_timelines_are_refused():
    b, f, d = _timelines(n=5, handoff=-2, marker_extra=0)         # the flight read 2 us before the bridge stamped
    parts = period_parts(b, f) / US
    assert parts[:, 1].tolist() == [0.0] * 5 and parts[:, 0].tolist() == [298.0] * 5
    with pytest.raises(ValueError, match="no complete lockstep period"):
        timeline_figures({"command_in": [], "frame_out": []}, {"bytes_in": [], "command_out": []}, None, None)


def test_bench_lockstep_on_a_hover(capsys):
    assert main(["bench", "lockstep", "--hover-seconds", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["periods"] >= 0.95 * out["hover_sim_s"] * 100             # every 10 ms period but the last
    assert sum(out[f"{p}_us_mean"] for p in PARTS) == pytest.approx(out["period_us_mean"], abs=0.3)
    assert out["bridge_us_p50"] > 0 and out["flight_us_p50"] > 0 and out["command_handoff_us_p50"] > 0
    # a marker every 0.1 s of the loop's time, each read by the driver
    assert abs(out["marker_periods"] - out["periods"] / 10) <= 3 and out["driver_us_per_marker_p50"] > 0
    assert out["bare_us_per_period"] == pytest.approx(10 * out["mj_step_us_air"], abs=0.1)


def test_timelines_are_refused_where_there_is_no_lockstep():
    refused(["sim", "--timeline", "x.json"], "--timeline records the lockstep exchange: it needs --lockstep")
    refused(["fly", "--hal", "hardware", "--timeline", "x.json"], "needs --hal sitl")


def test_a_sitl_timeline_needs_the_lockstep_and_a_folder(tmp_path):
    from tools.errors import CommandError
    from tools.sitl.options import SitlOptions, check_flight
    with pytest.raises(CommandError, match="not with --realtime"):
        check_flight(SitlOptions("hover", realtime=True, timeline=str(tmp_path)))
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(CommandError, match="timeline"):
        check_flight(SitlOptions("hover", timeline=str(blocker)))
    check_flight(SitlOptions("hover", timeline=str(tmp_path / "new")))       # a folder to be made is fine
