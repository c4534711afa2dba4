"""Parameter files: MAVProxy/ArduPilot `.parm` and QGroundControl `.params` (reference mavlink.md section 3).

`.parm`: one `NAME VALUE` per line (`NAME,VALUE` as Mission Planner writes it is accepted, as pymavlink's loader
replaces commas by spaces), `#` starts a comment anywhere, blank lines are skipped, a `0x` prefix means hex. We write
names sorted, left-justified to 16 columns like MAVProxy's `param save`, but values in the shortest text that reads
back exactly (MAVProxy's `%f` would lose everything past six decimals).

`.params`: `#` header lines, then TAB-separated rows `sysid compid NAME value type`. We write every row as
MAV_PARAM_TYPE_REAL32 (9), the type the vehicle reports on the wire, with the REAL32 value at full precision.
Reading detects the format from the content (a 5-column row whose ids and type are integers), not the extension.
"""
from __future__ import annotations

import math
import numbers
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from .paramdef import ParameterError, coerce_value, format_number, name_problem, unknown_name_message, wire_value

MAV_PARAM_TYPE_REAL32 = 9
_NUMBER_RE = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z")
_HEX_RE = re.compile(r"0[xX][0-9a-fA-F]+\Z")
_INT_RE = re.compile(r"\d+\Z")


@dataclass(frozen=True)
class ParamEntry:
    """One parsed row of a parameter file."""
    name: str
    value: float
    line: int


def _parse_number(text: str) -> float | None:
    if _HEX_RE.match(text):
        return float(int(text[2:], 16))
    if _NUMBER_RE.match(text):
        v = float(text)
        return v if math.isfinite(v) else None
    return None


def _is_qgc_row(tokens: list[str]) -> bool:
    return len(tokens) == 5 and bool(_INT_RE.match(tokens[0]) and _INT_RE.match(tokens[1]) and _INT_RE.match(tokens[4]))


def parse_param_text(text: str, source: str = "<text>") -> list[ParamEntry]:
    """Parse .parm or QGC .params text into entries (file order). Every malformed line, bad name, non-numeric value
    and duplicate is collected; if there is any, ParameterError lists them all as 'source:line: ...'."""
    problems: list[str] = []
    entries: list[ParamEntry] = []
    first_line: dict[str, int] = {}
    qgc: bool | None = None  # decided by the first data row
    for lineno, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.split("#", 1)[0].strip()
        if not stripped:
            continue
        where = f"{source}:{lineno}"
        tokens = stripped.split()
        if qgc is None:
            qgc = _is_qgc_row(tokens)
        if qgc:
            if not _is_qgc_row(tokens):
                problems.append(f"{where}: malformed QGroundControl row {stripped!r} (expected 5 TAB-separated "
                                f"columns: vehicle-id component-id NAME value type)")
                continue
            sysid, compid, name, value_text, ptype = tokens
            if not (1 <= int(sysid) <= 255 and 0 <= int(compid) <= 255 and 1 <= int(ptype) <= 10):
                problems.append(f"{where}: {name}: vehicle-id {sysid} (allowed 1..255), component-id {compid} "
                                f"(0..255) or MAV_PARAM_TYPE {ptype} (1..10) out of range")
                continue
        else:
            tokens = stripped.replace(",", " ").split()
            if len(tokens) != 2:
                problems.append(f"{where}: malformed line {stripped!r} (expected 'NAME VALUE' or 'NAME,VALUE')")
                continue
            name, value_text = tokens
        reason = name_problem(name)
        if reason:
            problems.append(f"{where}: {reason}")
            continue
        value = _parse_number(value_text)
        if value is None:
            problems.append(f"{where}: {name} = {value_text!r} is not a finite number")
            continue
        if name in first_line:
            problems.append(f"{where}: duplicate parameter {name} (first given on line {first_line[name]})")
            continue
        first_line[name] = lineno
        entries.append(ParamEntry(name, value, lineno))
    if problems:
        raise ParameterError("\n".join(problems), problems)
    return entries


MAX_FILE_BYTES = 1 << 20     # a full table is ~3 kB: anything past 1 MiB is not a parameter file


