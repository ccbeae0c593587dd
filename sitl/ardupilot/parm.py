"""A reader for ArduPilot ``.parm`` files (what ArduPilot SITL's ``--defaults`` takes).

One parameter per line, ``NAME value``, separated by spaces, tabs or a comma; ``#``
starts a comment (a whole line or the rest of one); blank lines are skipped. A name
given twice keeps the last value, as ArduPilot does when it loads such a file. The
simulator reads its own files: it stands for the vehicle and does not use the product's
parameter tools.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


class ParmFileError(ValueError):
    """A line of a .parm file that is not ``NAME value``; the message starts with
    ``file:line:``."""

    def __init__(self, path: str | Path, line: int, message: str) -> None:
        super().__init__(f"{path}:{line}: {message}")
        self.path = str(path)
        self.line = line


def parse_parm(text: str, path: str | Path = "<string>") -> dict[str, float]:
    """``{name: value}`` from the text of a .parm file, in file order."""
    out: dict[str, float] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f for f in re.split(r"[\s,]+", line) if f]
        if len(fields) != 2:
            raise ParmFileError(path, lineno, f"expected 'NAME value', got {raw.strip()!r}")
        name, value_text = fields
        if not _NAME.match(name):
            raise ParmFileError(path, lineno, f"{name!r} is not a parameter name")
        try:
            value = float(value_text)
        except ValueError:
            raise ParmFileError(path, lineno, f"{name}: {value_text!r} is not a number") from None
        if not math.isfinite(value):
            raise ParmFileError(path, lineno, f"{name}: {value_text!r} is not finite")
        out.pop(name, None)
        out[name] = value
    return out


def read_parm(path: str | Path) -> dict[str, float]:
    """Read a .parm file; ParmFileError on a bad line, OSError if it cannot be read."""
    p = Path(path)
    return parse_parm(p.read_text(encoding="utf-8"), p)
