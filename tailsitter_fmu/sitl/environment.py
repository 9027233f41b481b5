"""The SITL flight's environment: the bridge's settings file (wind, turbulence, vehicle parameters) and
the wind table the C bridge interpolates.

The settings file has the scenario files' tables (docs/control.md, docs/turbulence.md) and one of its
own::

    [wind]              # steady wind: speed (m/s), from_deg (blowing from, deg from north), rise (s)
    speed = 3.0
    from_deg = 270.0

    [turbulence]        # Dryden turbulence: intensity = "light" | "moderate" | "severe", seed, ...
    intensity = "light"

    [parameters]        # the FMU's parameters (the vehicle), e.g. mass = 0.45

    [sitl]              # how the turbulence is sampled (below); the longest flight it covers
    advection_speed = 12.0
    turbulence_height = 15.0
    duration = 1200.0

    [sensors]           # PX4 only: the simulated sensors' rates and noise (sensors.py, docs/sitl-px4.md)
    noise = true
    seed = 0

A scenario flies a planned path, so its turbulence is the frozen field sampled along that path.  A
SITL flight is the autopilot's, unknown in advance: its turbulence is the same frozen field sampled
at a constant air-relative speed ``advection_speed`` (m/s, combined with the turbulence's own rms
as in docs/turbulence.md) along the mean wind, at the intensities and scale lengths of the height
``turbulence_height`` (m) (docs/sitl.md, decision).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..files import read_text
from ..flight.plan import wind_profile
from ..flight.scenario_file import environment_from_dict
from ..flight.settings import ScenarioError, Turbulence, Wind
from ..flight.turbulence import advection_speed, intensities, sample, scale_lengths
from .core import Wind as WindTable
from .sensors import Sensors
from .sensors import check as check_sensors

WIND_DT = 0.02  # s between two rows of the wind table (the bridge interpolates linearly)
MAX_DURATION = 7200.0  # s


@dataclass(frozen=True)
class SitlSettings:
    advection_speed: float = 12.0    # m/s
    turbulence_height: float = 15.0  # m
    duration: float = 1200.0         # s: the wind table's length (held after it)


@dataclass(frozen=True)
class Environment:
    wind: Wind = field(default_factory=Wind)
    turbulence: Turbulence = field(default_factory=Turbulence)
    parameters: dict[str, float] = field(default_factory=dict)
    sitl: SitlSettings = field(default_factory=SitlSettings)
    source: str = "<defaults>"
    sensors: Sensors = field(default_factory=Sensors)
    has_sensors: bool = False      # the file has a [sensors] table (which only the PX4 bridge reads)


def parse_environment(data: dict, source: str = "<settings>") -> Environment:
    wind, turb, params, tables = environment_from_dict(data, source, {"sitl": SitlSettings, "sensors": Sensors})
    s = tables["sitl"]
    sensors = check_sensors(tables["sensors"], source)
    if not 0.0 <= s.advection_speed <= 100.0:
        raise ScenarioError(f"{source}: [sitl] advection_speed = {s.advection_speed:g} m/s must be within 0 to 100")
    if not 0.0 <= s.turbulence_height <= 10000.0:
        raise ScenarioError(f"{source}: [sitl] turbulence_height = {s.turbulence_height:g} m must be within 0 to 10000")
    if not 0.0 < s.duration <= MAX_DURATION:
        raise ScenarioError(f"{source}: [sitl] duration = {s.duration:g} s must be within 0 to {MAX_DURATION:g} s")
    return Environment(wind, turb, params, s, source, sensors, "sensors" in data)


def load_environment(path: str | Path | None) -> Environment:
    if path is None:
        return Environment()
    p = Path(path)
    text = read_text(p, "settings file", ScenarioError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"settings file {str(p)!r} is not valid TOML: {e}") from None
    return parse_environment(data, str(p))


def with_wind(env: Environment, speed: float | None, from_deg: float | None) -> Environment:
    """The environment with the steady wind of the command line (``--wind``, ``--wind-from``)."""
    if speed is None and from_deg is None:
        return env
    w = env.wind
    data = {"speed": w.speed if speed is None else speed, "from_deg": from_deg if from_deg is not None else w.from_deg,
            "rise": w.rise}
    data = {k: v for k, v in data.items() if v is not None}
    wind = environment_from_dict({"wind": data}, "--wind")[0]
    return Environment(wind, env.turbulence, env.parameters, env.sitl, env.source, env.sensors, env.has_sensors)


def wind_table(env: Environment) -> WindTable:
    """The wind (NED, m/s) at t = k WIND_DT over ``[sitl] duration``: the steady wind (from north when
    no direction is given) plus the turbulence (module doc)."""
    n = int(math.ceil(env.sitl.duration / WIND_DT)) + 1
    t = np.arange(n) * WIND_DT
    w = env.wind
    steady = wind_profile(w, t, 0.0) if w.speed > 0 else np.zeros((n, 3))
    table = steady.copy()
    tb = env.turbulence
    d = tb.dryden()
    if tb.on:
        h = np.full(n, env.sitl.turbulence_height)
        su, sv, sw = intensities(h, d)
        if np.any(su > 0) or np.any(sw > 0):
            V = advection_speed(np.full(n, env.sitl.advection_speed), su)
            Lu, Lv, Lw = scale_lengths(h)
            unit = sample(V[1:] * WIND_DT, [Lu[1:], Lv[1:], Lw[1:]], int(tb.seed))
            fade = np.ones(n) if tb.rise <= 0 else 0.5 * (1 - np.cos(np.pi * np.clip(t / tb.rise, 0, 1)))
            psi = math.radians(w.from_deg if w.from_deg is not None else 0.0) + math.pi  # along the mean wind
            ug, vg, wg = (fade * s * unit[:, i] for i, s in enumerate((su, sv, sw)))
            c, s_ = math.cos(psi), math.sin(psi)
            table[:, 0] += c * ug - s_ * vg
            table[:, 1] += s_ * ug + c * vg
            table[:, 2] += wg
    return WindTable(table, WIND_DT)
