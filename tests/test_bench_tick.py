"""`dragon bench tick --json` prints the flight tick's stage breakdown (times are reported, never asserted)."""
import json

import pytest

from tools.bench_tick import STAGES
from tools.cli import main


def test_bench_tick_json_contract(capsys):
    assert main(["bench", "tick", "--json", "--ticks", "100"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ticks"] == 100 and out["profile"] == "realistic"
    assert out["tick_us_p50"] > 0 and out["between_us_p50"] > 0 and out["next_frame_us_p50"] > 0
    assert out["period_us_p50"] == pytest.approx(out["tick_us_p50"] + out["between_us_p50"]
                                                 + out["next_frame_us_p50"], abs=0.2)
    # frame in -> command out: next_frame and the tick up to hal.write, less than the whole of them
    assert 0 < out["frame_to_command_us_p50"] < 1.5 * (out["tick_us_p50"] + out["next_frame_us_p50"])
    for _, _, name in STAGES:                       # every stage ran each tick of the hover and was timed
        assert out[f"{name}_us_p50"] > 0 and 0 < out[f"{name}_share"] < 1
    # stages that run one after the other in the tick cannot take more than the tick
    top = [n for _, _, n in STAGES if n != "failsafes.check"]
    assert sum(out[f"{n}_us_p50"] for n in top) < 1.5 * out["tick_us_p50"]


def test_bench_tick_refuses_too_few_ticks():
    from tools.bench_tick import tick_breakdown
    with pytest.raises(ValueError, match="allowed: >= 100"):
        tick_breakdown(ticks=10)
