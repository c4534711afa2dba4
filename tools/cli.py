"""The `dragon` command. Each subcommand lives in its own module `tools/cmd_<name>.py` exposing
`register(subparsers)`; modules import their heavy dependencies inside the handlers so the CLI starts fast."""
from __future__ import annotations

import argparse
import importlib
import sys

from tools.errors import CommandError

__all__ = ["COMMANDS", "CommandError", "build_parser", "main"]  # CommandError: for callers written before tools/errors.py

# subcommand name -> module; keep in the order `dragon --help` shows them
COMMANDS = {
    "analyze": "tools.cmd_analyze",
    "bench": "tools.cmd_bench",
    "campaign": "tools.cmd_campaign",
    "fly": "tools.cmd_fly",
    "fuzz": "tools.cmd_fuzz",
    "gcs": "tools.cmd_gcs",
    "log": "tools.cmd_log",
    "param": "tools.cmd_param",
    "report": "tools.cmd_report",
    "sim": "tools.cmd_sim",
    "sitl": "tools.cmd_sitl",
    "tune": "tools.cmd_tune",
}


def _user_errors() -> tuple[type[Exception], ...]:
    """ValueError subclasses that describe bad user input (file, key, value, allowed range): printed, not traced."""
    from flightstack.parameters.paramdef import ParameterError
    from params.robot_description import DescriptionError
    return (ParameterError, DescriptionError)


# what a bug report needs beside our own version: the packages whose behaviour the flight and the SITL depend on
VERSION_PACKAGES = ("numpy", "numba", "mujoco", "pymavlink", "jsbsim")


def version_text() -> str:
    """`dragon --version`: ours (the installed package, as AUTOPILOT_VERSION reports it), Python's and the pinned
    packages' the results depend on."""
    from importlib import metadata

    def ver(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"
    deps = ", ".join(f"{name} {ver(name)}" for name in VERSION_PACKAGES)
    return f"dragon {ver('dragon-flightstack')} (Python {sys.version.split()[0]}; {deps})"


class _VersionAction(argparse.Action):
    """--version, the text built only when asked (the CLI starts without reading package metadata)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dragon", description="DRAGON flight stack: SITL, ground tools, analysis")
    parser.add_argument("--version", action=_VersionAction, help="the flight stack's version and its dependencies'")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in COMMANDS.values():
        importlib.import_module(mod).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from tools.lifecycle import adopt_parent_tmpdir, exit_status
    adopt_parent_tmpdir()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.handler(args)
    except (CommandError, *_user_errors()) as e:
        print(f"dragon: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:          # Ctrl-C: 130; SIGTERM / SIGHUP where a command raised on them: 143 / 129
        return exit_status(e)
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
