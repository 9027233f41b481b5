"""The single source of truth for the variables of the controller FMU (TailSitterController.fmu).

The controller FMU flies the reference law of ``tailsitter_fmu/flight/control.py`` (gain-scheduled
LQR with the force-trim feedforward, wind estimate, conditional integration and the weathervane
heading law) in C.  Its inputs are named as the TailSitter's outputs it observes and its outputs as
the TailSitter's inputs it drives, so that every connection is one-to-one by name; the design
(trim table, gains, limits, heading law, reference profiles) comes from ``resources/controller.dat``
(docs/controller_fmu.md), not from parameters.  ``build.py`` generates both modelDescriptions and
the C header of this FMU from this table, as it does for the plant from ``variables.py``.
"""

from __future__ import annotations

from .flight.phases import PHASES
from .variables import UNITS, Variable, VarType

MODEL_NAME = "TailSitterController"
MODEL_IDENTIFIER = "TailSitterController"
INTEGER_VR_BASE = 1000
DATA_FILE = "controller.dat"   # in the FMU's resources/

_rows: list[tuple] = []


def _add(name: str, causality: str, description: str, unit: str = "", start: float | None = None,
         display_unit: str = "", vtype: VarType = "Real", vmin: float | None = None, vmax: float | None = None,
         group: str = "") -> None:
    _rows.append((name, vtype, causality, description, unit, display_unit, start, vmin, vmax, group))


# Inputs: the TailSitter's outputs the law observes (connect plant.<name> -> controller.<name>) ------
for _n, _d in (("pos_n", "north"), ("pos_e", "east"), ("pos_d", "down")):
    _add(_n, "input", f"Measured position of the centre of mass, {_d} (NED): the TailSitter's {_n}", "m", 0.0,
         group="observed")
for _n, _d in (("u", "b1"), ("v", "b2"), ("w", "b3")):
    _add(_n, "input", f"Measured inertial velocity in body axes, {_d}: the TailSitter's {_n}", "m/s", 0.0,
         group="observed")
for _n, _d in (("p", "b1"), ("q", "b2"), ("r", "b3")):
    _add(_n, "input", f"Measured body rate about {_d}: the TailSitter's {_n}", "rad/s", 0.0, "deg/s", group="observed")
for _n, _s in (("quat_w", 1.0), ("quat_x", 0.0), ("quat_y", 0.0), ("quat_z", 0.0)):
    _add(_n, "input", f"Measured attitude quaternion body->NED, {_n[-1]} part: the TailSitter's {_n}", "1", _s,
         group="observed")
_add("airspeed", "input", "Measured air-relative speed: the TailSitter's airspeed (air data)", "m/s", 0.0,
     group="observed")
_add("alpha", "input", "Measured angle of attack: the TailSitter's alpha (air data)", "rad", 0.0, "deg", group="observed")
_add("beta", "input", "Measured sideslip: the TailSitter's beta (air data)", "rad", 0.0, "deg", group="observed")

# Inputs: the reference when profile = 0 ------------------------------------------------------------
for _n, _d in (("n", "north"), ("e", "east"), ("d", "down")):
    _add(f"cmd_pos_{_n}", "input", f"Commanded position, {_d} (NED; used when profile = 0)", "m", 0.0, group="command")
for _n, _d in (("n", "north"), ("e", "east"), ("d", "down")):
    _add(f"cmd_vel_{_n}", "input", f"Commanded ground velocity, {_d} (NED; used when profile = 0)", "m/s", 0.0,
         group="command")
for _n, _d in (("n", "north"), ("e", "east"), ("d", "down")):
    _add(f"cmd_acc_{_n}", "input", f"Commanded acceleration, {_d} (NED; used when profile = 0)", "m/s2", 0.0,
         group="command")
_add("cmd_yaw", "input", "Commanded heading of the flight direction (used when profile = 0)", "rad", 0.0, "deg",
     group="command")
_add("cmd_yaw_rate", "input", "Commanded heading rate (used when profile = 0)", "rad/s", 0.0, "deg/s", group="command")

# Outputs: the TailSitter's inputs (connect controller.<name> -> plant.<name>) -----------------------
_add("omega1", "output", "Left propeller speed command (the TailSitter's omega1; < 0 in normal flight)", "rad/s",
     display_unit="rpm", group="command_out")
_add("omega2", "output", "Right propeller speed command (the TailSitter's omega2; > 0 in normal flight)", "rad/s",
     display_unit="rpm", group="command_out")
