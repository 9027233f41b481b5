"""The parameters the identification commands estimate: units, scales, and what excites each.

``NEEDS`` is what a data set must contain for a parameter to be determined: the rank check
(``rank.py``) quotes it when it refuses a design.
"""

from __future__ import annotations

from ..variables import BY_NAME


class IdentificationError(ValueError):
    """Data or a request the identification cannot use; the message names the problem."""


# What a static wind tunnel determines (the list); the flight adds the damping, the inertias.
WINDTUNNEL: tuple[str, ...] = ("Cd0", "Cy0", "Cla", "ac_offset", "xi_f", "xi_m", "kf", "km")
FLIGHT: tuple[str, ...] = WINDTUNNEL + ("phi_mw_p", "phi_mw_q", "phi_mw_r", "Jxx", "Jyy", "Jzz")
# Estimable on request (--free): the product of inertia of an xz-symmetric vehicle and the phi norm weight.
FLIGHT_OPTIONAL: tuple[str, ...] = ("Jxz", "phi")

# Typical magnitudes: the step scale of the complex-step derivatives and of the solver, when the given
# value is zero.
TYPICAL: dict[str, float] = {"Cd0": 0.1, "Cy0": 0.1, "Cla": 6.0, "ac_offset": 0.02, "xi_f": 0.3, "xi_m": 0.6,
                             "kf": 4e-6, "km": 2e-7, "phi_mw_p": 0.25, "phi_mw_q": 0.25, "phi_mw_r": 0.25,
                             "Jxx": 4e-3, "Jyy": 4e-3, "Jzz": 7e-3, "Jxz": 1e-3, "phi": 0.1}

NEEDS: dict[str, str] = {
    "Cd0": "airspeed with small angles of attack (the drag), or thrust over the wing (the propwash drag)",
    "Cy0": "sideslip at airspeed (beta != 0)",
    "Cla": "airspeed at several angles of attack (the lift)",
    "ac_offset": "the pitching moment at airspeed and angle of attack",
    "xi_f": "elevon deflections (delta1, delta2 != 0) at airspeed or in the propwash (thrust)",
    "xi_m": "elevon deflections (delta1, delta2 != 0) at airspeed or in the propwash, with a pitching moment",
    "kf": "propeller speeds (omega1, omega2 != 0)",
    "km": "|omega1| != |omega2| (counter-rotating propellers at equal speeds cancel their reaction torques)",
    "phi_mw_p": "roll rates at airspeed or in the propwash",
    "phi_mw_q": "pitch rates at airspeed",
    "phi_mw_r": "yaw rates at airspeed",
    "Jxx": "roll accelerations driven by a moment of known scale (differential lift or thrust)",
    "Jyy": "pitch accelerations (with the scale set through ac_offset's yaw moment or the gyroscopic torque)",
    "Jzz": "yaw accelerations driven by a moment of known scale (differential thrust)",
    "Jxz": "coupled roll and yaw accelerations",
    "phi": "body rates at low airspeed (phi only matters where |B w| is comparable with the airspeed)",
}


def unit(name: str) -> str:
    return BY_NAME[name].unit or "1"


def scale_of(name: str, value: float) -> float:
    """The scale of a parameter for steps and conditioning: its given value, else its typical size."""
    return abs(value) if value != 0.0 else TYPICAL.get(name, 1.0)


def check_names(names: tuple[str, ...] | list[str], allowed: tuple[str, ...], what: str) -> None:
    bad = [n for n in names if n not in allowed]
    if bad:
        raise IdentificationError(f"{what}: {', '.join(repr(b) for b in bad)} cannot be estimated here "
                                  f"(the parameters this command estimates: {', '.join(allowed)})")


def free_set(default: tuple[str, ...], optional: tuple[str, ...], fix: list[str], free: list[str]) -> tuple[str, ...]:
    """The parameters to estimate: ``default`` plus ``free`` (from ``optional``), minus ``fix``."""
    check_names(fix, default + optional, "--fix")
    check_names(free, optional, "--free")
    names = [n for n in default + optional if (n in default or n in free) and n not in fix]
    if not names:
        raise IdentificationError("every parameter is fixed: nothing to estimate")
    return tuple(names)
