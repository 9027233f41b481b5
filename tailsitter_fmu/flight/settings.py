"""What a scenario is: its settings (one frozen dataclass per table of the scenario file), the
limits the settings are checked against, and the errors of the scenario layer.

The file format and its checks are in ``scenario_file``; the references the settings produce in
``plan``; the vehicle-dependent checks in ``validation``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..parameters import Params, check, default_parameters, with_overrides
from .heading import HeadingLaw
from .mission_timeline import MissionSpec, mission_times, standing_state
from .turbulence import KNOT, Dryden, intensity

SCENARIO_DIR = Path(__file__).resolve().parent / "builtin"
KINDS = ("hover", "transition", "turn", "deadstick", "mission")
MAX_DURATION = 3600.0  # s
MAX_STEP = 0.05  # s: the controller is designed for fast sampling
MAX_STEPS = 2_000_000
MAX_GUST = 10.0  # m/s: beyond this a "gust" on a 0.44 kg vehicle is not a request we can honour
MAX_CLIMB_RATE = 5.0  # m/s
MAX_TAILWIND = 2.0  # m/s of air from behind (backward flight): beyond it the controller is not designed to fly
MAX_BANK_DEG = 45.0
MAX_WIND_20FT = 45.0 * KNOT  # m/s: the handbook's severe intensity; beyond it the Dryden model has no data
MAX_TURBULENCE_SCALE = 3.0
PROGRESS_AFTER = 5.0  # s of simulated time: show a progress bar for longer runs


class ScenarioError(ValueError):
    """A scenario that cannot be run as written; the message names the file, key and problem."""


class FlightError(RuntimeError):
    """The simulation failed (an FMI call returned an error, or the state became non-finite)."""


@dataclass(frozen=True)
class Common:
    kind: str = "hover"
    name: str = ""
    description: str = ""
    step: float = 0.01  # s
    altitude: float = 50.0  # m (initial, above the NED origin)
    heading_deg: float = 0.0  # deg, flight direction, from north towards east


@dataclass(frozen=True)
class Gust:
    speed: float = 0.0  # m/s
    from_deg: float | None = None  # direction the wind blows from, deg from north (default: ahead)
    start: float = 2.0  # s
    rise: float = 1.0  # s (1-cosine ramp)
    hold: float = 8.0  # s
    fall: float = 1.0  # s


@dataclass(frozen=True)
class Wind:
    """A steady wind: 1-cosine onset over ``rise`` s from t = 0 (0: blowing from the start), then constant."""

    speed: float = 0.0  # m/s
    from_deg: float | None = None  # direction the wind blows from, deg from north (default: ahead)
    rise: float = 8.0  # s


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence added to the wind inputs (docs/turbulence.md).

    ``intensity``: "light", "moderate", "severe" (which set ``wind_20ft`` and ``exceedance``), "none"
    (off), or "" (the numbers alone); ``wind_20ft`` (m/s): the low-altitude intensity W20
    (sigma_w = 0.1 W20); ``exceedance``: the medium/high-altitude curve of MIL-F-8785C Fig. 7 (a
    probability; 0: none); ``scale``: a factor on every sigma; ``seed``: integer >= 0; ``rise`` (s):
    the turbulence fades in (1-cosine) over the first ``rise`` seconds, since every scenario starts
    trimmed in calm air (0: at full strength from t = 0, a step)."""

    intensity: str = ""
    wind_20ft: float = 0.0
    exceedance: float = 0.0
    scale: float = 1.0
    seed: float = 0.0
    rise: float = 8.0  # s: 1-cosine fade-in from t = 0 (the flight starts trimmed in calm air); 0: none

    @staticmethod
    def of(intensity_name: str, **numbers: float) -> "Turbulence":
        """The table's values: the named intensity's numbers, overridden by those given."""
        base = {}
        if intensity_name not in ("", "none"):
            i = intensity(intensity_name)
            base = {"wind_20ft": i.wind_20ft, "exceedance": i.exceedance}
        return Turbulence(intensity=intensity_name, **{**base, **numbers})

    def dryden(self) -> Dryden:
        if self.intensity == "none":
            return Dryden()
        return Dryden(self.wind_20ft, self.exceedance, self.scale)

    @property
    def on(self) -> bool:
        return not self.dryden().is_calm


