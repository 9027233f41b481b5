"""The single source of truth for the FMU's variables.

Every variable of the FMU (name, value reference, type, causality, variability, unit, start
value, description) is declared here once.  ``build.py`` generates ``modelDescription.xml`` and the
C header ``variables.h`` (value-reference macros and start values) from this table, and the Python
side (parameters, trim, simulation) reads its defaults from it.  Nothing else lists them.

Defaults are the MAVion set (shared/reference/mavion-parameters.md); the decisions taken where the
sources disagree are written down in docs/model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

Causality = Literal["input", "output", "parameter", "local"]
VarType = Literal["Real", "Integer"]


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    type: VarType
    causality: Causality
    description: str
    unit: str = ""
    display_unit: str = ""
    start: float | None = None
    min: float | None = None
    max: float | None = None
    group: str = ""
    derivative_of: str | None = None

    @property
    def variability(self) -> str:
        return "fixed" if self.causality == "parameter" else "continuous" if self.type == "Real" else "discrete"

    @property
    def c_name(self) -> str:
        return "VR_" + self.name.replace("der(", "der_").replace(")", "")


# --- unit definitions: name -> (base-unit exponents, display units {name: factor}) -------------
DEG = 180.0 / math.pi
UNITS: dict[str, tuple[dict[str, int], dict[str, float]]] = {
    "m": ({"m": 1}, {}),
    "m/s": ({"m": 1, "s": -1}, {"km/h": 3.6}),
    "m/s2": ({"m": 1, "s": -2}, {}),
    "m2": ({"m": 2}, {}),
    "kg": ({"kg": 1}, {}),
    "kg/m3": ({"kg": 1, "m": -3}, {}),
    "kg.m2": ({"kg": 1, "m": 2}, {}),
    "rad": ({"rad": 1}, {"deg": DEG}),
    "rad/s": ({"rad": 1, "s": -1}, {"deg/s": DEG, "rpm": 60.0 / (2.0 * math.pi)}),
    "1/rad": ({"rad": -1}, {"1/deg": 1.0 / DEG}),
    "N": ({"kg": 1, "m": 1, "s": -2}, {}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {}),
    "N.s2/rad2": ({"kg": 1, "m": 1, "rad": -2}, {}),
    "N.m.s2/rad2": ({"kg": 1, "m": 2, "rad": -2}, {}),
    "s": ({"s": 1}, {"ms": 1000.0}),
    "rad/s2": ({"rad": 1, "s": -2}, {}),
    "1/s": ({"s": -1}, {}),
    "N/m": ({"kg": 1, "s": -2}, {}),
    "N.s/m2": ({"kg": 1, "m": -1, "s": -1}, {}),
    "1": ({}, {}),
}

_rows: list[tuple] = []


def _add(name: str, causality: Causality, description: str, unit: str = "", start: float | None = None,
         display_unit: str = "", vtype: VarType = "Real", vmin: float | None = None,
         vmax: float | None = None, group: str = "", derivative_of: str | None = None) -> None:
    _rows.append((name, vtype, causality, description, unit, display_unit, start, vmin, vmax, group, derivative_of))


# Inputs ----------------------------------------------------------------------------------------
_add("omega1", "input", "Left propeller speed, signed about b1 (w1 < 0 in normal flight); saturated at +-omega_max", "rad/s", 0.0, "rpm", group="input")
_add("omega2", "input", "Right propeller speed, signed about b1 (w2 > 0 in normal flight); saturated at +-omega_max", "rad/s", 0.0, "rpm", group="input")
_add("delta1", "input", "Left elevon deflection, positive trailing edge down (nose-down moment); saturated at +-delta_max", "rad", 0.0, "deg", group="input")
_add("delta2", "input", "Right elevon deflection, positive trailing edge down (nose-down moment); saturated at +-delta_max", "rad", 0.0, "deg", group="input")
_add("wind_n", "input", "Wind velocity (air w.r.t. ground), north component", "m/s", 0.0, group="input")
_add("wind_e", "input", "Wind velocity (air w.r.t. ground), east component", "m/s", 0.0, group="input")
_add("wind_d", "input", "Wind velocity (air w.r.t. ground), down component", "m/s", 0.0, group="input")

# Outputs ---------------------------------------------------------------------------------------
for _n, _d in (("pos_n", "north"), ("pos_e", "east"), ("pos_d", "down")):
    _add(_n, "output", f"Position of the centre of mass, {_d} (NED)", "m", group="output")
for _n, _d in (("vel_n", "north"), ("vel_e", "east"), ("vel_d", "down")):
    _add(_n, "output", f"Inertial velocity, {_d} (NED)", "m/s", group="output")
for _n, _d in (("u", "b1 (nose)"), ("v", "b2 (right wing)"), ("w", "b3 (belly)")):
    _add(_n, "output", f"Inertial velocity in body axes, {_d}", "m/s", group="output")
for _n, _d in (("p", "b1 (roll)"), ("q", "b2 (pitch)"), ("r", "b3 (yaw)")):
    _add(_n, "output", f"Body angular rate about {_d}", "rad/s", display_unit="deg/s", group="output")
for _n, _d in (("quat_w", "scalar part"), ("quat_x", "x part"), ("quat_y", "y part"), ("quat_z", "z part")):
    _add(_n, "output", f"Attitude quaternion body->NED (Hamilton, Eq. 90), {_d}", "1", group="output")
_add("roll", "output", "Roll angle (ZYX Euler, display only)", "rad", display_unit="deg", group="output")
_add("pitch", "output", "Pitch angle (ZYX Euler, display only; +90 deg = nose up, hover)", "rad", display_unit="deg", group="output")
_add("yaw", "output", "Yaw angle (ZYX Euler, display only)", "rad", display_unit="deg", group="output")
_add("airspeed", "output", "Air-relative speed |v_b - wind_b| (display only)", "m/s", group="output")
_add("alpha", "output", "Angle of attack atan2(w_a, u_a), 0 at zero airspeed (display only, not used by the model)", "rad", display_unit="deg", group="output")
_add("beta", "output", "Sideslip atan2(v_a, sqrt(u_a^2 + w_a^2)), 0 at zero airspeed (display only)", "rad", display_unit="deg", group="output")
_add("thrust1", "output", "Left propeller thrust kf*omega1^2 (Eq. 93)", "N", group="output")
_add("thrust2", "output", "Right propeller thrust kf*omega2^2 (Eq. 93)", "N", group="output")
for _n, _d in (("F_x", "b1"), ("F_y", "b2"), ("F_z", "b3")):
    _add(_n, "output", f"Total aerodynamic + propulsive force (no gravity), {_d} (Eq. 97)", "N", group="output")
for _n, _d in (("M_x", "b1"), ("M_y", "b2"), ("M_z", "b3")):
    _add(_n, "output", f"Total moment about the centre of mass, {_d} (Eq. 98 with Eq. 88)", "N.m", group="output")

# Initial state -----------------------------------------------------------------------------------
for _n, _d in (("pos_n0", "north"), ("pos_e0", "east"), ("pos_d0", "down")):
    _add(_n, "parameter", f"Initial position, {_d} (NED)", "m", 0.0, group="initial")
for _n, _d in (("u0", "b1"), ("v0", "b2"), ("w0", "b3")):
    _add(_n, "parameter", f"Initial inertial velocity in body axes, {_d}", "m/s", 0.0, group="initial")
for _n, _d in (("p0", "b1"), ("q0", "b2"), ("r0", "b3")):
    _add(_n, "parameter", f"Initial body rate about {_d}", "rad/s", 0.0, "deg/s", group="initial")
_add("roll0", "parameter", "Initial roll angle (ZYX Euler)", "rad", 0.0, "deg", group="initial")
_add("pitch0", "parameter", "Initial pitch angle (ZYX Euler; pi/2 = hover attitude)", "rad", math.pi / 2, "deg", group="initial")
_add("yaw0", "parameter", "Initial yaw angle (ZYX Euler)", "rad", 0.0, "deg", group="initial")

# Vehicle: MAVion defaults ------------------------------------------------------------------------
_add("mass", "parameter", "Vehicle mass m", "kg", 0.438, vmin=0.0, group="vehicle")
_add("g", "parameter", "Gravitational acceleration (along NED down)", "m/s2", 9.81, group="vehicle")
_add("rho", "parameter", "Air density", "kg/m3", 1.225, vmin=0.0, group="vehicle")
_add("Jxx", "parameter", "Body inertia J_11 about the centre of mass", "kg.m2", 0.0036, group="vehicle")
_add("Jyy", "parameter", "Body inertia J_22", "kg.m2", 0.0036, group="vehicle")
_add("Jzz", "parameter", "Body inertia J_33", "kg.m2", 0.0072, group="vehicle")
_add("Jxy", "parameter", "Body inertia J_12 = J_21 (symmetric by construction)", "kg.m2", 0.0, group="vehicle")
_add("Jxz", "parameter", "Body inertia J_13 = J_31", "kg.m2", 0.0, group="vehicle")
_add("Jyz", "parameter", "Body inertia J_23 = J_32", "kg.m2", 0.0, group="vehicle")
_add("Jpx", "parameter", "Propeller inertia about its axis (Eq. 87)", "kg.m2", 3.46e-6, group="vehicle")
_add("Jpn", "parameter", "Propeller inertia about a diameter (Eq. 87)", "kg.m2", 0.0, group="vehicle")
_add("kf", "parameter", "Thrust coefficient, T = kf w^2 (Eq. 93)", "N.s2/rad2", 4.48e-6, vmin=0.0, group="vehicle")
_add("km", "parameter", "Reaction torque coefficient, N = -sign(w) km w^2 b1 (Eq. 94)", "N.m.s2/rad2", 2.4e-7, vmin=0.0, group="vehicle")
_add("chord", "parameter", "Reference chord c (B = diag(b, c, b), Eq. 11)", "m", 0.21, vmin=0.0, group="vehicle")
_add("span", "parameter", "Reference span b", "m", 0.42, vmin=0.0, group="vehicle")
_add("wing_area", "parameter", "Reference wing area S (both half wings)", "m2", 0.0882, vmin=0.0, group="vehicle")
_add("dry_area", "parameter", "Wing area outside the propwash, both halves together (Sec. VI.B); 0 = all wet", "m2", 0.0, vmin=0.0, group="vehicle")
_add("prop_radius", "parameter", "Propeller radius R; disk area Sp = pi R^2", "m", 0.105, vmin=0.0, group="vehicle")
_add("Cd0", "parameter", "Minimum drag coefficient, phi_11 of Phi_fv (Eqs. 64-65)", "1", 0.1, group="vehicle")
_add("Cy0", "parameter", "Side-force coefficient, phi_22 of Phi_fv (Eq. 65)", "1", 0.1, group="vehicle")
_add("Cla", "parameter", "Lift slope, phi_33 = Cla + Cd0 (Eq. 62; thin airfoil 2 pi)", "1/rad", 2.0 * math.pi, group="vehicle")
_add("ac_offset", "parameter", "Aerodynamic centre position along b1 w.r.t. the CG, Delta r (Eq. 68; < 0: AC behind CG)", "m", -0.021, group="vehicle")
_add("phi_mw_p", "parameter", "Phi_mw_11 = Clp/2 magnitude, roll damping (Eq. 60)", "1", 0.25, group="vehicle")
_add("phi_mw_q", "parameter", "Phi_mw_22 = Cmq/2 magnitude, pitch damping (Eq. 60)", "1", 0.25, group="vehicle")
_add("phi_mw_r", "parameter", "Phi_mw_33 = Cnr/2 magnitude, yaw damping (Eq. 60)", "1", 0.25, group="vehicle")
_add("phi", "parameter", "Rotational weight of the phi norm, eta = sqrt(|v|^2 + phi |B w|^2) (Eq. 17); > 0 required by Theorem III.1", "1", 0.1, vmin=0.0, group="vehicle")
_add("xi_f", "parameter", "Elevon force effectiveness, b2 component of xi_f (Eq. 95)", "1/rad", 0.33, group="vehicle")
_add("xi_m", "parameter", "Elevon moment effectiveness, b2 component of xi_m (moment twin of Eq. 95)", "1/rad", 0.66, group="vehicle")
for _i, _side, _y in ((1, "left", -0.105), (2, "right", 0.105)):
    for _ax, _val in (("x", 0.0315), ("y", _y), ("z", 0.0)):
        _add(f"p{_i}_{_ax}", "parameter", f"Propeller {_i} ({_side}) position from the CG, b{'xyz'.index(_ax) + 1} (Eq. 98)", "m", _val, group="vehicle")
for _i, _side, _y in ((1, "left", -0.105), (2, "right", 0.105)):
    for _ax, _val in (("x", 0.0), ("y", _y), ("z", 0.0)):
        _add(f"a{_i}_{_ax}", "parameter", f"Half-wing {_i} ({_side}) aerodynamic arm from the CG, b{'xyz'.index(_ax) + 1} (Eq. 98)", "m", _val, group="vehicle")
_add("omega_max", "parameter", "Propeller speed limit |omega_i| <= omega_max", "rad/s", 850.0, "rpm", vmin=0.0, group="vehicle")
_add("delta_max", "parameter", "Elevon deflection limit |delta_i| <= delta_max", "rad", 0.5, "deg", vmin=0.0, group="vehicle")

# Solver ----------------------------------------------------------------------------------------
_add("default_tolerance", "parameter", "Relative (and absolute) tolerance of the adaptive solver when fmi2SetupExperiment gives none", "1", 1e-6, vmin=0.0, group="solver")
_add("max_step", "parameter", "Largest internal step of the adaptive solver", "s", 0.02, "ms", vmin=0.0, group="solver")
_add("fixed_step", "parameter", "Internal step of the fixed-step RK4 solver (each communication step is split into equal substeps no longer than this)", "s", 0.001, "ms", vmin=0.0, group="solver")
_add("solver", "parameter", "Integrator: 0 = adaptive Dormand-Prince 5(4), 1 = fixed-step classical RK4", vtype="Integer", start=0, vmin=0, vmax=1, group="solver")

# Continuous states (Model Exchange) and their derivatives --------------------------------------
PAPER_STATES: tuple[str, ...] = ("pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r",
                                 "quat_w", "quat_x", "quat_y", "quat_z")
_DER_UNITS = {"pos_n": "m/s", "pos_e": "m/s", "pos_d": "m/s", "u": "m/s2", "v": "m/s2", "w": "m/s2",
              "p": "rad/s2", "q": "rad/s2", "r": "rad/s2", "quat_w": "1/s", "quat_x": "1/s", "quat_y": "1/s",
              "quat_z": "1/s"}
_DER_EQ = {"pos_n": "Eq. 92", "u": "Eq. 99", "p": "Eq. 99", "quat_w": "Eq. 90"}
for _s in PAPER_STATES:
    _eq = _DER_EQ.get(_s, _DER_EQ.get({"pos_e": "pos_n", "pos_d": "pos_n", "v": "u", "w": "u", "q": "p",
                                        "r": "p"}.get(_s, "quat_w")))
    _add(f"der({_s})", "local", f"Time derivative of {_s} ({_eq})", _DER_UNITS[_s], group="derivative",
         derivative_of=_s)

# Beyond the paper (issue 15; every feature off by default, docs/model.md "Beyond the paper") ---------
# Appended after the paper's variables so that their value references stay what they were.
_ACT = (("omega1", "Left propeller speed", "rad/s", "rpm"), ("omega2", "Right propeller speed", "rad/s", "rpm"),
        ("delta1", "Left elevon deflection", "rad", "deg"), ("delta2", "Right elevon deflection", "rad", "deg"))
for _n, _d, _u, _du in _ACT:
    _add(f"{_n}_cmd", "output", f"{_d} commanded: the input saturated at its limit", _u, display_unit=_du,
         group="actuator_output")
for _n, _d, _u, _du in _ACT:
    _add(f"{_n}_act", "output", f"{_d} acting on the airframe: lag_{_n} with actuator_dynamics = 1, else the "
         "command", _u, display_unit=_du, group="actuator_output")
for _ax, _b in (("x", "b1"), ("y", "b2"), ("z", "b3")):
    _add(f"accel_{_ax}", "output", f"Accelerometer: specific force at the IMU (imu_x, imu_y, imu_z), {_b}: "
         "(aerodynamic + propulsive + ground force)/m + dw/dt x r_imu + w x (w x r_imu)", "m/s2", group="sensor_output")
for _ax, _b, _s in (("x", "b1", "p"), ("y", "b2", "q"), ("z", "b3", "r")):
    _add(f"gyro_{_ax}", "output", f"Gyro: body rate about {_b} (= {_s})", "rad/s", display_unit="deg/s",
         group="sensor_output")
for _ax, _b, _s in (("x", "b1", "p"), ("y", "b2", "q"), ("z", "b3", "r")):
    _add(f"angacc_{_ax}", "output", f"Body angular acceleration about {_b} (= der({_s}), for INDI-type controllers)",
         "rad/s2", group="sensor_output")
_add("ground_force", "output", "Total normal force of the ground on the contact points (0 in the air or with "
     "ground_contact = 0)", "N", group="ground_output")
_add("ground_clearance", "output", "Height of the lowest contact point above the ground plane ground_d (< 0: "
     "penetration)", "m", group="ground_output")

_add("tau_omega", "parameter", "Propeller speed time constant: first-order lag d(omega_i)/dt = (omega_cmd - "
     "omega_i)/tau_omega (actuator_dynamics = 1)", "s", 0.03, "ms", vmin=0.0, group="actuator")
_add("tau_delta", "parameter", "Elevon time constant: first-order lag (delta_cmd - delta_i)/tau_delta, then the "
     "rate limit (actuator_dynamics = 1)", "s", 0.02, "ms", vmin=0.0, group="actuator")
_add("delta_rate_max", "parameter", "Elevon rate limit |d(delta_i)/dt| <= delta_rate_max (actuator_dynamics = 1)",
     "rad/s", 6.0, "deg/s", vmin=0.0, group="actuator")
for _ax, _b in (("x", "b1"), ("y", "b2"), ("z", "b3")):
    _add(f"imu_{_ax}", "parameter", f"IMU (accelerometer) position from the CG, {_b}", "m", 0.0, group="sensor")
_add("ground_d", "parameter", "Flat ground: NED down coordinate of the ground plane (ground_contact = 1)", "m", 0.0,
     group="ground")
_add("ground_stiffness", "parameter", "Ground spring per contact point: normal force k d + c d d' at penetration d "
     "(Hunt-Crossley, ground_contact = 1)", "N/m", 1000.0, vmin=0.0, group="ground")
_add("ground_damping", "parameter", "Ground damping per contact point: c of k d + c d d' (damping proportional to "
     "the penetration: no force jump at touchdown)", "N.s/m2", 2.0e4, vmin=0.0, group="ground")
_add("ground_friction", "parameter", "Ground friction coefficient mu (regularised Coulomb friction)", "1", 0.5,
     vmin=0.0, group="ground")
_add("ground_slip_speed", "parameter", "Slip speed of the regularised Coulomb friction: mu N v / sqrt(|v|^2 + "
     "v_s^2)", "m/s", 0.02, vmin=0.0, group="ground")
_add("fin_height", "parameter", "Tail fins: their contact points at the trailing edge, +-fin_height along b3 from "
     "the wing plane (the wing tips are the other two)", "m", 0.12, vmin=0.0, group="ground")
_add("actuator_dynamics", "parameter", "Actuator dynamics: 0 = off (the paper's model: the inputs act at once), "
     "1 = first-order lags, elevon rate limit", vtype="Integer", start=0, vmin=0, vmax=1, group="actuator")
_add("ground_contact", "parameter", "Ground contact: 0 = off (the paper's model: no ground), 1 = flat ground at "
     "ground_d with spring-damper contact points and friction", vtype="Integer", start=0, vmin=0, vmax=1,
     group="ground")

LAG_STATES: tuple[str, ...] = tuple(f"lag_{n}" for n, *_ in _ACT)
for (_n, _d, _u, _du), _s in zip(_ACT, LAG_STATES):
    _add(_s, "local", f"Actuator state: {_d.lower()} (actuator_dynamics = 1; with 0 held at the saturated input at "
         "initialisation, derivative 0)", _u, display_unit=_du, group="actuator_state")
for (_n, _d, _u, _du), _s in zip(_ACT, LAG_STATES):
    _add(f"der({_s})", "local", f"Time derivative of {_s} (first-order lag{', rate-limited' if 'delta' in _n else ''}"
         "; 0 with actuator_dynamics = 0)", f"{_u}/s" if _u == "rad" else "rad/s2", group="derivative",
         derivative_of=_s)
STATES: tuple[str, ...] = PAPER_STATES + LAG_STATES

INTEGER_VR_BASE = 1000


def _build() -> tuple[Variable, ...]:
    out: list[Variable] = []
    n_real = 0
    n_int = 0
    for name, vtype, caus, desc, unit, dunit, start, vmin, vmax, group, der in _rows:
        if vtype == "Real":
            vr = n_real
            n_real += 1
        else:
            vr = INTEGER_VR_BASE + n_int
            n_int += 1
        out.append(Variable(name, vr, vtype, caus, desc, unit, dunit, start, vmin, vmax, group, der))
    names = [v.name for v in out]
    if len(set(names)) != len(names):
        raise RuntimeError("duplicate variable name in the variable table")
    for v in out:
        if v.unit and v.unit not in UNITS:
            raise RuntimeError(f"variable {v.name}: unit {v.unit!r} is not in UNITS")
        if v.display_unit and v.display_unit not in UNITS[v.unit][1]:
            raise RuntimeError(f"variable {v.name}: display unit {v.display_unit!r} not defined for {v.unit}")
    return tuple(out)


VARIABLES: tuple[Variable, ...] = _build()
BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}
INPUTS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "input")
OUTPUTS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "output")
PARAMETERS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "parameter")
VEHICLE_PARAMETERS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.group == "vehicle")
INITIAL_STATE_PARAMETERS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.group == "initial")

# Where each vehicle default comes from (the vehicle table of docs/variables.md; tests/test_docs.py keeps
# every vehicle parameter here).
PROVENANCE: dict[str, str] = {
    'mass': 'MAVion set',
    'g': 'standard',
    'rho': 'ISA sea level',
    'Jxx': 'MAVion set (rough estimate; flat plate gives 0.0064)',
    'Jyy': 'MAVion set (rough estimate; flat plate 0.0016)',
    'Jzz': 'MAVion set (flat plate 0.0080)',
    'Jxy': 'xz symmetry',
    'Jxz': 'assumed 0',
    'Jyz': 'xz symmetry',
    'Jpx': 'MAVion set, Eq. 87 (disk)',
    'Jpn': 'MAVion set',
    'kf': 'MAVion set; decision 2 of docs/model.md (alt. 7.84e-6)',
    'km': 'MAVion set',
    'chord': 'paper Sec. VII.B (210 mm)',
    'span': 'paper Sec. VII.B (420 mm)',
    'wing_area': 'b c = 0.0882',
    'dry_area': 'MAVion: all wet',
    'prop_radius': 'MAVion set',
    'Cd0': 'MAVion set',
    'Cy0': 'MAVion set',
    'Cla': 'thin airfoil, Eq. 62',
    'ac_offset': '-0.1 c: AC 0.1c behind CG (10 % static margin, Sec. VII.B)',
    'phi_mw_p': '|Clp|/2 = 0.25, Eq. 60',
    'phi_mw_q': '|Cmq|/2, Eq. 60',
    'phi_mw_r': '|Cnr|/2, Eq. 60',
    'phi': 'decision 5 of docs/model.md (source: 0, excluded by the paper)',
    'xi_f': 'MAVion set (elevons 33 % of chord)',
    'xi_m': 'MAVion set',
    'p1_x': 'MAVion set, Eq. 98',
    'p1_y': 'MAVion set, Eq. 98',
    'p1_z': 'MAVion set, Eq. 98',
    'p2_x': 'MAVion set, Eq. 98',
    'p2_y': 'MAVion set, Eq. 98',
    'p2_z': 'MAVion set, Eq. 98',
    'a1_x': 'MAVion set, Eq. 98',
    'a1_y': 'MAVion set, Eq. 98',
    'a1_z': 'MAVion set, Eq. 98',
    'a2_x': 'MAVion set, Eq. 98',
    'a2_y': 'MAVion set, Eq. 98',
    'a2_z': 'MAVion set, Eq. 98',
    'omega_max': 'MAVion set (to be confirmed in the source)',
    'delta_max': 'MAVion set (to be confirmed in the source)',
}
N_REAL: int = sum(1 for v in VARIABLES if v.type == "Real")
N_INTEGER: int = sum(1 for v in VARIABLES if v.type == "Integer")

MODEL_NAME = "TailSitter"
MODEL_IDENTIFIER = "TailSitter"
DERIVATIVES: tuple[str, ...] = tuple(f"der({s})" for s in STATES)

# Structure of the equations: which states and inputs each output and derivative depends on
# (ModelStructure of modelDescription.xml; checked against the directional derivatives by a test).
_Q = ("quat_w", "quat_x", "quat_y", "quat_z")
_VB = ("u", "v", "w")
_OM = ("p", "q", "r")
_WIND = ("wind_n", "wind_e", "wind_d")
_LAG = LAG_STATES
_AIR = _VB + _OM + _Q + INPUTS + _LAG   # the aerodynamic and propulsive wrench
_ALL = _AIR + ("pos_d",)                 # and the ground contact
_GROUND = ("pos_d",) + _Q + _VB + _OM
DEPENDENCIES: dict[str, tuple[str, ...]] = {
    **{s: (s,) for s in STATES},
    **{n: _Q + _VB for n in ("vel_n", "vel_e", "vel_d")},
    **{n: _Q for n in ("roll", "pitch", "yaw")},
    **{n: _VB + _Q + _WIND for n in ("airspeed", "alpha", "beta")},
    "thrust1": ("omega1", "lag_omega1"),
    "thrust2": ("omega2", "lag_omega2"),
    **{n: _AIR for n in ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")},
    **{f"der({s})": _Q + _VB for s in ("pos_n", "pos_e", "pos_d")},
    **{f"der({s})": _ALL for s in _VB + _OM},
    **{f"der({s})": _Q + _OM for s in _Q},
    **{f"{n}_cmd": (n,) for n, *_ in _ACT},
    **{f"{n}_act": (n, f"lag_{n}") for n, *_ in _ACT},
    **{f"der(lag_{n})": (n, f"lag_{n}") for n, *_ in _ACT},
    **{f"accel_{a}": _ALL for a in "xyz"},
    **{f"gyro_{a}": (s,) for a, s in zip("xyz", _OM)},
    **{f"angacc_{a}": _ALL for a in "xyz"},
    "ground_force": _GROUND,
    "ground_clearance": ("pos_d",) + _Q,
}
# Outputs that depend directly (algebraically) on the inputs at the same instant.
FEEDTHROUGH: dict[str, tuple[str, ...]] = {
    n: tuple(d for d in deps if d in INPUTS) for n, deps in DEPENDENCIES.items() if n in OUTPUTS}


def defaults(names: tuple[str, ...] = PARAMETERS) -> dict[str, float]:
    """Start values of the named variables (the FMU's defaults)."""
    return {n: float(BY_NAME[n].start) for n in names if BY_NAME[n].start is not None}
