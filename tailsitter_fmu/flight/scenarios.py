"""Closed-loop flight scenarios through the FMU: definitions, the TOML file format, validation, runner.

A scenario is one of four kinds (``hover``, ``transition``, ``turn``, ``deadstick``) with its
settings, an optional wind gust, vehicle parameter overrides and the initial altitude / heading.
Built-in scenarios are the TOML files in ``tailsitter_fmu/flight/builtin/`` (one per kind); a user's
file has the same layout (docs/control.md)::

    [scenario]
    kind = "transition"        # hover | transition | turn | deadstick
    step = 0.01                # communication step, s
    altitude = 50.0            # initial altitude, m
    heading_deg = 0.0          # initial heading (flight direction), deg from north

    [transition]               # the table named after the kind; every key optional
    cruise_speed = 12.0

    [gust]                     # optional wind gust (1-cosine ramps)
    speed = 5.0

    [parameters]               # optional vehicle parameter overrides
    mass = 0.45

Every problem (unknown table or key, misspelt kind, unknown parameter, NaN, negative duration,
step <= 0, a cruise speed beyond the phi-trim envelope, an unreasonable gust) raises
``ScenarioError`` naming it, from ``load``/``validate``, before any FMU instance exists.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .control import OBSERVED, Controller, ControlDesignError, Reference, TrimTable, build_schedule
from ..linearize import OperatingPoint, initial_parameters
from ..parameters import ParameterError, Params, check, default_parameters, with_overrides
from ..simulation import RECORD_DEFAULT, FMUError, Instance, Unpacked, unpack
from ..variables import INITIAL_STATE_PARAMETERS

SCENARIO_DIR = Path(__file__).resolve().parent / "builtin"
KINDS = ("hover", "transition", "turn", "deadstick")
MAX_DURATION = 3600.0  # s
MAX_STEP = 0.05  # s: the controller is designed for fast sampling
MAX_STEPS = 2_000_000
MAX_GUST = 10.0  # m/s: beyond this a "gust" on a 0.44 kg vehicle is not a request we can honour
MAX_CLIMB_RATE = 5.0  # m/s
MAX_TAILWIND = 2.0  # m/s of air from behind (backward flight): beyond it the controller is not designed to fly
MAX_BANK_DEG = 45.0
PROGRESS_AFTER = 5.0  # s of simulated time: show a progress bar for longer runs


class ScenarioError(ValueError):
    """A scenario that cannot be run as written; the message names the file, key and problem."""


class FlightError(RuntimeError):
    """The simulation failed (an FMI call returned an error, or the state became non-finite)."""


# --- settings ------------------------------------------------------------------------------------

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
                          "deadstick": DeadstickSpec}


@dataclass(frozen=True)
class Scenario:
    common: Common
    spec: Any
    gust: Gust
    overrides: dict[str, float] = field(default_factory=dict)
    source: str = "<scenario>"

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
        return s.cut_time + s.fall_time

    def params(self, extra: Mapping[str, object] | None = None) -> Params:
        """The vehicle parameters: defaults, the file's [parameters], then ``extra``; checked."""
        p = with_overrides(default_parameters(), self.overrides)
        p = with_overrides(p, extra or {})
        check(p)
        return p

    def with_step(self, step: float) -> "Scenario":
        _number(self.source, "step", step)
        return replace(self, common=replace(self.common, step=float(step)))


def turn_time(s: TurnSpec) -> float:
    """Duration of the turn itself: the ramps plus the time at the full rate."""
    return abs(s.heading_change_deg) / s.turn_rate_deg + s.ramp


# --- loading and validation ----------------------------------------------------------------------

