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
