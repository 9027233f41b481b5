"""The signals of a result file: label, display unit and picker group of every column.

Units come from the FMU's variable table (``tailsitter_fmu.variables``): a column named after a
variable, or ``ref_<variable>`` (the setpoint of that variable, same unit, see
``tailsitter_fmu.flight.phases``), is shown in the variable's display unit when it has one (angles
in deg, propeller speeds in rpm, body rates in deg/s) and in its SI unit otherwise.  That is the one
choice used everywhere (HUD, readouts, plots, envelope).  Any other column is shown raw, without a
unit.  A few derived signals (height above the ground) are added by :func:`derived_columns`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tailsitter_fmu.flight.phases import PHASE_COLUMN, REF_PREFIX, reference_of
from tailsitter_fmu.variables import BY_NAME, UNITS

FloatArray = npt.NDArray[np.float64]

# picker groups, in display order: (group, column prefixes or names)
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Position", ("pos_", "height")),
    ("Velocity (NED)", ("vel_",)),
    ("Velocity (body)", ("u", "v", "w")),
    ("Attitude", ("roll", "pitch", "yaw")),
    ("Quaternion", ("quat_",)),
    ("Angular rates", ("p", "q", "r")),
    ("Air data", ("airspeed", "alpha", "beta")),
    ("Propellers", ("omega", "thrust")),
    ("Elevons", ("delta",)),
    ("Forces", ("F_",)),
    ("Moments", ("M_",)),
    ("Wind", ("wind_",)),
    ("Phase", (PHASE_COLUMN,)),
)
OTHER = "Other"
REFERENCES = "References (setpoints)"
EXACT = {"u", "v", "w", "p", "q", "r", "roll", "pitch", "yaw", "airspeed", "alpha", "beta", "height", PHASE_COLUMN}

# derived signals: name -> (label, unit, description)
HEIGHT = "height"
DERIVED_UNITS = {HEIGHT: "m"}
DERIVED_DESCRIPTIONS = {HEIGHT: "Height of the centre of mass above the ground, ground_d - pos_d (derived by the viewer)"}


@dataclass(frozen=True)
class Signal:
    """How one column is shown: ``display = raw * factor`` in ``unit``."""

    name: str
    unit: str  # display unit ("" = none)
    factor: float
    group: str
    description: str
    ref_of: str | None = None  # the variable this column is the setpoint of

    @property
    def label(self) -> str:
        return f"{self.name} [{self.unit}]" if self.unit else self.name


def _group_of(name: str) -> str:
    for group, keys in GROUPS:
        for k in keys:
            if name == k or (k not in EXACT and name.startswith(k)):
                return group
    return OTHER


def unit_of(variable: str) -> tuple[str, float]:
    """(display unit, factor raw -> display) of a variable of the table; ("", 1) if unknown."""
    if variable in DERIVED_UNITS:
        return DERIVED_UNITS[variable], 1.0
    v = BY_NAME.get(variable)
    if v is None or not v.unit:
        return "", 1.0
    if v.display_unit:
        return v.display_unit, float(UNITS[v.unit][1][v.display_unit])
    return ("" if v.unit == "1" else v.unit), 1.0


def signal_for(column: str) -> Signal:
    """The :class:`Signal` of a column name (any name: unknown columns get no unit)."""
    ref = reference_of(column)
    base = ref if ref is not None else column
    unit, k = unit_of(base)
    var = BY_NAME.get(base)
    desc = var.description if var is not None else DERIVED_DESCRIPTIONS.get(base, "")
    if ref is not None:
        desc = f"Setpoint of {base}" + (f": {desc}" if desc else "")
        return Signal(column, unit, k, REFERENCES, desc, ref_of=base)
    if column == PHASE_COLUMN:
        desc = "Flight phase code (tailsitter_fmu.flight.phases)"
    return Signal(column, unit, k, _group_of(column), desc)


def catalog(columns: Iterable[str]) -> list[Signal]:
    """Signals of the given columns (``time`` excluded), grouped in display order, then by name."""
    order = [g for g, _ in GROUPS] + [REFERENCES, OTHER]
    sigs = [signal_for(c) for c in dict.fromkeys(columns) if c != "time"]
    return sorted(sigs, key=lambda s: (order.index(s.group), s.name))


def derived_columns(cols: Mapping[str, FloatArray], ground_d: float) -> dict[str, FloatArray]:
    """Signals computed from the recorded columns: height above the ground (and its setpoint)."""
    out: dict[str, FloatArray] = {}
    if "pos_d" in cols:
        out[HEIGHT] = ground_d - cols["pos_d"]
    if REF_PREFIX + "pos_d" in cols:
        out[REF_PREFIX + HEIGHT] = ground_d - cols[REF_PREFIX + "pos_d"]
    return out
