"""The scenario file: TOML tables -> ``Scenario`` (settings.py), with every check that needs no
vehicle model (unknown tables and keys with the closest match, types, signs, ranges, step, total
duration).  Every problem is a ``ScenarioError`` naming the file, the key and the value.

Format (docs/control.md)::

    [scenario]
    kind = "transition"        # hover | transition | turn | deadstick
    step = 0.01                # communication step, s
    altitude = 50.0            # initial altitude, m
    heading_deg = 0.0          # initial heading (flight direction), deg from north

    [transition]               # the table named after the kind; every key optional
    cruise_speed = 12.0

    [gust]                     # optional wind gust (1-cosine ramps)
    speed = 5.0

    [wind]                     # optional steady wind (1-cosine onset from t = 0)
    speed = 5.0

    [turbulence]               # optional Dryden turbulence (docs/turbulence.md)
    intensity = "moderate"

    [controller]               # the heading law (weathervane), docs/control.md
    weathervane = true

    [parameters]               # optional vehicle parameter overrides
    mass = 0.45
"""

from __future__ import annotations

import copy
import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import MISSING, fields, replace
from pathlib import Path
from typing import Any

from ..parameters import ParameterError, with_overrides
from ..variables import INITIAL_STATE_PARAMETERS
from .heading import HeadingLaw, HeadingLawError
from .mission_timeline import mission_times
from .settings import (KINDS, MAX_CLIMB_RATE, MAX_DURATION, MAX_GUST, MAX_STEP, MAX_STEPS, MAX_TURBULENCE_SCALE,
                       MAX_WIND_20FT, SCENARIO_DIR, SPECS, Common, Gust, Scenario, ScenarioError, Turbulence, Wind,
                       number)
from .turbulence import INTENSITIES, TurbulenceError

TABLES = ("scenario", "gust", "wind", "turbulence", "controller", "parameters", *KINDS)
INTENSITY_NAMES = (*INTENSITIES, "none")


