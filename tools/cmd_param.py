"""`dragon param ...`: flight parameters.

Offline actions live here now (`docs`, `defaults`, `check`); the MAVLink actions (`fetch/get/set/load/save/diff`) are added by the
ground tools as further entries of ACTIONS: each is a function `add_<name>(subparsers)` that builds its subparser and
sets `handler=`. Heavy imports stay inside the handlers so `dragon --help` starts fast.
"""
from __future__ import annotations

import argparse
import sys


def _emit(text: str, out: str | None) -> int:
    """Write `text` to `out` (atomically) or to stdout."""
    if not out:
        sys.stdout.write(text)
        return 0
    from flightstack.parameters.files import write_text_atomically
    from tools.cli import CommandError
    try:
        write_text_atomically(out, text)
    except OSError as e:
        raise CommandError(f"cannot write {out}: {e.strerror or e}") from None
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _docs(args: argparse.Namespace) -> int:
    from flightstack.parameters import parameter_docs_markdown
    return _emit(parameter_docs_markdown(), args.out)


def _defaults(args: argparse.Namespace) -> int:
    from flightstack.parameters import defaults_parm_text
    return _emit(defaults_parm_text(), args.out)


def _check(args: argparse.Namespace) -> int:
    from flightstack.parameters import ParameterError, ParameterRegistry, parse_param_file
    from flightstack.parameters.files import validate_entries
    registry = ParameterRegistry()
    try:
        entries = parse_param_file(args.file)
        validate_entries(registry, entries, args.file)
    except ParameterError as e:
        for problem in e.problems:
            print(problem)
        print(f"{args.file}: {len(e.problems)} problem(s)", file=sys.stderr)
        return 1
    print(f"{args.file}: OK, {len(entries)} parameter(s) valid")
    return 0


def add_docs(sub) -> None:
    p = sub.add_parser("docs", help="write the Markdown parameter reference (stdout without --out)")
    p.add_argument("--out", metavar="FILE", help="write to FILE instead of stdout")
    p.set_defaults(handler=_docs)


def add_defaults(sub) -> None:
    p = sub.add_parser("defaults", help="write the defaults as a .parm file (stdout without --out)")
    p.add_argument("--out", metavar="FILE", help="write to FILE instead of stdout")
    p.set_defaults(handler=_defaults)


def add_check(sub) -> None:
    p = sub.add_parser("check", help="validate a .parm/.params file offline; exit 1 if it has problems")
    p.add_argument("file", metavar="FILE")
    p.set_defaults(handler=_check)


# action name -> function adding its subparser, in `dragon param --help` order
ACTIONS = {
    "docs": add_docs,
    "defaults": add_defaults,
    "check": add_check,
}


def register(subparsers) -> None:
    parser = subparsers.add_parser("param", help="flight parameters: reference docs, file checks (and MAVLink I/O)")
    sub = parser.add_subparsers(dest="param_action", metavar="ACTION")
    sub.required = True
    for add in ACTIONS.values():
        add(sub)