def _number(src: str, key: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{src}: {key} = {v!r} is not a number")
    x = float(v)
    if not math.isfinite(x):
        raise ScenarioError(f"{src}: {key} = {x!r} is not a finite number")
    return x


def _suggest(word: str, options: list[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _table(src: str, section: str, data: object, cls: type) -> Any:
    if not isinstance(data, dict):
        raise ScenarioError(f"{src}: [{section}] must be a table")
    names = [f.name for f in fields(cls)]
    kwargs: dict[str, Any] = {}
    for k, v in data.items():
        if k not in names:
            raise ScenarioError(f"{src}: unknown key {k!r} in [{section}]{_suggest(k, names)}; "
                                f"known keys: {', '.join(names)}")
        if k in ("kind", "name", "description"):
            if not isinstance(v, str):
                raise ScenarioError(f"{src}: [{section}] {k} = {v!r} must be a string")
            kwargs[k] = v
        else:
            kwargs[k] = _number(src, f"[{section}] {k}", v)
    return cls(**kwargs)


def from_dict(data: Mapping[str, object], source: str = "<scenario>") -> Scenario:
    """Parse and validate a scenario from its TOML tables (see the module doc)."""
    src = source
    allowed = ["scenario", "gust", "parameters", *KINDS]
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
    spec = _table(src, common.kind, data.get(common.kind, {}), SPECS[common.kind])
    gdata = data.get("gust")
    if gdata is None:
        gust = Gust(speed=5.0) if common.kind == "hover" else Gust()
    else:
        gust = _table(src, "gust", gdata, Gust)
        if "speed" not in gdata and common.kind == "hover":
            gust = replace(gust, speed=5.0)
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
    sc = Scenario(common=common, spec=spec, gust=gust, overrides=overrides, source=src)
    validate_settings(sc)
    return sc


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
        if f.name in ("heading_change_deg", "climb_rate", "back_climb_rate"):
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
    if not 0 <= g.speed <= MAX_GUST:
        raise ScenarioError(f"{src}: [gust] speed = {g.speed:g} m/s is beyond reason (0 to {MAX_GUST:g} m/s)")
    for n in ("start", "hold"):
        _nonneg(src, f"[gust] {n}", getattr(g, n))
    if g.speed > 0:
        for n in ("rise", "fall"):
            _pos(src, f"[gust] {n}", getattr(g, n))
    T = sc.duration
    if not 0 < T <= MAX_DURATION:
        raise ScenarioError(f"{src}: total duration {T:g} s must be within 0 to {MAX_DURATION:g} s")
    if T / c.step > MAX_STEPS:
        raise ScenarioError(f"{src}: {T:g} s at step {c.step:g} s is more than {MAX_STEPS} steps")


def speed_needed(sc: Scenario) -> float:
    """The largest airspeed the scenario asks of the vehicle (for the envelope check and the schedule)."""
    s = sc.spec
    v = {"hover": 0.0, "transition": getattr(s, "cruise_speed", 0.0), "turn": getattr(s, "speed", 0.0),
         "deadstick": getattr(s, "speed", 0.0)}[sc.kind]
    return v + sc.gust.speed


def validate(sc: Scenario, params: Mapping[str, float] | None = None) -> tuple[Params, TrimTable]:
    """Full validation against the vehicle: parameters, and speeds inside the phi-trim envelope.

    Returns the checked parameters and the trim table.  Raises ScenarioError, before any FMU call.
    """
    try:
        p = sc.params(params)
    except ParameterError as e:
        raise ScenarioError(f"{sc.source}: {e}") from None
    try:
        table = TrimTable.build(p)
    except ControlDesignError as e:
        raise ScenarioError(f"{sc.source}: {e}") from None
    s = sc.spec
    for key in ("cruise_speed", "speed"):
        v = getattr(s, key, None)
        if v is None:
            continue
        if v > table.v_max:
            raise ScenarioError(f"{sc.source}: [{sc.kind}] {key} = {v:g} m/s is beyond the phi-trim envelope of this "
                                f"vehicle: the fastest level-flight trim within omega_max and delta_max is "
                                f"{table.v_max:.2f} m/s")
        if not table.feasible(v):
            raise ScenarioError(f"{sc.source}: [{sc.kind}] {key} = {v:g} m/s: the level-flight trim (phi-trim) at "
                                "this speed is outside omega_max / delta_max for this vehicle")
    if sc.kind == "turn":
        bank = math.degrees(math.atan(s.speed * math.radians(s.turn_rate_deg) / p["g"]))
        if bank > MAX_BANK_DEG:
            raise ScenarioError(f"{sc.source}: [turn] turn_rate_deg = {s.turn_rate_deg:g} at {s.speed:g} m/s needs a "
                                f"bank of {bank:.0f} deg (at most {MAX_BANK_DEG:g})")
    pl = plan(sc, table)
    c, sn = np.cos(pl.yaw), np.sin(pl.yaw)
    air = pl.vel - pl.wind
    along = c * air[:, 0] + sn * air[:, 1]
    if along.min() < -MAX_TAILWIND:
        k = int(np.argmin(along))
        raise ScenarioError(f"{sc.source}: at t = {pl.t[k]:.2f} s the air would come from behind at "
                            f"{-along[k]:.2f} m/s (more than {MAX_TAILWIND:g} m/s): this controller flies with the "
                            "belly into the wind only; turn heading_deg (or the gust's from_deg) into the wind")
    if speed_needed(sc) > table.V[-1]:
        raise ScenarioError(f"{sc.source}: speed {speed_needed(sc):.2f} m/s (with the gust) is beyond the "
                            f"phi-trim envelope ({table.V[-1]:.2f} m/s)")
    return p, table


def load(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name in KINDS and not path.exists():
        path = SCENARIO_DIR / f"{text_name}.toml"
    elif not path.suffix and not path.exists():
        raise ScenarioError(f"unknown scenario {text_name!r}{_suggest(text_name, list(KINDS))}: a built-in name "
                            f"({', '.join(KINDS)}) or a path to a .toml file")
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
    return KINDS


# --- references ---------------------------------------------------------------------------------

def _ramp(x: np.ndarray) -> np.ndarray:
    """0 -> 1 smoothly (1-cosine) for x from 0 to 1."""
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(x, 0.0, 1.0)))


@dataclass
class Plan:
    """The reference at every communication point, plus the phase times used by the summary."""

    t: np.ndarray
    pos: np.ndarray  # (n, 3) NED
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    wind: np.ndarray  # (n, 3) NED wind (air w.r.t. ground)
    cut: np.ndarray  # bool: propellers cut (deadstick)
    phases: dict[str, float]
    start: OperatingPoint

    def reference(self, k: int) -> Reference:
        return Reference(self.pos[k], self.vel[k], self.acc[k], float(self.yaw[k]), float(self.yaw_rate[k]))


def gust_profile(g: Gust, t: np.ndarray, heading: float) -> np.ndarray:
    if g.speed <= 0:
        return np.zeros((t.size, 3))
    t1 = g.start + g.rise
    t2 = t1 + g.hold
    s = np.where(t < t1, _ramp((t - g.start) / g.rise), 1.0 - _ramp((t - t2) / g.fall))
    frm = math.radians(g.from_deg) if g.from_deg is not None else heading
    # wind blowing from azimuth `frm`: it moves towards frm + 180 deg
    w = -g.speed * np.stack([np.cos(frm) * s, np.sin(frm) * s, 0.0 * s], axis=1)
    return w


def plan(sc: Scenario, table: TrimTable) -> Plan:
    dt = sc.step
    n = int(math.floor(sc.duration / dt + 1e-9))
    t = np.arange(n + 1) * dt
    psi0 = math.radians(sc.common.heading_deg)
    s = sc.spec
    speed = np.zeros(t.size)  # along the heading
    climb = np.zeros(t.size)  # up
    yaw_rate = np.zeros(t.size)
    cut = np.zeros(t.size, dtype=bool)
    phases: dict[str, float] = {}
    V0 = 0.0
    if sc.kind == "transition":
        t_a = s.hover_before
        t_c = t_a + s.accel_time
        t_d = t_c + s.cruise_time
        t_h = t_d + s.decel_time
        phases = {"accel_start": t_a, "cruise_start": t_c, "decel_start": t_d, "hover_start": t_h}
        up = _ramp((t - t_a) / s.accel_time)
        down = 1.0 - _ramp((t - t_d) / s.decel_time)
        speed = s.cruise_speed * np.where(t < t_d, up, down)
        x = np.clip((t - t_d) / s.decel_time, 0.0, 1.0)
        climb = s.back_climb_rate * np.sin(np.pi * x)
    elif sc.kind == "turn":
        V0 = s.speed
        speed[:] = s.speed
        t0 = s.straight_before
        tt = turn_time(s)
        t1 = t0 + tt
        sign = 1.0 if s.heading_change_deg > 0 else -1.0
        rate = math.radians(s.turn_rate_deg) * sign
        prof = np.where(t < t0 + s.ramp, _ramp((t - t0) / s.ramp), 1.0 - _ramp((t - t1 + s.ramp) / s.ramp))
        prof = np.where((t < t0) | (t > t1), 0.0, prof)
        yaw_rate = rate * prof
        climb = s.climb_rate * prof
        phases = {"turn_start": t0, "turn_end": t1}
    elif sc.kind == "deadstick":
        V0 = s.speed
        speed[:] = s.speed
        cut = t >= s.cut_time - 1e-12
        phases = {"cut": s.cut_time}
    yaw = psi0 + np.concatenate([[0.0], np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * dt)])
    vel = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), -climb], axis=1)
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
    pos[:, 2] -= sc.common.altitude
    acc = np.gradient(vel, dt, axis=0) if t.size > 1 else np.zeros_like(vel)
    wind = gust_profile(sc.gust, t, psi0)
    return Plan(t=t, pos=pos, vel=vel, acc=acc, yaw=yaw, yaw_rate=yaw_rate, wind=wind, cut=cut,
                phases=phases, start=table.at(V0))