@dataclass(frozen=True)
class HoverSpec:
    duration: float = 20.0  # s


@dataclass(frozen=True)
class TransitionSpec:
    cruise_speed: float = 12.0  # m/s
    hover_before: float = 3.0  # s
    accel_time: float = 8.0  # s (1-cosine speed ramp)
    cruise_time: float = 10.0  # s
    decel_time: float = 6.0  # s
    back_climb_rate: float = 3.0  # m/s, peak climb rate of the climbing back-transition
    hover_after: float = 8.0  # s


@dataclass(frozen=True)
class TurnSpec:
    speed: float = 12.0  # m/s
    heading_change_deg: float = 180.0  # deg (> 0: right turn, < 0: left)
    turn_rate_deg: float = 15.0  # deg/s
    climb_rate: float = 1.0  # m/s during the turn
    straight_before: float = 3.0  # s
    straight_after: float = 5.0  # s
    ramp: float = 1.5  # s, 1-cosine ramp of the turn and climb rates


@dataclass(frozen=True)
class DeadstickSpec:
    speed: float = 12.0  # m/s, initial level flight
    cut_time: float = 2.0  # s of controlled flight before the propellers stop
    fall_time: float = 40.0  # s after the cut


SPECS: dict[str, type] = {"hover": HoverSpec, "transition": TransitionSpec, "turn": TurnSpec,
                          "deadstick": DeadstickSpec, "mission": MissionSpec}


def turn_time(s: TurnSpec) -> float:
    """Duration of the turn itself: the ramps plus the time at the full rate."""
    return abs(s.heading_change_deg) / s.turn_rate_deg + s.ramp


def number(src: str, key: str, v: object) -> float:
    """``v`` as a finite float, else ScenarioError naming ``src`` and ``key``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{src}: {key} = {v!r} is not a number")
    x = float(v)
    if not math.isfinite(x):
        raise ScenarioError(f"{src}: {key} = {x!r} is not a finite number")
    return x


@dataclass(frozen=True)
class Scenario:
    common: Common
    spec: Any
    gust: Gust
    overrides: dict[str, float] = field(default_factory=dict)
    source: str = "<scenario>"
    wind: Wind = Wind()
    turbulence: Turbulence = Turbulence()
    controller: HeadingLaw = HeadingLaw()
    tables: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)  # as read (with_settings)

    @property
    def kind(self) -> str:
        return self.common.kind

    @property
    def step(self) -> float:
        return self.common.step

    @property
    def duration(self) -> float:
        s = self.spec
        if self.kind == "hover":
            return s.duration
        if self.kind == "transition":
            return s.hover_before + s.accel_time + s.cruise_time + s.decel_time + s.hover_after
        if self.kind == "turn":
            return s.straight_before + turn_time(s) + s.straight_after
        if self.kind == "mission":
            return mission_times(s, 0.0)["end"]
        return s.cut_time + s.fall_time

    def params(self, extra: Mapping[str, object] | None = None) -> Params:
        """The vehicle parameters: defaults, the file's [parameters], then ``extra``; checked."""
        p = with_overrides(default_parameters(), self.overrides)
        p = with_overrides(p, extra or {})
        if self.kind == "mission":  # it starts standing on the ground: the initial state the FMU will get
            p.update(standing_state(self.common.heading_deg, p))
        check(p)
        return p

    def with_step(self, step: float) -> "Scenario":
        number(self.source, "step", step)
        tables = {**self.tables, "scenario": {**self.tables.get("scenario", {}), "step": float(step)}}
        return replace(self, common=replace(self.common, step=float(step)), tables=tables)