_add("delta1", "output", "Left elevon command (the TailSitter's delta1; positive trailing edge down)", "rad",
     display_unit="deg", group="command_out")
_add("delta2", "output", "Right elevon command (the TailSitter's delta2; positive trailing edge down)", "rad",
     display_unit="deg", group="command_out")

# Outputs: the setpoints of the sample (the ref_* columns of a scenario result) ---------------------
for _n, _d in (("n", "north"), ("e", "east"), ("d", "down")):
    _add(f"ref_pos_{_n}", "output", f"Reference position of the sample, {_d} (NED)", "m", group="setpoint")
for _n, _d in (("n", "north"), ("e", "east"), ("d", "down")):
    _add(f"ref_vel_{_n}", "output", f"Reference ground velocity of the sample, {_d} (NED)", "m/s", group="setpoint")
_add("ref_roll", "output", "Roll of the attitude the law tracks (ZYX Euler of its reference quaternion)", "rad",
     display_unit="deg", group="setpoint")
_add("ref_pitch", "output", "Pitch of the attitude the law tracks (ZYX Euler of its reference quaternion)", "rad",
     display_unit="deg", group="setpoint")
_add("ref_yaw", "output", "Yaw of the attitude the law tracks (the heading law's heading at pitch +-90 deg)", "rad",
     display_unit="deg", group="setpoint")
_add("ref_airspeed", "output", "The airspeed the gains and the feedforward are scheduled on", "m/s",
     group="setpoint")
_add("theta_ref", "output", "Feedforward pitch in the banked heading frame (force trim)", "rad", display_unit="deg",
     group="setpoint")
_add("bank_ref", "output", "Feedforward bank about the flight direction (coordinated turn)", "rad",
     display_unit="deg", group="setpoint")
_add("yaw_ref", "output", "Heading flown (the plan's, or the weathervane law's)", "rad", display_unit="deg",
     group="setpoint")
_add("yaw_rate_ref", "output", "Heading rate flown", "rad/s", display_unit="deg/s", group="setpoint")
_add("trim_residual", "output", "Residual of the force-trim Newton solve (dimensionless; > 1e-3: level trim used)",
     "1", group="setpoint")

# Parameters and integer outputs ----------------------------------------------------------------------
_add("profile", "parameter", "Reference: 0 = the cmd_* inputs, k >= 1 = the k-th built-in profile of "
     "resources/controller.dat", vtype="Integer", start=1, vmin=0, group="parameter")
_add("phase", "output", "Flight phase code of the profile (flight/phases.py: "
     + ", ".join(f"{code} {name}" for code, name in PHASES.items()) + "); -1 with profile = 0",
     vtype="Integer", group="setpoint")
_add("active", "output", "1 while the law flies, 0 while the profile has the propellers cut (outputs 0)",
     vtype="Integer", group="setpoint")

# Added later (issue 15b's vane offset of the heading law): appended, so that no value reference moved ----
_add("cmd_vane_offset", "input", "Heading law's vane offset: its target is the air direction + or - this, whichever "
     "is nearer (0: belly into the wind, pi/2: a wing tip; used when profile = 0)", "rad", 0.0, "deg",
     group="command")


def _build() -> tuple[Variable, ...]:
    out: list[Variable] = []
    n_real = n_int = 0
    for name, vtype, caus, desc, unit, dunit, start, vmin, vmax, group in _rows:
        if vtype == "Real":
            vr, n_real = n_real, n_real + 1
        else:
            vr, n_int = INTEGER_VR_BASE + n_int, n_int + 1
        out.append(Variable(name, vr, vtype, caus, desc, unit, dunit, start, vmin, vmax, group))
    names = [v.name for v in out]
    if len(set(names)) != len(names):
        raise RuntimeError("duplicate variable name in the controller's variable table")
    for v in out:
        if v.unit and v.unit not in UNITS:
            raise RuntimeError(f"controller variable {v.name}: unit {v.unit!r} is not in UNITS")
    return tuple(out)


VARIABLES: tuple[Variable, ...] = _build()
BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}
INPUTS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "input")
OUTPUTS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "output")
OBSERVED: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.group == "observed")
COMMANDS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.group == "command")
ACTUATORS: tuple[str, ...] = ("omega1", "omega2", "delta1", "delta2")
SETPOINTS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.group == "setpoint" and v.type == "Real")
# Outputs depend on no input at the same instant: the law samples its inputs at the start of a
# communication step and holds its outputs over it (docs/controller_fmu.md).
DEPENDENCIES: dict[str, tuple[str, ...]] = {n: () for n in OUTPUTS}
