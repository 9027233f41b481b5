"""PX4 parameter files for the PX4 SITL bridge: read, merge, check against the build's own parameter list.

Two formats, told apart line by line (``#`` starts a comment):

- ``NAME VALUE``: the MAVion's file (data/mavion-px4.params) and what a user writes by hand;
- QGroundControl's saved parameters (``Vehicle-Id Component-Id NAME VALUE Type``, tab separated), so that a
  real vehicle's parameters can be flown as they are.

A PX4 build carries its parameter metadata (``etc/extras/parameters.json.xz``: name, type, range); when it
is there, every name must be one of the build's, an integer parameter takes a whole number, and a value
outside the parameter's range is refused (Px4ParamsError naming the file, the line and the parameter).
"""

from __future__ import annotations

import difflib
import json
import lzma
import math
import re
from functools import lru_cache
from pathlib import Path

from ..files import read_text

NAME = re.compile(r"[A-Z][A-Z0-9_]{0,15}")


class Px4ParamsError(ValueError):
    """A PX4 parameter file or value that cannot be used; the message names it."""


def parse(text: str, source: str = "<params>") -> dict[str, float]:
    out: dict[str, float] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        f = line.split()
        if len(f) == 5 and f[0].isdigit() and f[1].isdigit():   # QGroundControl: vehicle component NAME VALUE type
            f = f[2:4]
        if len(f) != 2:
            raise Px4ParamsError(f"{source}:{n}: {line!r} is not NAME VALUE (or QGroundControl's vehicle, component, "
                                 "name, value, type)")
        name, text_value = f
        if not NAME.fullmatch(name):
            raise Px4ParamsError(f"{source}:{n}: {name!r} is not a PX4 parameter name (capitals, digits and _, at "
                                 "most 16 characters)")
        try:
            value = float(text_value)
        except ValueError:
            raise Px4ParamsError(f"{source}:{n}: {name} = {text_value!r} is not a number") from None
        if not math.isfinite(value):
            raise Px4ParamsError(f"{source}:{n}: {name} = {text_value} is not finite")
        out[name] = value
    return out


def load(paths: list[Path] | tuple[Path, ...]) -> dict[str, float]:
    """The parameters of the files, a later file's value winning."""
    out: dict[str, float] = {}
    for p in paths:
        out.update(parse(read_text(p, "PX4 parameter file", Px4ParamsError), str(p)))
    return out


@lru_cache(maxsize=4)
def metadata(romfs: Path) -> dict[str, dict] | None:
    """The build's parameter metadata by name (None when it has none)."""
    f = Path(romfs) / "extras" / "parameters.json.xz"
    if not f.is_file():
        return None
    try:
        data = json.loads(lzma.open(f).read())
        return {p["name"]: p for p in data["parameters"]}
    except (OSError, lzma.LZMAError, ValueError, KeyError, TypeError):
        return None


def check(params: dict[str, float], romfs: Path, source: str = "the PX4 parameters") -> None:
    """Px4ParamsError for a name the build does not have, a fraction for an integer parameter, a value
    outside the parameter's range (nothing checked when the build has no metadata)."""
    meta = metadata(Path(romfs))
    if meta is None:
        return
    for name, v in params.items():
        m = meta.get(name)
        if m is None:
            close = difflib.get_close_matches(name, list(meta), n=1)
            raise Px4ParamsError(f"{source}: PX4 has no parameter {name}" + (f" (did you mean {close[0]}?)" if close else ""))
        if m.get("type", "").startswith("Int") and v != int(v):
            raise Px4ParamsError(f"{source}: {name} = {v:g}: PX4's {name} is an integer")
        lo, hi = m.get("min"), m.get("max")
        if lo is not None and hi is not None and not lo <= v <= hi:
            raise Px4ParamsError(f"{source}: {name} = {v:g} is outside PX4's range {lo:g} to {hi:g} "
                                 f"({m.get('shortDesc', '').rstrip('.')})")
