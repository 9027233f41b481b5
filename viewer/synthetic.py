"""A realistic-looking synthetic flight (hover, climb, pitch-down transition to cruise, turn).

Used by the tests and the bench; it is kinematically consistent (positions integrate the
velocities, body rates match the attitude, forces are m a - m g) but it is not a simulation.  It
carries the columns of a scenario result file (tailsitter_fmu.flight.phases): a ``phase`` code at
every sample and setpoint columns ``ref_<variable>``, plus one column the variable table does not
know (``omega1_act``, an actuator's measured speed) so that a reader must cope with it.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from tailsitter_fmu.flight.phases import CODES

from .frames import quat_from_euler_zyx, quat_to_matrix

COLUMNS = ("time", "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "u", "v", "w", "p", "q", "r",
           "quat_w", "quat_x", "quat_y", "quat_z", "roll", "pitch", "yaw", "airspeed", "alpha", "beta",
           "thrust1", "thrust2", "F_x", "F_y", "F_z", "M_x", "M_y", "M_z",
           "omega1", "omega2", "delta1", "delta2", "wind_n", "wind_e", "wind_d")
REF_COLUMNS = ("ref_pos_n", "ref_pos_e", "ref_pos_d", "ref_vel_n", "ref_vel_e", "ref_vel_d", "ref_yaw", "ref_pitch",
               "ref_roll", "ref_airspeed")
EXTRA_COLUMNS = ("phase", "omega1_act")
MASS, G, KF = 0.438, 9.81, 4.48e-6


def _smooth(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def hover_to_cruise(duration: float = 20.0, rate: float = 100.0, wind_e: float = 1.0, cruise_speed: float = 14.0,
                    lag: float = 0.4, scenario_columns: bool = True, altitude: float = 50.0) -> np.ndarray:
    """Structured array (FMPy result layout) of a hover -> cruise flight of ``duration`` s.

    The flight starts ``altitude`` m above the ground (pos_d = -altitude; the ground is at the NED
    origin's height, ``ground_d`` = 0).  ``lag``: how far (s) the flight trails its setpoints
    (``ref_*``).  ``scenario_columns=False`` gives a plain FMPy result (no phase, refs or extras).
    """
    n = int(round(duration * rate)) + 1
    t = np.linspace(0.0, duration, n)
    s = t / duration
    tr = _smooth((s - 0.2) / 0.3)  # transition between 20 % and 50 % of the flight
    turn = _smooth((s - 0.65) / 0.25)
    pitch = math.radians(90.0) - tr * math.radians(78.0)  # 90 deg hover -> 12 deg cruise
    yaw = turn * math.radians(90.0)  # then a turn to the east
    roll = np.sin(np.pi * np.clip((s - 0.65) / 0.25, 0, 1)) * math.radians(25.0)
    speed = 0.3 + tr * cruise_speed
    climb = 1.5 * _smooth(s / 0.15) * (1 - tr) + 0.3
    vel = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), -climb], axis=-1)
    dt = np.diff(t, prepend=t[0])
    pos = np.cumsum(vel * dt[:, None], axis=0)
    pos[:, 2] -= altitude
    q = quat_from_euler_zyx(roll, pitch, yaw)
    R = quat_to_matrix(q)
    vb = np.einsum("nji,nj->ni", R, vel)
    wind = np.zeros((n, 3))
    wind[:, 1] = wind_e
    va = np.einsum("nji,nj->ni", R, vel - wind)
    airspeed = np.linalg.norm(va, axis=1)
    alpha = np.arctan2(va[:, 2], va[:, 0])
    beta = np.arctan2(va[:, 1], np.hypot(va[:, 0], va[:, 2]))
    omega = 560.0 - 200.0 * tr + 30 * np.sin(2 * np.pi * t / 3.0)
    delta = np.radians(-8.0 * tr + 4.0 * np.sin(2 * np.pi * t / 4.0))
    droll = np.radians(6.0) * np.sin(np.pi * np.clip((s - 0.65) / 0.25, 0, 1))
    rates = np.gradient(np.stack([roll, np.full(n, 0.0) + pitch, yaw], axis=-1), t, axis=0)
    acc = np.gradient(vel, t, axis=0)
    force = np.einsum("nji,nj->ni", R, MASS * (acc - np.array([0.0, 0.0, G])))  # F = m a - m g, body axes
    moment = 0.0036 * np.gradient(rates, t, axis=0)
    cols: dict[str, npt.NDArray[np.float64]] = {
        "time": t, "pos_n": pos[:, 0], "pos_e": pos[:, 1], "pos_d": pos[:, 2] - 0.0,
        "vel_n": vel[:, 0], "vel_e": vel[:, 1], "vel_d": vel[:, 2], "u": vb[:, 0], "v": vb[:, 1], "w": vb[:, 2],
        "p": rates[:, 0], "q": rates[:, 1], "r": rates[:, 2],
        "quat_w": q[:, 0], "quat_x": q[:, 1], "quat_y": q[:, 2], "quat_z": q[:, 3],
        "roll": roll, "pitch": pitch, "yaw": yaw, "airspeed": airspeed, "alpha": alpha, "beta": beta,
        "thrust1": KF * omega ** 2, "thrust2": KF * omega ** 2,
        "F_x": force[:, 0], "F_y": force[:, 1], "F_z": force[:, 2],
        "M_x": moment[:, 0], "M_y": moment[:, 1], "M_z": moment[:, 2],
        "omega1": -omega, "omega2": omega, "delta1": delta - droll, "delta2": delta + droll,
        "wind_n": wind[:, 0], "wind_e": wind[:, 1], "wind_d": wind[:, 2],
    }
    names = list(COLUMNS)
    if scenario_columns:
        def ahead(a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
            return np.interp(np.minimum(t + lag, t[-1]), t, a)

        for c in ("pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "yaw", "pitch", "roll"):
            cols["ref_" + c] = ahead(cols[c])
        cols["ref_airspeed"] = ahead(speed)
        phase = np.full(n, CODES["hover"], dtype=np.float64)
        phase[(s >= 0.2) & (s < 0.5)] = CODES["transition"]
        phase[s >= 0.5] = CODES["cruise"]
        phase[(s >= 0.65) & (s < 0.9)] = CODES["turn"]
        cols["phase"] = phase
        cols["omega1_act"] = np.interp(t - 0.02, t, cols["omega1"])  # a measured speed, 20 ms late
        names += list(REF_COLUMNS) + list(EXTRA_COLUMNS)
    out = np.zeros(n, dtype=[(c, np.float64) for c in names])
    for c in names:
        out[c] = cols[c]
    return out


def write_csv(path: str, result: np.ndarray) -> None:
    """FMPy's CSV layout (quoted header names)."""
    names = result.dtype.names or ()
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(f'"{c}"' for c in names) + "\n")
        np.savetxt(f, np.column_stack([result[c] for c in names]), delimiter=",", fmt="%.17g")


def envelope_rows(n: int = 25) -> list[dict[str, float | str]]:
    """A plausible trim envelope (shape of the paper's Fig. 11, values not from the model)."""
    rows: list[dict[str, float | str]] = []
    for th in np.linspace(10.0, 90.0, n):
        x = (90.0 - th) / 80.0
        V = 14.0 * x ** 0.8
        omega = 580.0 - 230.0 * x + 60 * x ** 3
        delta = -12.0 * x * (1 - x) - 1.0 * x
        rows.append({"theta_deg": th, "alpha_deg": th, "airspeed": V,  # level flight: alpha = theta
                     "omega": omega, "delta_deg": delta, "thrust": 4.48e-6 * omega ** 2, "branch": 1})
    return rows


def write_envelope_csv(path: str, rows: list[dict[str, float | str]]) -> None:
    cols = list(rows[0])
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(cols) + "\n")
        for r in rows:
            f.write(",".join(str(r[c]) for c in cols) + "\n")