def _suggest(word: str, options: list[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _kind_of(f) -> type:
    """The type a key of a settings dataclass takes in the file: str, bool or a number."""
    default = f.default if f.default is not MISSING else None
    return type(default) if isinstance(default, (str, bool)) else float


def _table(src: str, section: str, data: object, cls: type) -> Any:
    if not isinstance(data, dict):
        raise ScenarioError(f"{src}: [{section}] must be a table")
    known = {f.name: f for f in fields(cls)}
    names = list(known)
    kwargs: dict[str, Any] = {}
    for k, v in data.items():
        if k not in known:
            raise ScenarioError(f"{src}: unknown key {k!r} in [{section}]{_suggest(k, names)}; "
                                f"known keys: {', '.join(names)}")
        want = _kind_of(known[k])
        if want is str:
            if not isinstance(v, str):
                raise ScenarioError(f"{src}: [{section}] {k} = {v!r} must be a string")
            kwargs[k] = v
        elif want is bool:
            if not isinstance(v, bool):
                raise ScenarioError(f"{src}: [{section}] {k} = {v!r} must be true or false")
            kwargs[k] = v
        else:
            kwargs[k] = number(src, f"[{section}] {k}", v)
    return cls(**kwargs)


def _turbulence(src: str, data: object) -> Turbulence:
    t = _table(src, "turbulence", data, Turbulence)
    assert isinstance(data, dict)
    name = t.intensity
    if name not in ("", *INTENSITY_NAMES):
        raise ScenarioError(f"{src}: [turbulence] intensity = {name!r}: unknown turbulence intensity"
                            f"{_suggest(name, list(INTENSITY_NAMES))}; intensities: {', '.join(INTENSITY_NAMES)}")
    numbers = {k: v for k, v in data.items() if k != "intensity"}
    if name == "none" and any(k in numbers for k in ("wind_20ft", "exceedance", "scale", "rise")):
        raise ScenarioError(f"{src}: [turbulence] intensity = 'none' turns the turbulence off: wind_20ft, exceedance "
                            "scale and rise do not apply")
    if name == "" and not numbers.get("wind_20ft") and not numbers.get("exceedance"):
        raise ScenarioError(f"{src}: [turbulence] has no intensity: give intensity = one of "
                            f"{', '.join(INTENSITY_NAMES)}, or wind_20ft (m/s; and exceedance above 1000 ft)")
    return Turbulence.of(name, **{k: float(v) for k, v in numbers.items()})


def from_dict(data: Mapping[str, object], source: str = "<scenario>") -> Scenario:
    """Parse and validate a scenario from its TOML tables (see the module doc)."""
    src = source
    allowed = list(TABLES)
    for k in data:
        if k not in allowed:
            raise ScenarioError(f"{src}: unknown table [{k}]{_suggest(k, allowed)}; known tables: "
                                + ", ".join(f"[{a}]" for a in allowed))
    if "scenario" not in data:
        raise ScenarioError(f"{src}: missing table [scenario] (with at least kind = one of {', '.join(KINDS)})")
    common = _table(src, "scenario", data["scenario"], Common)
    if "kind" not in data["scenario"]:  # type: ignore[operator]
        raise ScenarioError(f"{src}: [scenario] has no kind (one of {', '.join(KINDS)})")
    if common.kind not in KINDS:
        raise ScenarioError(f"{src}: unknown scenario kind {common.kind!r}{_suggest(common.kind, list(KINDS))}; "
                            f"kinds: {', '.join(KINDS)}")
    for other in KINDS:
        if other != common.kind and other in data:
            raise ScenarioError(f"{src}: table [{other}] does not apply to kind = {common.kind!r} "
                                f"(use [{common.kind}])")
    if common.kind == "mission" and "altitude" in data["scenario"]:  # type: ignore[operator]
        raise ScenarioError(f"{src}: [scenario] altitude does not apply to a mission, which starts on the ground: "
                            "its heights are [mission] takeoff_height, cruise_height and approach_height")
    spec = _table(src, common.kind, data.get(common.kind, {}), SPECS[common.kind])
    gdata = data.get("gust")
    if gdata is None:
        gust = Gust(speed=5.0) if common.kind == "hover" else Gust()
    else:
        gust = _table(src, "gust", gdata, Gust)
        if "speed" not in gdata and common.kind == "hover":
            gust = replace(gust, speed=5.0)
    wind = _table(src, "wind", data.get("wind", {}), Wind)
    turbulence = _turbulence(src, data["turbulence"]) if "turbulence" in data else Turbulence()
    controller = _table(src, "controller", data.get("controller", {}), HeadingLaw)
    pdata = data.get("parameters", {})
    if not isinstance(pdata, dict):
        raise ScenarioError(f"{src}: [parameters] must be a table of name = value")
    for k in pdata:
        if k in INITIAL_STATE_PARAMETERS:
            raise ScenarioError(f"{src}: [parameters] {k} is set by the scenario (the initial state is the trim "
                                "of the first segment); use [scenario] altitude / heading_deg")
    try:
        overrides = dict(with_overrides({}, pdata))
    except ParameterError as e:
        raise ScenarioError(f"{src}: [parameters]: {e}") from None
    sc = Scenario(common=common, spec=spec, gust=gust, overrides=overrides, source=src, wind=wind,
                  turbulence=turbulence, controller=controller, tables=copy.deepcopy(dict(data)))
    validate_settings(sc)
    return sc


def with_settings(sc: Scenario, settings: Mapping[str, object]) -> Scenario:
    """``sc`` with keys of its tables replaced, written ``"table.key"`` (``"gust.speed"``,
    ``"turbulence.seed"``, ``"transition.cruise_speed"``): the file's tables with these values, read
    again, so every check of the file applies (ScenarioError naming the key)."""
    tables = copy.deepcopy(sc.tables) if sc.tables else tables_of(sc)
    for name, value in settings.items():
        table, dot, key = name.partition(".")
        if not dot or not key:
            raise ScenarioError(f"{sc.source}: setting {name!r} must be written table.key (e.g. gust.speed)")
        if table == "parameters":
            raise ScenarioError(f"{sc.source}: setting {name!r}: vehicle parameters are not scenario settings")
        sub = tables.setdefault(table, {})
        if not isinstance(sub, dict):
            raise ScenarioError(f"{sc.source}: [{table}] must be a table")
        sub[key] = value
    return from_dict(tables, source=sc.source)


def tables_of(sc: Scenario) -> dict[str, Any]:
    """The TOML tables of a scenario built from its dataclasses (for one not read from tables)."""
    def keys(obj: Any) -> dict[str, Any]:
        return {f.name: getattr(obj, f.name) for f in fields(obj) if getattr(obj, f.name) is not None}

    out: dict[str, Any] = {"scenario": keys(sc.common), sc.kind: keys(sc.spec), "gust": keys(sc.gust),
                           "wind": keys(sc.wind), "controller": keys(sc.controller),
                           "parameters": dict(sc.overrides)}
    if sc.turbulence.intensity or sc.turbulence.on:
        out["turbulence"] = keys(sc.turbulence)
    return out


def _nonneg(src: str, key: str, v: float) -> None:
    if v < 0:
        raise ScenarioError(f"{src}: {key} = {v:g} must be >= 0")


def _pos(src: str, key: str, v: float) -> None:
    if not v > 0:
        raise ScenarioError(f"{src}: {key} = {v:g} must be > 0")


def validate_settings(sc: Scenario) -> None:
    """Checks that need no vehicle model: signs, ranges, step, total duration."""
    src, c, s, g = sc.source, sc.common, sc.spec, sc.gust
    _pos(src, "[scenario] step", c.step)
    if c.step > MAX_STEP:
        raise ScenarioError(f"{src}: [scenario] step = {c.step:g} s is too coarse for the controller (at most {MAX_STEP:g} s)")
    k = c.kind
    for f in fields(s):
        v = getattr(s, f.name)
        if f.name in ("heading_change_deg", "climb_rate", "back_climb_rate", "vane_offset_deg", "into_wind"):
            continue
        _nonneg(src, f"[{k}] {f.name}", v)
    if k == "hover":
        _pos(src, "[hover] duration", s.duration)
    elif k == "transition":
        for n in ("cruise_speed", "accel_time", "decel_time"):
            _pos(src, f"[transition] {n}", getattr(s, n))
        if not 0 <= s.back_climb_rate <= MAX_CLIMB_RATE:
            raise ScenarioError(f"{src}: [transition] back_climb_rate = {s.back_climb_rate:g} m/s must be within "
                                f"0 to {MAX_CLIMB_RATE:g} m/s")
    elif k == "turn":
        for n in ("speed", "turn_rate_deg", "ramp"):
            _pos(src, f"[turn] {n}", getattr(s, n))
        if not 0 < abs(s.heading_change_deg) <= 720:
            raise ScenarioError(f"{src}: [turn] heading_change_deg = {s.heading_change_deg:g} must be non-zero and "
                                "at most 720 deg in magnitude")
        if abs(s.climb_rate) > MAX_CLIMB_RATE:
            raise ScenarioError(f"{src}: [turn] climb_rate = {s.climb_rate:g} m/s exceeds {MAX_CLIMB_RATE:g} m/s")
        if s.ramp > abs(s.heading_change_deg) / s.turn_rate_deg:
            raise ScenarioError(f"{src}: [turn] ramp = {s.ramp:g} s is longer than the turn at full rate "
                                f"({abs(s.heading_change_deg) / s.turn_rate_deg:g} s)")
    elif k == "deadstick":
        _pos(src, "[deadstick] fall_time", s.fall_time)
    elif k == "mission":
        _check_mission(src, s)
    if not 0 <= g.speed <= MAX_GUST:
        raise ScenarioError(f"{src}: [gust] speed = {g.speed:g} m/s is beyond reason (0 to {MAX_GUST:g} m/s)")
    for n in ("start", "hold"):
        _nonneg(src, f"[gust] {n}", getattr(g, n))
    if g.speed > 0:
        for n in ("rise", "fall"):
            _pos(src, f"[gust] {n}", getattr(g, n))
    w = sc.wind
    if not 0 <= w.speed <= MAX_GUST:
        raise ScenarioError(f"{src}: [wind] speed = {w.speed:g} m/s is beyond reason (0 to {MAX_GUST:g} m/s)")
    _nonneg(src, "[wind] rise", w.rise)
    if g.speed + w.speed > MAX_GUST:
        raise ScenarioError(f"{src}: [gust] speed + [wind] speed = {g.speed + w.speed:g} m/s is beyond reason "
                            f"(at most {MAX_GUST:g} m/s together)")
    _check_turbulence(src, sc.turbulence)
    try:
        sc.controller.check()
    except HeadingLawError as e:
        raise ScenarioError(f"{src}: [controller] {e}") from None
    T = sc.duration
    if not 0 < T <= MAX_DURATION:
        raise ScenarioError(f"{src}: total duration {T:g} s must be within 0 to {MAX_DURATION:g} s")
    if T / c.step > MAX_STEPS:
        raise ScenarioError(f"{src}: {T:g} s at step {c.step:g} s is more than {MAX_STEPS} steps")


def _check_mission(src: str, s: Any) -> None:
    for n in ("takeoff_rate", "takeoff_height", "climb_rate", "cruise_height", "cruise_speed", "accel_time",
              "turn_rate_deg", "turn_ramp", "decel_time", "descent_rate", "approach_height", "landing_rate"):
        _pos(src, f"[mission] {n}", getattr(s, n))
    for n in ("takeoff_rate", "climb_rate", "descent_rate", "landing_rate", "back_climb_rate"):
        v = getattr(s, n)
        if not 0 <= v <= MAX_CLIMB_RATE:
            raise ScenarioError(f"{src}: [mission] {n} = {v:g} m/s must be within 0 to {MAX_CLIMB_RATE:g} m/s")
    if s.turn_ramp > 180.0 / s.turn_rate_deg:
        raise ScenarioError(f"{src}: [mission] turn_ramp = {s.turn_ramp:g} s is longer than a 180 deg turn at full "
                            f"rate ({180.0 / s.turn_rate_deg:g} s)")
    if not 0.0 < s.back_climb_end <= 1.0:
        raise ScenarioError(f"{src}: [mission] back_climb_end = {s.back_climb_end:g} must be within (0, 1]")
    if not -180.0 <= s.vane_offset_deg <= 180.0:
        raise ScenarioError(f"{src}: [mission] vane_offset_deg = {s.vane_offset_deg:g} must be within -180 to 180 deg")
    try:
        mission_times(s)
    except ValueError as e:
        raise ScenarioError(f"{src}: [mission] {e}") from None


def _check_turbulence(src: str, t: Turbulence) -> None:
    try:
        t.dryden().check()
    except TurbulenceError as e:
        raise ScenarioError(f"{src}: [turbulence] {e}") from None
    if not (t.seed >= 0 and t.seed == math.floor(t.seed) and t.seed < 2**63):
        raise ScenarioError(f"{src}: [turbulence] seed = {t.seed:g} must be an integer >= 0")
    if t.rise < 0:
        raise ScenarioError(f"{src}: [turbulence] rise = {t.rise:g} must be >= 0")
    if t.scale > MAX_TURBULENCE_SCALE:
        raise ScenarioError(f"{src}: [turbulence] scale = {t.scale:g} is beyond reason (at most "
                            f"{MAX_TURBULENCE_SCALE:g})")
    if t.wind_20ft * t.scale > MAX_WIND_20FT * (1 + 1e-12):
        raise ScenarioError(f"{src}: [turbulence] wind_20ft x scale = {t.wind_20ft * t.scale:.2f} m/s is beyond the "
                            f"handbook's severe intensity ({MAX_WIND_20FT:.2f} m/s = 45 kt)")


def load(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    names = builtin_names()
    if text_name in names and not path.exists():
        path = SCENARIO_DIR / f"{text_name}.toml"
    elif not path.suffix and not path.exists():
        raise ScenarioError(f"unknown scenario {text_name!r}{_suggest(text_name, list(names))}: a built-in name "
                            f"({', '.join(names)}) or a path to a .toml file")
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise ScenarioError(f"cannot read scenario file {str(path)!r}: {e.strerror}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ScenarioError(f"scenario file {str(path)!r} is not valid TOML: {e}") from None
    return from_dict(data, source=str(path))


def builtin_names() -> tuple[str, ...]:
    """The built-in scenarios: the TOML files of flight/builtin/ (one per kind, in the order of KINDS;
    any other file after them, by name)."""
    stems = [p.stem for p in SCENARIO_DIR.glob("*.toml")]
    return tuple(sorted(stems, key=lambda s: (KINDS.index(s) if s in KINDS else len(KINDS), s)))


ENVIRONMENT_TABLES = ("wind", "turbulence", "parameters")


def environment_from_dict(data: Mapping[str, object], source: str = "<settings>", extra: Mapping[str, type] = {}
                          ) -> tuple[Wind, Turbulence, dict[str, float], dict[str, Any]]:
    """The [wind], [turbulence] and [parameters] tables of a settings file that is not a scenario (the
    ArduPilot SITL bridge's, docs/sitl.md), with the scenario file's checks of each, and the tables of
    ``extra`` (name -> settings dataclass, checked for unknown keys and types; defaults when absent).
    Initial-state parameters are refused: the caller sets them."""
    src = source
    allowed = [*ENVIRONMENT_TABLES, *extra]
    for k in data:
        if k not in allowed:
            raise ScenarioError(f"{src}: unknown table [{k}]{_suggest(k, allowed)}; known tables: "
                                + ", ".join(f"[{a}]" for a in allowed))
    wind = _table(src, "wind", data.get("wind", {}), Wind)
    if not 0 <= wind.speed <= MAX_GUST:
        raise ScenarioError(f"{src}: [wind] speed = {wind.speed:g} m/s is beyond reason (0 to {MAX_GUST:g} m/s)")
    _nonneg(src, "[wind] rise", wind.rise)
    turbulence = _turbulence(src, data["turbulence"]) if "turbulence" in data else Turbulence()
    _check_turbulence(src, turbulence)
    pdata = data.get("parameters", {})
    if not isinstance(pdata, dict):
        raise ScenarioError(f"{src}: [parameters] must be a table of name = value")
    for k in pdata:
        if k in INITIAL_STATE_PARAMETERS:
            raise ScenarioError(f"{src}: [parameters] {k} is an initial state, which the caller sets")
    try:
        overrides = dict(with_overrides({}, pdata))
    except ParameterError as e:
        raise ScenarioError(f"{src}: [parameters]: {e}") from None
    tables = {name: _table(src, name, data.get(name, {}), cls) for name, cls in extra.items()}
    return wind, turbulence, overrides, tables