# --- running ----------------------------------------------------------------------------------

@dataclass
class ScenarioResult:
    scenario: Scenario
    result: np.ndarray  # structured: time + outputs + inputs
    plan: Plan
    metrics: dict[str, float]
    params: Params

    def summary(self) -> str:
        return summarize(self)


def _resolve_fmu(fmu: str | Path | Unpacked | None) -> tuple[Unpacked, bool]:
    if isinstance(fmu, Unpacked):
        return fmu, False
    from ..fmu import FMUNotFound, default_fmu

    try:
        path = Path(fmu) if fmu is not None else default_fmu()
    except FMUNotFound as e:
        raise FlightError(str(e)) from None
    return unpack(path), True


def run(sc: Scenario, fmu: str | Path | Unpacked | None = None, params: Mapping[str, object] | None = None,
        design_params: Mapping[str, object] | None = None, progress: bool = False,
        on_validated: Callable[[], None] | None = None,
        on_rows: Callable[[np.ndarray], None] | None = None) -> ScenarioResult:
    """Validate, design the controller, fly the scenario through the FMU.

    ``params``: extra overrides for the simulated vehicle (over the file's [parameters]).
    ``design_params``: overrides for the vehicle the controller is designed on (default: the
    simulated one); robustness studies design on the nominal vehicle and fly a perturbed one.
    ``on_validated`` is called once validation passed (before any FMU instance exists).
    ``on_rows`` (live display) is called during the flight with the rows recorded since its last
    call (a slice of the result array, same dtype), every ~0.1 s of simulated time and at the end.
    """
    p_sim, table_sim = validate(sc, params)
    if design_params is None:
        p_des, table = p_sim, table_sim
    else:
        p_des, table = validate(sc, design_params)
    pl = plan(sc, table)
    if on_validated is not None:
        on_validated()
    unpacked, owns = _resolve_fmu(fmu)
    try:
        try:
            schedule = build_schedule(unpacked, p_des, min(speed_needed(sc) + 2.0, float(table.V[-1])), table=table)
        except ControlDesignError as e:
            raise FlightError(f"controller design failed: {e}") from None
        except FMUError as e:
            raise FlightError(f"FMI call failed while linearising the FMU: {e}") from None
        result = _fly(sc, unpacked, p_sim, Controller(schedule, p_des), pl, progress, on_rows)
    finally:
        if owns:
            unpacked.close()
    return ScenarioResult(scenario=sc, result=result, plan=pl, metrics=compute_metrics(sc, result, pl, p_sim),
                          params=p_sim)


