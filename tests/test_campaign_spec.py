"""Campaign specs: expansion into runs, stable run keys, reproducible draws within the registry's bounds, and clear
refusals of bad specs (tools/campaign/spec.py)."""
from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from flightstack.parameters import ParameterRegistry
from tools.campaign.spec import WORLD_LISTS, WORLD_SCALARS, SpecError, load_spec, parse_spec
from tools.sitl.runner import BRIDGE_FAULTS

ROOT = Path(__file__).resolve().parents[1]
V = "test-version"


def test_the_example_specs_expand_as_the_issue_asks():
    smoke = load_spec(ROOT / "params/campaigns/smoke.yaml", V)
    assert len(smoke.runs) == 4
    c40 = load_spec(ROOT / "params/campaigns/hover_transform_40.yaml", V)
    assert len(c40.runs) == 40
    assert {(r.scenario, r.method) for r in c40.runs} == set(itertools.product(("hover", "transform"),
                                                                               ("proposed", "conventional")))
    assert sorted({r.seed for r in c40.runs}) == list(range(10))
    assert all(r.profile == "realistic" for r in c40.runs)
    grid = load_spec(ROOT / "params/campaigns/robustness_grid.yaml", V)
    assert len(grid.runs) == 3 * 3 * 2 * 5 and grid.grid_keys == ["mass-error", "mocap-latency"]


def test_grid_is_the_cartesian_product_and_groups_follow_it():
    spec = parse_spec({"scenarios": ["hover"], "methods": ["proposed", "conventional"], "seeds": "3..5",
                       "grid": {"POS_KP_Z": [2.0, 3.0], "mass-error": [0.0, 0.1]}}, "t", V)
    assert len(spec.runs) == 2 * 3 * 2 * 2
    cells = {(r.method, dict(r.sets)["POS_KP_Z"], dict(r.world)["mass-error"]) for r in spec.runs}
    assert len(cells) == 8
    for r in spec.runs:
        assert f"POS_KP_Z={dict(r.sets)['POS_KP_Z']}" in r.group and r.method in r.group
    # one group per (method, grid cell), each holding the three seeds
    by_group = {}
    for r in spec.runs:
        by_group.setdefault(r.group, []).append(r.seed)
    assert len(by_group) == 8 and all(sorted(s) == [3, 4, 5] for s in by_group.values())


def test_run_keys_are_stable_unique_and_follow_settings_and_code():
    raw = {"scenarios": ["hover", "transform"], "methods": ["proposed"], "seeds": {"start": 0, "count": 3}}
    a, b = parse_spec(raw, "t", V), parse_spec(raw, "t", V)
    assert [r.key for r in a.runs] == [r.key for r in b.runs]
    assert len({r.key for r in a.runs}) == len(a.runs)
    other_code = parse_spec(raw, "t", "another-version")
    assert not {r.key for r in a.runs} & {r.key for r in other_code.runs}
    changed = parse_spec({**raw, "set": {"POS_KP_Z": 3.0}}, "t", V)
    assert not {r.key for r in a.runs} & {r.key for r in changed.runs}
    # grouping is presentation: regrouping does not make a finished flight run again
    regrouped = parse_spec({**raw, "group_by": ["scenario"]}, "t", V)
    assert [r.key for r in regrouped.runs] == [r.key for r in a.runs]


def test_sitl_argv_carries_every_setting():
    spec = parse_spec({"scenarios": ["hover"], "seeds": [7], "duration": 4, "world": {"wind": "1.5:90",
                       "rotor-loss": ["2:0.5"]}, "set": {"POS_KP_Z": 3.0}, "profile": "ideal"}, "t", V)
    argv = spec.runs[0].sitl_argv("r.json", "f.tlog")
    s = " ".join(argv)
    for part in ("--scenario hover", "--seed 7", "--duration 4", "--wind 1.5:90", "--rotor-loss 2:0.5",
                 "--set POS_KP_Z=3.0", "--profile ideal", "--report r.json", "--log f.tlog"):
        assert part in s


@settings(max_examples=30, deadline=None)
@given(mean=st.floats(-100, 100), std=st.floats(0, 100))
def test_parameter_draws_never_leave_the_registry_bounds(mean, std):
    d = ParameterRegistry().definition("POS_KP_Z")
    spec = parse_spec({"scenarios": ["hover"], "seeds": {"start": 0, "count": 8},
                       "distributions": {"POS_KP_Z": {"normal": [mean, std]}}}, "t", V)
    for r in spec.runs:
        assert d.min <= dict(r.sets)["POS_KP_Z"] <= d.max


def test_draws_are_a_function_of_seed_and_name_only():
    a = parse_spec({"scenarios": ["hover"], "seeds": [0, 1, 2],
                    "distributions": {"mass-error": {"uniform": [-0.1, 0.1]}}}, "t", V)
    b = parse_spec({"scenarios": ["hover"], "seeds": [2, 1], "methods": ["conventional"],
                    "distributions": {"mass-error": {"uniform": [-0.1, 0.1]}}}, "t", V)
    da = {r.seed: dict(r.world)["mass-error"] for r in a.runs}
    db = {r.seed: dict(r.world)["mass-error"] for r in b.runs}
    assert da[1] == db[1] and da[2] == db[2]
    assert len(set(da.values())) == 3 and all(-0.1 <= v <= 0.1 for v in da.values())


