"""The identified vehicle as a parameter file: flat TOML (``name = value``), the format ``--params``
reads (``parameters.load_parameter_file``), every vehicle parameter (the estimates and the given
values) plus the other parameters the user gave; shortest round-trip numbers, so the file is the
estimate to the last bit.  Checked against the FMU's rules before it is written (atomically)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ..files import atomic_open
from ..parameters import ParameterError, check, with_overrides
from ..variables import BY_NAME, VEHICLE_PARAMETERS
from .catalog import IdentificationError
from .lsq import Fit


def _value(v: float, name: str) -> str:
    if BY_NAME[name].type == "Integer":
        return str(int(v))
    return repr(float(v))


def parameter_text(fit: Fit, params: Mapping[str, float], extra: Mapping[str, float], header: list[str]) -> str:
    """The TOML text; ``extra``: parameters the user gave beyond the vehicle's (kept as given)."""
    est = dict(zip(fit.names, range(len(fit.names))))
    lines = [f"# {h}" if h else "#" for h in header]
    lines.append("")
    for name in VEHICLE_PARAMETERS:
        line = f"{name} = {_value(params[name], name)}"
        if name in est:
            k = est[name]
            line += (f"  # held at its bound by a constraint, not estimated; given {fit.given[k]:.6g}" if name in fit.held
                     else f"  # estimated: standard error {fit.se[k]:.3g}, given {fit.given[k]:.6g}")
        lines.append(line)
    others = [n for n in extra if n not in VEHICLE_PARAMETERS]
    if others:
        lines += ["", "# as given (not vehicle parameters)"]
        lines += [f"{n} = {_value(params[n], n)}" for n in others]
    return "\n".join(lines) + "\n"


def check_vehicle(params: Mapping[str, float]) -> None:
    """The FMU's parameter rules on the identified vehicle (with every other parameter at its default)."""
    try:
        check(with_overrides(None, {n: params[n] for n in params}))
    except ParameterError as e:
        raise IdentificationError(f"the identified vehicle would be refused by the FMU: {e}") from None


def write_parameters(path: str | Path, text: str) -> None:
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
