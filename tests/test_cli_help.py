"""The `dragon` command's help says what exists."""
import argparse

from tools.cmd_sitl import register
from tools.sitl.scenarios import SCENARIOS


def test_the_scenario_help_names_every_scenario():
    """`dragon sitl --help` lists the scenarios by hand (building the parser must not import the scenarios): each
    registered one is named there."""
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    sitl = parser._subparsers._group_actions[0].choices["sitl"]
    text = next(a.help for a in sitl._actions if "--scenario" in a.option_strings)
    assert [name for name in SCENARIOS if name not in text] == []


def test_version_names_ours_and_the_packages_the_results_depend_on(capsys):
    """`dragon --version` (for a bug report): the installed package's version, as AUTOPILOT_VERSION sends it, then
    Python's and the pinned packages'; exit 0, nothing else run."""
    from importlib import metadata

    import pytest

    from flightstack.link.gcs_link import _package_version
    from tools.cli import VERSION_PACKAGES, main
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out.strip()
    ours = metadata.version("dragon-flightstack")
    assert out.startswith(f"dragon {ours} (Python ") and tuple(int(p) for p in ours.split(".")[:3]) == _package_version()
    for name in VERSION_PACKAGES:
        assert f"{name} {metadata.version(name)}" in out