def _read_text(path: str | Path) -> str:
    """The file's text; ParameterError naming it if it cannot be read, is binary or larger than MAX_FILE_BYTES."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise ParameterError(f"{path}: larger than {MAX_FILE_BYTES // 1024} KiB; not a parameter file "
                                 "(a full table is a few kB)")
        if b"\0" in data:
            raise ParameterError(f"{path}: not a text parameter file (NUL byte at byte {data.index(0)})")
        return data.decode("utf-8-sig")     # a BOM (Windows editors write one) is not part of the first name
    except UnicodeDecodeError as e:
        raise ParameterError(f"{path}: not a text parameter file ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise ParameterError(f"{path}: cannot read parameter file ({e.strerror or e})") from None


def parse_param_file(path: str | Path) -> list[ParamEntry]:
    """`parse_param_text` of the file at `path` (errors name the file and line). A file without a single entry
    (empty, or only comments) is refused: loading it would silently do nothing, and it is most likely the wrong
    file."""
    entries = parse_param_text(_read_text(path), str(path))
    if not entries:
        raise ParameterError(f"{path}: no parameters in the file (it is empty or only comments); expected lines "
                             "NAME VALUE")
    return entries


def read_param_file(path: str | Path) -> dict[str, float]:
    """{NAME: value} of a .parm or QGC .params file, in file order; ParameterError 'file:line: ...' on any bad line."""
    return {e.name: e.value for e in parse_param_file(path)}


# --------------------------------------------------------------------------------------------- against a registry
def validate_entries(registry, entries: list[ParamEntry], source: str) -> dict[str, float]:
    """Check every entry against `registry` (anything with `names`, `definition` and `__contains__`); return the
    values to store (ints rounded), or raise ParameterError listing every unknown or out-of-range entry."""
    problems, staged = [], {}
    for e in entries:
        if e.name not in registry:
            problems.append(f"{source}:{e.line}: {unknown_name_message(e.name, registry.names(), e.value)}")
            continue
        stored, reason = coerce_value(registry.definition(e.name), e.value)
        if reason:
            problems.append(f"{source}:{e.line}: {reason}")
        else:
            staged[e.name] = stored
    if problems:
        raise ParameterError(f"{source}: refused, nothing applied:\n" + "\n".join(problems), problems)
    return staged


@dataclass
class Partition:
    """A file's entries sorted against a registry without applying anything (for `dragon param load` over MAVLink,
    which applies the valid ones and reports the rest)."""
    valid: dict[str, float] = field(default_factory=dict)          # name -> value to send (ints rounded)
    unknown: dict[str, float] = field(default_factory=dict)        # name -> value as in the file
    out_of_range: dict[str, tuple[float, str]] = field(default_factory=dict)  # name -> (value, reason)

    @property
    def ok(self) -> bool:
        return not self.unknown and not self.out_of_range


def partition_values(registry, values: dict[str, float]) -> Partition:
    """Sort {name: value} into valid / unknown / out-of-range against `registry` (`definition`, `__contains__`)."""
    part = Partition()
    for name, value in values.items():
        if name not in registry:
            part.unknown[name] = value
            continue
        stored, reason = coerce_value(registry.definition(name), value)
        if reason:
            part.out_of_range[name] = (value, reason)
        else:
            part.valid[name] = stored
    return part


def partition_file(registry, path: str | Path) -> Partition:
    """`partition_values` of a file (a malformed file still raises ParameterError: it cannot be partitioned)."""
    return partition_values(registry, read_param_file(path))


# --------------------------------------------------------------------------------------------- writing
def _checked_items(values: dict[str, float]) -> list[tuple[str, float]]:
    problems = []
    for name, value in values.items():
        reason = name_problem(name)
        if reason:
            problems.append(reason)
        elif isinstance(value, bool) or not isinstance(value, numbers.Real):
            problems.append(f"{name} = {value!r} is not a number")
        elif not math.isfinite(float(value)) or not math.isfinite(wire_value(value)):
            problems.append(f"{name} = {value!r} is not a finite number (as REAL32)")
    if problems:
        raise ParameterError("cannot write parameter file: " + "; ".join(problems), problems)
    return sorted((n, float(v)) for n, v in values.items())


def write_text_atomically(path: str | Path, text: str) -> None:
    """Write via a temporary file and rename, so a crash mid-write never leaves a truncated file behind."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        # mkstemp makes the file private; keep an existing file's mode, else the usual rw-r--r--
        os.chmod(tmp, path.stat().st_mode & 0o777 if path.exists() else 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def format_parm(values: dict[str, float], header: str | None = None) -> str:
    """.parm text: optional '# ' header lines, then 'NAME<pad to 16> VALUE' sorted by name."""
    lines = [f"# {h}".rstrip() for h in header.splitlines()] if header else []
    lines += [f"{name:<16s} {format_number(value)}" for name, value in _checked_items(values)]
    return "\n".join(lines) + "\n"


def write_parm(path: str | Path, values: dict[str, float], header: str | None = None) -> None:
    """Write a .parm file (sorted by name, one 'NAME VALUE' per line) that MAVProxy's `param load` reads."""
    write_text_atomically(path, format_parm(values, header))


def format_qgc_params(values: dict[str, float], sysid: int = 1, compid: int = 1) -> str:
    """QGroundControl .params text: QGC's header lines, then TAB-separated REAL32 rows sorted by name."""
    for label, v, lo in (("sysid", sysid, 1), ("compid", compid, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= 255:
            raise ParameterError(f"cannot write .params: {label} {v!r} is not an integer in [{lo}, 255]")
    lines = [f"# Onboard parameters for Vehicle {sysid}", "#", "# Stack: DRAGON flight stack", "# Vehicle: DRAGON",
             "#", "# Vehicle-Id Component-Id Name Value Type"]
    for name, value in _checked_items(values):
        lines.append(f"{sysid}\t{compid}\t{name}\t{format_number(wire_value(value))}\t{MAV_PARAM_TYPE_REAL32}")
    return "\n".join(lines) + "\n"


def write_qgc_params(path: str | Path, values: dict[str, float], sysid: int = 1, compid: int = 1) -> None:
    """Write a QGroundControl .params file (values as the REAL32 the vehicle reports)."""
    write_text_atomically(path, format_qgc_params(values, sysid, compid))


def write_param_file(path: str | Path, values: dict[str, float], sysid: int = 1, compid: int = 1) -> None:
    """QGC format if `path` ends in .params, else .parm."""
    if str(path).lower().endswith(".params"):
        write_qgc_params(path, values, sysid, compid)
    else:
        write_parm(path, values)