def _fly(sc: Scenario, fmu: Unpacked, params: Params, ctl: Controller, pl: Plan, progress: bool,
         on_rows: Callable[[np.ndarray], None] | None = None) -> np.ndarray:
    dt = sc.step
    n = pl.t.size - 1
    init = initial_parameters(pl.start, np.zeros(12))
    init["pos_d0"] = float(pl.pos[0, 2])
    init["pos_n0"], init["pos_e0"] = float(pl.pos[0, 0]), float(pl.pos[0, 1])
    init["yaw0"] = float(pl.yaw[0])
    sim_params = {k: v for k, v in params.items() if k not in INITIAL_STATE_PARAMETERS}
    sim_params.update(init)
    record = list(RECORD_DEFAULT)
    out = np.zeros(n + 1, dtype=[("time", float)] + [(r, float) for r in record])
    inputs = ["omega1", "omega2", "delta1", "delta2", "wind_n", "wind_e", "wind_d"]
    bar = None
    t = 0.0
    rows_every, rows_sent = max(1, round(0.1 / dt)), 0  # live display: ~0.1 s of flight per call
    try:
        inst = Instance(fmu, params=sim_params, name=f"scenario-{sc.kind}")
    except FMUError as e:
        raise FlightError(f"FMI call failed while instantiating the FMU: {e}") from None
    try:
        vr_in = [fmu.vr[x] for x in inputs]
        if progress and sc.duration > PROGRESS_AFTER:
            try:
                from tqdm import tqdm

                bar = tqdm(total=n, unit="step", desc=sc.kind, leave=False)
            except ImportError:
                bar = None
        for k in range(n + 1):
            t = float(pl.t[k])
            y = inst.get(OBSERVED)
            if not np.all(np.isfinite(y)):
                raise FlightError(f"the state became non-finite at t = {t:.3f} s")
            if pl.cut[k]:
                u = np.zeros(4)
            else:
                u = ctl(y, pl.reference(k), dt)
            inst._call(inst.slave.setReal, vr_in, [*u.tolist(), *pl.wind[k].tolist()])
            out[k] = (t, *inst.get(record))
            if k < n:
                inst.time = t
                inst.step(dt)
            if bar is not None:
                bar.update(1)
            if on_rows is not None and (k + 1 - rows_sent >= rows_every or k == n):
                on_rows(out[rows_sent:k + 1])
                rows_sent = k + 1
    except FMUError as e:
        raise FlightError(f"FMI call failed at t = {t:.3f} s: {e}") from None
    finally:
        if bar is not None:
            bar.close()
        inst.close()
    return out