@pytest.mark.parametrize("raw, message", [
    ({"world": {"wind": "fast"}}, "--wind 'fast': expected SPEED[:DIR_DEG]"),
    ({"world": {"turbulence": "light"}}, "turbulence needs a steady wind"),
    ({"world": {"wind": "3", "turbulence": "gale"}}, "invalid choice: 'gale'"),
    ({"profile": "nosuch"}, "unknown profile 'nosuch'"),
    ({"grid": {"rotor-loss": [["1:0.5"], ["7:0.5"]]}}, "rotor must be an integer in [0, 3]"),
    ({"world": {"event": ["3:nosuch"]}}, "unknown event 'nosuch'"),
    # a draw out of range on some seed only: that run is named
    ({"seeds": [0, 1, 2, 3], "distributions": {"mocap-dropout": {"uniform": [0.5, 1.5]}}},
     "--mocap-dropout 1."),
    ({"scenarios": ["grasp-box"], "robot": "params/robots/dragon_tri.yaml"}, "does not define"),
])
def test_a_run_that_dragon_sitl_would_refuse_is_refused_before_any_flight(raw, message):
    """Each world of the spec is checked as `dragon sitl` checks it before starting a process: otherwise every
    run of the campaign flies nothing and is recorded as an error."""
    with pytest.raises(SpecError) as e:
        parse_spec({"scenarios": ["hover"], **raw}, "bad.yaml", V)
    assert message in str(e.value) and "bad.yaml" in str(e.value) and "would be refused" in str(e.value)


def test_the_worlds_of_every_bridge_option_expand():
    spec = parse_spec({"scenarios": ["hover"], "world": {"wind": "3:90", "turbulence": "moderate",
                                                         "turbulence-model": "tustin", "altitude": 1500,
                                                         "temperature": 5, "physics": "mujoco"}}, "t", V)
    argv = spec.runs[0].sitl_argv("r.json")
    for opt, value in (("--turbulence", "moderate"), ("--turbulence-model", "tustin"), ("--altitude", "1500"),
                       ("--temperature", "5"), ("--wind", "3:90")):
        assert argv[argv.index(opt) + 1] == value
    assert set(BRIDGE_FAULTS) <= WORLD_SCALARS | WORLD_LISTS     # nothing dragon sitl passes is refused here


@pytest.mark.parametrize("raw, message", [
    ({"methods": ["proposed"]}, "scenarios"),
    ({"scenarios": ["nosuch"]}, "unknown scenario 'nosuch'"),
    ({"scenarios": ["hover"], "methods": ["pid"]}, "methods"),
    ({"scenarios": ["hover"], "seeds": [-1]}, "seed -1"),
    ({"scenarios": ["hover"], "seeds": [1, 1]}, "duplicates"),
    ({"scenarios": ["hover"], "grid": {"POS_KP_Z": [2.0, 99.0]}}, "POS_KP_Z"),
    ({"scenarios": ["hover"], "grid": {"NOSUCH_PARAM": [1.0]}}, "unknown flight parameter 'NOSUCH_PARAM'"),
    ({"scenarios": ["hover"], "world": {"gravity": 3}}, "neither a flight parameter"),
    ({"scenarios": ["hover"], "distributions": {"mass-error": {"beta": [1, 2]}}}, "uniform"),
    ({"scenarios": ["hover"], "distributions": {"mass-error": {"uniform": [0.2, 0.1]}}}, "LOW"),
    ({"scenarios": ["hover"], "set": {"POS_KP_Z": 3}, "grid": {"POS_KP_Z": [2.0]}}, "more than one"),
    ({"scenarios": ["hover"], "duration": -3}, "duration"),
    ({"scenarios": ["hover"], "timeout_s": 0}, "timeout_s"),
    ({"scenarios": ["hover"], "colour": "red"}, "unknown key(s) colour"),
    ({"scenarios": ["hover"], "robot": "/no/such/robot.yaml"}, "no such file"),
])
def test_bad_specs_are_refused_with_the_key_named(raw, message):
    with pytest.raises(SpecError, match=None) as e:
        parse_spec(raw, "bad.yaml", V)
    assert message in str(e.value) and "bad.yaml" in str(e.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(SpecError, match="cannot read"):
        load_spec(tmp_path / "missing.yaml", V)
    p = tmp_path / "bad.yaml"
    p.write_text("scenarios: [hover\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_spec(p, V)
    p.write_text("- hover\n")
    with pytest.raises(SpecError, match="mapping"):
        load_spec(p, V)


def test_the_command_refuses_a_bad_spec_before_anything_starts(tmp_path, capsys):
    from tools.cli import main
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios: [hover]\ngrid: {POS_KP_Z: [2.0, 99.0]}\n")
    assert main(["campaign", "run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "POS_KP_Z" in err and "bad.yaml" in err
    assert not (tmp_path / "out").exists()
    tune_bad = tmp_path / "tune.yaml"
    tune_bad.write_text("campaign: {scenarios: [hover]}\nsearch: {POS_KP_Z: {low: 0, high: 80}}\n")
    assert main(["tune", str(tune_bad), "--out", str(tmp_path / "t")]) == 2
    assert "POS_KP_Z" in capsys.readouterr().err and not (tmp_path / "t").exists()
    assert main(["campaign", "run", str(bad), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
