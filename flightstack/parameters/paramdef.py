"""Core types of the flight parameter registry: the error, the definition record, and the pure value check.

All range and change comparisons happen in float32, because every parameter travels as MAV_PARAM_TYPE_REAL32 on
MAVLink: a value read back from the wire and written again must neither fail its range check nor count as a change.
"""
from __future__ import annotations

import difflib
import math
import numbers
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

NAME_MAX_LEN = 16  # MAVLink param_id is char[16]
NAME_RE = re.compile(r"[A-Z0-9_]+\Z")
TYPES = ("float", "int")
INT_EXACT_MAX = 2 ** 24  # integers up to 2^24 survive a float32 round trip exactly


class ParameterError(ValueError):
    """A parameter name, value or file that cannot be used.

    The message names the file and line (for files) or the key, the offending value and what is allowed. When a file
    or a batch has several problems, `problems` lists them all (the message joins them, one per line).
    """

    def __init__(self, message: str, problems: list[str] | tuple[str, ...] | None = None):
        self.problems: tuple[str, ...] = tuple(problems) if problems else (message,)
        super().__init__(message)


class UnknownParameterError(ParameterError, KeyError):
    """A name the registry does not define (also a KeyError, so `registry[name]` behaves like a mapping)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


def name_problem(name: object) -> str | None:
    """Why `name` is not a valid parameter name (None if it is): <= 16 characters of [A-Z0-9_]."""
    if not isinstance(name, str) or not name:
        return f"parameter name {name!r} is empty or not a string"
    if len(name) > NAME_MAX_LEN:
        return f"parameter name {name!r} is {len(name)} characters long (at most {NAME_MAX_LEN} allowed)"
    if not NAME_RE.match(name):
        return f"parameter name {name!r} has characters other than A-Z, 0-9 and _"
    return None


def unknown_name_message(name: object, known: Sequence[str], value: float | None = None) -> str:
    """'unknown parameter X' plus the value (if given) and the closest known name, to catch typos."""
    shown = repr(name) if value is None else f"{name} (value {format_number(value)})"
    message = f"unknown parameter {shown}"
    close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.75) if isinstance(name, str) else []
    return f"{message}; did you mean {close[0]}?" if close else message


def to_f32(value: float) -> np.float32:
    """`value` as the REAL32 it becomes on the wire (overflow gives +-inf, no warning)."""
    with np.errstate(over="ignore"):
        return np.float32(value)


def wire_value(value: float) -> float:
    """The Python float that a REAL32 PARAM_VALUE carrying `value` decodes to."""
    return float(to_f32(value))


def same_on_wire(a: float, b: float) -> bool:
    """True if `a` and `b` are the same REAL32 (so setting one over the other is not a change)."""
    return bool(to_f32(a) == to_f32(b))


def format_number(value: float) -> str:
    """Shortest text that reads back as exactly `value`: integers without a decimal point, others via repr."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


@dataclass(frozen=True)
class ParamDef:
    """One flight parameter. `type` is 'float' or 'int' (enums, counts, flags); on MAVLink both travel as REAL32.

    `min`/`max` are inclusive and compared in float32. Construction validates the record itself.
    """

    name: str
    default: float
    min: float
    max: float
    unit: str
    description: str
    reboot_required: bool = False
    type: str = "float"

    def __post_init__(self) -> None:
        problem = name_problem(self.name)
        if problem:
            raise ParameterError(f"definition: {problem}")
        if self.type not in TYPES:
            raise ParameterError(f"definition {self.name}: type {self.type!r} is not one of {TYPES}")
        for field in ("default", "min", "max"):
            v = getattr(self, field)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ParameterError(f"definition {self.name}: {field} {v!r} is not a finite number")
            if self.type == "int" and (float(v) != int(v) or abs(v) > INT_EXACT_MAX):
                raise ParameterError(f"definition {self.name}: int {field} {v!r} is not an integer within +-2^24")
        if not (self.min <= self.default <= self.max):
            raise ParameterError(
                f"definition {self.name}: default {self.default!r} is outside [{self.min!r}, {self.max!r}]")
        if not self.description.strip():
            raise ParameterError(f"definition {self.name}: description is empty")

    @property
    def group(self) -> str:
        """The name's prefix before the first underscore (POS, ATT, ALLOC, ...)."""
        return self.name.split("_", 1)[0]

    def range_text(self) -> str:
        """'[min, max] unit' for messages and docs."""
        unit = f" {self.unit}" if self.unit else ""
        return f"[{format_number(self.min)}, {format_number(self.max)}]{unit}"


def coerce_value(definition: ParamDef, value: object) -> tuple[float | None, str | None]:
    """Validate `value` for `definition`: (stored value, None) if acceptable, else (None, reason).

    Ints are rounded to the nearest integer (half away from zero) before the range check, as an autopilot rounds a
    REAL32 written to an integer parameter. The range check compares float32(value) with float32(min/max).
    """
    name = definition.name
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None, f"{name} = {value!r} is not a number (allowed {definition.range_text()})"
    v = float(value)
    if not math.isfinite(v):
        return None, f"{name} = {v!r} is not a finite number (allowed {definition.range_text()})"
    if definition.type == "int":
        v = float(math.floor(abs(v) + 0.5)) * (1.0 if v >= 0 else -1.0)
    v32 = to_f32(v)
    if not (to_f32(definition.min) <= v32 <= to_f32(definition.max)):
        shown = format_number(v) if math.isfinite(v32) else repr(v)
        return None, f"{name} = {shown} is out of range {definition.range_text()}"
    return v, None