# --- figures ----------------------------------------------------------------------------------

def longest_run(mask: np.ndarray, dt: float) -> float:
    """Longest continuous stretch (s) where ``mask`` holds."""
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best * dt


def saturation_time(r: np.ndarray, params: Mapping[str, float], dt: float, active: np.ndarray) -> float:
    wmax, dmax = params["omega_max"], params["delta_max"]
    tol = 1e-9
    at = ((np.abs(r["omega1"]) >= wmax - tol) | (np.abs(r["omega2"]) >= wmax - tol)
          | (np.abs(r["omega1"]) <= tol) | (np.abs(r["omega2"]) <= tol)
          | (np.abs(r["delta1"]) >= dmax - tol) | (np.abs(r["delta2"]) >= dmax - tol))
    return longest_run(at & active, dt)


def terminal_speed(params: Mapping[str, float]) -> float:
    """Lemma III.1: the nose-down terminal speed sqrt(2 m g / (rho S Cd0)) (ker Phi_mv = b1)."""
    return math.sqrt(2 * params["mass"] * params["g"] / (params["rho"] * params["wing_area"] * params["Cd0"]))


def compute_metrics(sc: Scenario, r: np.ndarray, pl: Plan, params: Mapping[str, float]) -> dict[str, float]:
    t = r["time"]
    dt = sc.step
    pos = np.stack([r["pos_n"], r["pos_e"], r["pos_d"]], axis=1)
    err = np.linalg.norm(pos - pl.pos, axis=1)
    ctl = ~pl.cut  # the reference means nothing once the propellers are cut
    m: dict[str, float] = {"duration": float(t[-1]), "max_position_error": float(err[ctl].max()),
                           "final_position_error": float(err[ctl][-1])}
    m["longest_saturation"] = saturation_time(r, params, dt, ~pl.cut)
    V = r["airspeed"]
    if sc.kind == "hover":
        m["peak_position_error"] = float(err.max())
        m["max_altitude_error"] = float(np.abs(pos[:, 2] - pl.pos[:, 2]).max())
        m["min_pitch_deg"] = float(np.degrees(r["pitch"].min()))
    elif sc.kind == "transition":
        s, ph = sc.spec, pl.phases
        Vc = s.cruise_speed
        cru = (t >= ph["cruise_start"]) & (t < ph["decel_start"])
        ok = np.abs(V - Vc) < 0.5
        # transition time: from the start of the acceleration until the speed stays within 0.5 m/s
        bad = np.flatnonzero(cru & ~ok)
        t_reach = float(t[bad[-1]] + dt) if bad.size else float(t[np.flatnonzero(cru)[0]])
        acc_seg = (t >= ph["accel_start"]) & (t < ph["cruise_start"])
        bad_a = np.flatnonzero(acc_seg & ~ok)
        if not bad.size:
            t_reach = float(t[bad_a[-1]] + dt) if bad_a.size else ph["accel_start"]
        m["transition_time"] = t_reach - ph["accel_start"]
        m["cruise_speed_error"] = float(np.abs(V[cru] - Vc).max())
        m["cruise_altitude_error"] = float(np.abs(pos[cru, 2] - pl.pos[cru, 2]).max())
        m["cruise_pitch_deg"] = float(np.degrees(np.mean(r["pitch"][cru])))
        hov = t >= ph["hover_start"]
        hovering = (V < 0.3) & (np.degrees(r["pitch"]) > 85.0)
        bad_h = np.flatnonzero(~hovering & (t >= ph["decel_start"]))
        m["back_transition_time"] = float((t[bad_h[-1]] + dt) - ph["decel_start"]) if bad_h.size else 0.0
        m["back_climb"] = float(-(pl.pos[-1, 2] - pl.pos[0, 2]))
        m["final_speed"] = float(np.linalg.norm([r["vel_n"][-1], r["vel_e"][-1], r["vel_d"][-1]]))
        m["final_pitch_deg"] = float(np.degrees(r["pitch"][-1]))
        m["hover_max_position_error"] = float(err[hov].max())
    elif sc.kind == "turn":
        s, ph = sc.spec, pl.phases
        yaw = np.unwrap(r["yaw"])
        m["heading_change_deg"] = float(np.degrees(yaw[-1] - yaw[0]))
        m["heading_change_requested_deg"] = float(s.heading_change_deg)
        m["altitude_gained"] = float(-(pos[-1, 2] - pos[0, 2]))
        m["altitude_requested"] = float(-(pl.pos[-1, 2] - pl.pos[0, 2]))
        turning = (t >= ph["turn_start"]) & (t <= ph["turn_end"])
        m["max_sideslip_deg"] = float(np.degrees(np.abs(r["beta"][turning]).max()))
        m["max_bank_deg"] = float(np.degrees(np.abs(r["roll"][turning]).max()))
        m["max_speed_error"] = float(np.abs(V - s.speed).max())
    elif sc.kind == "deadstick":
        vt = terminal_speed(params)
        m["terminal_speed_expected"] = vt
        m["terminal_speed"] = float(V[-1])
        m["terminal_speed_error_pct"] = float(100.0 * (V[-1] - vt) / vt)
        m["final_pitch_deg"] = float(np.degrees(r["pitch"][-1]))
        m["final_vel_d"] = float(r["vel_d"][-1])
        m["altitude_lost"] = float(pos[-1, 2] - pos[0, 2])
    return m


