"""The signals of a result file: label, display unit and picker group of every column.

Units come from the FMU's variable table (``tailsitter_fmu.variables``): a column named after a
variable, or ``ref_<variable>`` (the setpoint of that variable, same unit, see
``tailsitter_fmu.flight.phases``), is shown in the variable's display unit when it has one (angles
in deg, propeller speeds in rpm, body rates in deg/s) and in its SI unit otherwise.  That is the one
choice used everywhere (HUD, readouts, plots, envelope).  Any other column is shown raw, without a
unit.  Derived signals are added by :func:`derived_columns`: the height above the ground, the
attitude as Z-X-Y Euler angles (``roll_zxy``, ``pitch_zxy``, ``yaw_zxy``: continuous through hover,
viewer/attitude.py) with their setpoints, and alpha and beta only above 1 m/s of airspeed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tailsitter_fmu.flight.phases import PHASE_COLUMN, REF_PREFIX, reference_of
from tailsitter_fmu.variables import BY_NAME, UNITS

from .attitude import AIR_DATA_MIN_SPEED, DESCRIPTIONS as ZXY_DESCRIPTIONS, ZXY, air_data_columns, attitude_columns

FloatArray = npt.NDArray[np.float64]

# picker groups, in display order: (group, column prefixes or names)
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Position", ("pos_", "height")),
    ("Velocity (NED)", ("vel_",)),
    ("Velocity (body)", ("u", "v", "w")),
    ("Attitude", ("roll", "pitch", "yaw", *ZXY)),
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
EXACT = {"u", "v", "w", "p", "q", "r", "roll", "pitch", "yaw", "airspeed", "alpha", "beta", "height", PHASE_COLUMN,
         *ZXY}

# derived signals: name -> (display unit, factor raw -> display), description
HEIGHT = "height"
DEG = 180.0 / 3.141592653589793
DERIVED_UNITS: dict[str, tuple[str, float]] = {HEIGHT: ("m", 1.0), **{k: ("deg", DEG) for k in ZXY}}
DERIVED_DESCRIPTIONS = {HEIGHT: "Height of the centre of mass above the ground, ground_d - pos_d (derived by the viewer)",
                        **ZXY_DESCRIPTIONS}
AIR_DATA_NOTE = f" (shown where the airspeed exceeds {AIR_DATA_MIN_SPEED:g} m/s: undefined at zero airspeed)"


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
        return DERIVED_UNITS[variable]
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
    if base in ("alpha", "beta"):
        desc += AIR_DATA_NOTE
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
    """Signals computed from the recorded columns: height above the ground (and its setpoint), the
    Z-X-Y attitude angles (and their setpoints), and alpha and beta masked below 1 m/s of airspeed
    (these replace the recorded ones in the viewer)."""
    out: dict[str, FloatArray] = {}
    if "pos_d" in cols:
        out[HEIGHT] = ground_d - cols["pos_d"]
    if REF_PREFIX + "pos_d" in cols:
        out[REF_PREFIX + HEIGHT] = ground_d - cols[REF_PREFIX + "pos_d"]
    out.update(attitude_columns(dict(cols)))
    out.update(air_data_columns(dict(cols)))
    return out
