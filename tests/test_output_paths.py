"""Output paths and bench arguments are refused before the work (tools/out_paths.py, tools/cmd_bench.py): a flight
is not flown for a report, tlog, plot folder or log folder that cannot be written, and `dragon sitl compare`
writes its --report (both flights') instead of ignoring it. An unwritable path here is one under a regular file
(refused whoever runs the suite: permission bits do not stop root)."""
import json

import pytest

from tools.errors import CommandError
from tools.out_paths import check_output_dir, check_output_file

from .test_bad_input import refused


@pytest.fixture
def blocker(tmp_path):
    """A regular file: nothing can be created below it."""
    f = tmp_path / "a_file"
    f.write_text("not a folder\n")
    return f


def test_a_writable_file_is_checked_without_a_trace(tmp_path):
    new = tmp_path / "sub" / "dir" / "report.json"
    assert check_output_file(new, "--report") == new
    assert not new.exists() and new.parent.is_dir()      # the folders the command would create, no file
    old = tmp_path / "old.json"
    old.write_text("kept\n")
    check_output_file(old, "--report")
    assert old.read_text() == "kept\n"


def test_an_unwritable_file_is_refused_naming_the_option(tmp_path, blocker):
    with pytest.raises(CommandError, match=r"^--log '.*a_file/x.tlog': '.*a_file' is a file, not a folder"):
        check_output_file(blocker / "x.tlog", "--log")
    with pytest.raises(CommandError, match="is a folder, not a file"):
        check_output_file(tmp_path, "--report")
    with pytest.raises(CommandError, match=r"^--plots '.*a_file': is a file, not a folder"):
        check_output_dir(blocker, "--plots")
    assert blocker.read_text() == "not a folder\n"


def test_a_folder_is_created_and_an_unwritable_one_refused(tmp_path, blocker):
    d = tmp_path / "plots" / "flight"
    assert check_output_dir(d, "--plots") == d and d.is_dir() and not any(d.iterdir())
    with pytest.raises(CommandError, match=r"^--keep-logs '.*a_file/logs': '.*a_file' is a file, not a folder"):
        check_output_dir(blocker / "logs", "--keep-logs")


@pytest.mark.parametrize("option,name", [("--report", "r.json"), ("--log", "f.tlog"), ("--plots", "plots"),
                                         ("--keep-logs", "logs")])
def test_sitl_refuses_an_output_it_could_not_write_before_flying(blocker, option, name):
    refused(["sitl", "--scenario", "hover", option, blocker / name], f"{option} '{blocker / name}'", "is a file, not a folder")


def test_compare_refuses_one_flights_outputs_and_checks_its_report(blocker, tmp_path):
    refused(["sitl", "compare", "--scenario", "hover", "--report", blocker / "r.json"], "--report", "is a file, not a folder")
    for option in ("--log", "--keep-logs", "--plots"):
        refused(["sitl", "compare", "--scenario", "hover", option, tmp_path / "x"], f"{option} is one flight's",
                "--method METHOD")


def test_compare_writes_both_reports_to_its_report(monkeypatch, tmp_path):
    """The glue only: each flight's report stands in for run_scenario's (the flights are tested elsewhere)."""
    from tools.sitl import compare
    flown = []

    def fake_run(opt):
        flown.append((opt.method, opt.report, opt.log, list(opt.gcs)))
        return {"method": opt.method, "completed": True, "crashed": False, "passed": opt.method == "proposed"}
    monkeypatch.setattr(compare, "run_scenario", fake_run)
    out = tmp_path / "cmp" / "both.json"
    from .test_gcs_support import run_cli
    rc, stdout, err = run_cli("sitl", "compare", "--scenario", "hover", "--report", out, "--gcs",
                              "udpout:127.0.0.1:14551", "--json")
    assert rc == 0, err
    both = json.loads(out.read_text())
    assert both == json.loads(stdout)
    assert both["scenario"] == "hover" and both["seed"] == 0
    assert both["proposed"]["passed"] and not both["conventional"]["passed"]
    # neither flight writes the file itself, and both get the extra ground-station output
    assert flown == [("proposed", None, None, ["udpout:127.0.0.1:14551"]),
                     ("conventional", None, None, ["udpout:127.0.0.1:14551"])]


def test_fly_analyze_and_sim_refuse_an_unwritable_output(blocker):
    refused(["fly", "--hal", "sitl", "--log", blocker / "f.tlog", "--duration", "0.5"], "--log", "is a file, not a folder")
    refused(["fly", "--hal", "sitl", "--summary", blocker / "s.json", "--duration", "0.5"], "--summary",
            "is a file, not a folder")
    refused(["analyze", "volume", "--pose", "normal", "--plot", blocker / "v.png"], "--plot", "is a file, not a folder")
    refused(["sim", "--render", blocker / "x.png", "--duration", "0.2"], "--render", "is a file, not a folder")


@pytest.mark.parametrize("argv,needle", [
    (["sitl", "--seconds", "-1"], "--seconds -1: must be a positive number of seconds"),
    (["sitl", "--seconds", "nan"], "--seconds nan"),
    (["sitl", "--hover-seconds", "0"], "--hover-seconds 0"),
    (["sitl", "--repeats", "0"], "--repeats 0: must be at least 1"),
    (["sitl", "--profile", "nosuch"], "unknown profile 'nosuch'"),
    (["loop", "--seconds", "-2"], "--seconds -2"),
    (["loop", "--rates", "abc"], "--rates 'abc': expected loop rates in Hz"),
    (["loop", "--rates", "100,nan"], "--rates '100,nan'"),
    (["tick", "--ticks", "50"], "--ticks 50: must be at least 100"),
    (["tick", "--profile", "nosuch"], "unknown profile 'nosuch'"),
    (["control", "--ticks", "5"], "--ticks 5: must be at least 10000"),
    (["manip", "--cases", "0"], "--cases 0: must be at least 5"),
    (["lockstep", "--hover-seconds", "-1"], "--hover-seconds -1"),
    (["lockstep", "--seed", "-3"], "seed"),
])
def test_bench_refuses_arguments_it_would_have_clipped_or_crashed_on(argv, needle):
    refused(["bench", *argv], needle)