def summarize(res: ScenarioResult) -> str:
    sc, m = res.scenario, res.metrics
    head = f"scenario {sc.common.name or sc.kind} ({sc.kind}, {m['duration']:.1f} s at step {sc.step:g} s)"
    lines = [head]
    if sc.kind == "hover":
        lines.append(f"gust {sc.gust.speed:g} m/s: peak position error {m['peak_position_error']:.3f} m, "
                     f"final {m['final_position_error']:.4f} m, max altitude error {m['max_altitude_error']:.3f} m, "
                     f"lowest pitch {m['min_pitch_deg']:.1f} deg")
    elif sc.kind == "transition":
        lines.append(f"transition to {sc.spec.cruise_speed:g} m/s in {m['transition_time']:.2f} s; cruise: speed error "
                     f"<= {m['cruise_speed_error']:.3f} m/s, altitude error <= {m['cruise_altitude_error']:.3f} m, "
                     f"pitch {m['cruise_pitch_deg']:.1f} deg")
        lines.append(f"back-transition (climbing {m['back_climb']:.1f} m) to hover in {m['back_transition_time']:.2f} s; "
                     f"final position error {m['final_position_error']:.3f} m, speed {m['final_speed']:.3f} m/s, "
                     f"pitch {m['final_pitch_deg']:.1f} deg")
    elif sc.kind == "turn":
        lines.append(f"heading change {m['heading_change_deg']:.1f} deg (asked {m['heading_change_requested_deg']:g}), "
                     f"altitude gained {m['altitude_gained']:.2f} m (asked {m['altitude_requested']:.2f}), "
                     f"max sideslip {m['max_sideslip_deg']:.2f} deg, max roll {m['max_bank_deg']:.1f} deg, "
                     f"max speed error {m['max_speed_error']:.2f} m/s")
    elif sc.kind == "deadstick":
        lines.append(f"terminal speed {m['terminal_speed']:.3f} m/s (Lemma III.1: {m['terminal_speed_expected']:.3f} m/s, "
                     f"{m['terminal_speed_error_pct']:+.3f} %), pitch {m['final_pitch_deg']:.2f} deg, "
                     f"altitude lost {m['altitude_lost']:.0f} m")
    lines.append(f"max position error vs reference {m['max_position_error']:.3f} m; longest actuator saturation "
                 f"{m['longest_saturation']:.2f} s" + (" (before the cut)" if sc.kind == "deadstick" else ""))
    return "\n".join(lines)


__all__ = ["Scenario", "ScenarioError", "FlightError", "ScenarioResult", "Plan", "KINDS", "load", "from_dict",
           "validate", "run", "plan", "summarize", "compute_metrics", "terminal_speed", "SCENARIO_DIR"]
