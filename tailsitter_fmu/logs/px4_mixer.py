"""How a PX4 log's actuator outputs become omega1 omega2 delta1 delta2 (docs/logs.md).

PX4's control allocation publishes normalised commands: ``actuator_motors.control[12]`` in [0, 1]
(NaN: stopped) and ``actuator_servos.control[8]`` in [-1, 1].  Each FMU input is linear in one of
them (the map file, tailsitter_fmu/logs/data/px4-mavion.toml for the MAVion)::

    [omega1]  motor = 1, omega_at_max = 850.0, direction = -1   # omega = direction * omega_at_max * control
    [delta1]  servo = 1, deflection = 0.5, sign = 1             # delta = sign * deflection * control
    [pwm]     mixer = "builtin"                                 # actuator_outputs (PWM) through a SITL mixer

``actuator_motors`` holds each motor's relative thrust; PX4's output driver turns it into the motor's
signal by its thrust model, ``thrust = f signal^2 + (1 - f) signal`` with f = ``THR_MDL_FAC``
(src/lib/mixer_module/functions/FunctionMotors.hpp, updateValues): :func:`motor_signal` does the same
with the log's own THR_MDL_FAC before the map, which is linear in the signal (a propeller's speed is
what its ESC's signal sets).  A command outside its range (motors below 0 or above 1, servos beyond +-1,
by more than 1e-6) is refused, naming it; so is a NaN servo command.  Logs without actuator_motors/actuator_servos (PX4
before control allocation) carry PWM in ``actuator_outputs.output[16]``: those go through the
``[pwm]`` mixer (the ArduPilot bridge's format, tailsitter_fmu/sitl/mixer.py).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..files import read_text
from .common import LogError

MOTORS = 12   # actuator_motors.control
SERVOS = 8    # actuator_servos.control
TOLERANCE = 1e-6
_KEYS = {"omega1": {"motor", "omega_at_max", "direction"}, "omega2": {"motor", "omega_at_max", "direction"},
         "delta1": {"servo", "deflection", "sign"}, "delta2": {"servo", "deflection", "sign"}}


def motor_signal(thrust: np.ndarray, thrust_factor: float) -> np.ndarray:
    """The motors' signals of their relative thrusts (actuator_motors.control) under PX4's thrust model
    ``thrust = f signal^2 + (1 - f) signal`` (FunctionMotors.hpp: the positive root; f = THR_MDL_FAC,
    0 < f <= 1; f = 0: the signal is the thrust).  NaN (a stopped motor) stays NaN."""
    c = np.asarray(thrust, dtype=float)
    f = float(thrust_factor)
    if not 0.0 < f <= 1.0:
        return c.copy()
    b = 1.0 - f
    with np.errstate(invalid="ignore"):
        return np.where(c > 0.0, -b / (2 * f) + np.sqrt(b * b / (4 * f * f) + np.clip(c, 0.0, None) / f),
                        np.where(c < 0.0, b / (2 * f) - np.sqrt(b * b / (4 * f * f) - np.clip(c, None, 0.0) / f), c))


@dataclass(frozen=True)
class ActuatorMap:
    motor: tuple[int, int]                 # 1-based actuator_motors index of omega1, omega2
    omega_gain: tuple[float, float]        # direction * omega_at_max
    servo: tuple[int, int]                 # 1-based actuator_servos index of delta1, delta2
    delta_gain: tuple[float, float]        # sign * deflection
    pwm_mixer: str | None = "builtin"      # the mixer of actuator_outputs ("builtin", a path, or None)
    source: str = "<built-in PX4 MAVion map>"

    def from_normalised(self, motors: np.ndarray, servos: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(n, 4) omega1 omega2 delta1 delta2 from (n, >= max motor) and (n, >= max servo) commands at
        the times t (for the messages)."""
        out = np.empty((motors.shape[0], 4))
        for i, (k, g) in enumerate(zip(self.motor, self.omega_gain)):
            if k > motors.shape[1]:
                raise LogError(f"{self.source}: omega{i + 1} reads motor {k}, the log has {motors.shape[1]}")
            c = motors[:, k - 1]
            c = np.where(np.isnan(c), 0.0, c)   # NaN: disarmed, the motor stopped
            _range(c, 0.0, 1.0, f"actuator_motors.control[{k - 1}] (omega{i + 1})", t)
            out[:, i] = g * np.clip(c, 0.0, 1.0)
        for i, (k, g) in enumerate(zip(self.servo, self.delta_gain)):
            if k > servos.shape[1]:
                raise LogError(f"{self.source}: delta{i + 1} reads servo {k}, the log has {servos.shape[1]}")
            c = servos[:, k - 1]
            _range(c, -1.0, 1.0, f"actuator_servos.control[{k - 1}] (delta{i + 1})", t)
            out[:, 2 + i] = g * np.clip(c, -1.0, 1.0)
        return out


