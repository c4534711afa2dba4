"""`dragon sitl compare`: options per method (world options passed through) and the side-by-side table."""
import argparse
import dataclasses

from tools.sitl import compare
from tools.sitl.runner import SitlOptions


def _args(**kw):
    base = dict(scenario="singular", duration=5.0, robot=None, params=None, set=["POS_KP_X=3"], seed=7,
                realtime=False, quiet=True, json=False)
    base.update(kw)
    return argparse.Namespace(**base)


def test_options_are_the_same_but_for_the_method():
    a = compare.options_for(_args(), "proposed")
    b = compare.options_for(_args(), "conventional")
    assert (a.method, b.method) == ("proposed", "conventional")
    assert dataclasses.replace(a, method="conventional") == b
    assert a.seed == 7 and a.sets == ["POS_KP_X=3"] and a.duration == 5.0


def test_world_options_named_like_sitl_fields_pass_through(monkeypatch):
    """A world option that dragon sitl gains later (e.g. --profile) reaches both flights without editing compare."""
    @dataclasses.dataclass
    class WithProfile(SitlOptions):
        profile: str = "ideal"
    monkeypatch.setattr(compare, "SitlOptions", WithProfile)
    opt = compare.options_for(_args(profile="realistic"), "conventional")
    assert opt.profile == "realistic" and opt.method == "conventional"
    assert compare.options_for(_args(), "proposed").profile == "ideal"      # not given: the default


def test_table_lists_both_methods_side_by_side():
    rep = {"completed": True, "passed": True, "crashed": False, "rms_pos_err_m": [0.01, 0.02, 0.003],
           "rms_att_err_rad": [0.004, 0.005, 0.006], "gimbal_roll_rate_rms_rad_s": 0.008,
           "oscillation": None, "gyro_band_power": [{"band_hz": [1.0, 3.0], "power": 6e-5}]}
    conv = dict(rep, passed=False, oscillation={"amplitude_rad": 0.05, "frequency_hz": 2.1, "axis": 0},
                gyro_band_power=[{"band_hz": [1.0, 3.0], "power": 2e-4}])
    table = compare.compare_table("singular", 7, {"proposed": rep, "conventional": conv})
    lines = table.splitlines()
    assert lines[0] == "scenario singular, seed 7"
    assert lines[1].split() == ["proposed", "conventional"]
    row = next(l for l in lines if l.startswith("oscillation"))
    assert row.split()[1] == "-" and "0.05 rad @ 2.1 Hz" in row
    band = next(l for l in lines if l.startswith("gyro power 1-3 Hz"))
    assert band.split()[-2:] == ["6e-05", "0.0002"]
    assert next(l for l in lines if l.startswith("passed")).split()[1:] == ["yes", "no"]