def _range(c: np.ndarray, lo: float, hi: float, what: str, t: np.ndarray) -> None:
    bad = ~((c >= lo - TOLERANCE) & (c <= hi + TOLERANCE))
    if bad.any():
        k = int(np.argmax(bad))
        raise LogError(f"{what} = {float(c[k])!r} at t = {t[k]:.3f} s is outside [{lo:g}, {hi:g}]")


def _number(src: str, key: str, v: object, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise LogError(f"{src}: {key} = {v!r} is not a finite number")
    if positive and not float(v) > 0.0:
        raise LogError(f"{src}: {key} = {v!r} must be > 0")
    return float(v)


def _index(src: str, key: str, v: object, n: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= n:
        raise LogError(f"{src}: {key} = {v!r} must be 1..{n}")
    return v


def _sign(src: str, key: str, v: object) -> float:
    if isinstance(v, bool) or v not in (1, -1):
        raise LogError(f"{src}: {key} = {v!r} must be 1 or -1")
    return float(v)


def parse_actuator_map(data: dict, source: str = "<actuator map>") -> ActuatorMap:
    unknown = sorted(set(data) - set(_KEYS) - {"pwm"})
    if unknown:
        raise LogError(f"{source}: unknown table {unknown[0]!r} (known: omega1, omega2, delta1, delta2, pwm)")
    for name, keys in _KEYS.items():
        t = data.get(name)
        if not isinstance(t, dict):
            raise LogError(f"{source}: no [{name}] table")
        extra, missing = sorted(set(t) - keys), sorted(keys - set(t))
        if extra or missing:
            raise LogError(f"{source}: [{name}] " + (f"has unknown key {extra[0]!r}" if extra else f"lacks {missing[0]!r}")
                           + f" (keys: {', '.join(sorted(keys))})")
    motor = tuple(_index(source, f"[omega{i}] motor", data[f"omega{i}"]["motor"], MOTORS) for i in (1, 2))
    servo = tuple(_index(source, f"[delta{i}] servo", data[f"delta{i}"]["servo"], SERVOS) for i in (1, 2))
    if motor[0] == motor[1] or servo[0] == servo[1]:
        raise LogError(f"{source}: omega1 and omega2 (or delta1 and delta2) read the same output")
    og = tuple(_sign(source, f"[omega{i}] direction", data[f"omega{i}"]["direction"])
               * _number(source, f"[omega{i}] omega_at_max", data[f"omega{i}"]["omega_at_max"], True) for i in (1, 2))
    dg = tuple(_sign(source, f"[delta{i}] sign", data[f"delta{i}"]["sign"])
               * _number(source, f"[delta{i}] deflection", data[f"delta{i}"]["deflection"], True) for i in (1, 2))
    pwm = data.get("pwm", {})
    if not isinstance(pwm, dict) or set(pwm) - {"mixer"}:
        raise LogError(f"{source}: [pwm] takes one key, mixer = \"builtin\" or the path of a mixer file")
    mixer = pwm.get("mixer", "builtin")
    if not isinstance(mixer, str) or not mixer:
        raise LogError(f"{source}: [pwm] mixer = {mixer!r} must be \"builtin\" or a path")
    return ActuatorMap(motor, og, servo, dg, mixer, source)  # type: ignore[arg-type]


def default_map_text() -> str:
    return resources.files(__package__).joinpath("data", "px4-mavion.toml").read_text(encoding="utf-8")


def load_actuator_map(path: str | Path | None = None) -> ActuatorMap:
    """The map of a TOML file, or the MAVion's (``None``)."""
    if path is None:
        return parse_actuator_map(tomllib.loads(default_map_text()))
    p = Path(path)
    text = read_text(p, "actuator map", LogError)
    try:
        return parse_actuator_map(tomllib.loads(text), str(p))
    except tomllib.TOMLDecodeError as e:
        raise LogError(f"actuator map {str(p)!r} is malformed: {e}") from None
