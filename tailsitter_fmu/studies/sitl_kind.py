"""kind = "sitl": each run is one whole autopilot flight of a mission (docs/sweeps.md, "The sitl kind"), by
ArduPlane (``[sitl] autopilot = "ardupilot"``, the default) or PX4 (``autopilot = "px4"``).

What varies, per flight: the steady wind and the turbulence (the SITL bridge's settings tables, named
``"wind.speed"``, ``"wind.from_deg"``, ``"turbulence.seed"``, ``"turbulence.wind_20ft"``, ...), the vehicle's FMU
parameters (the study's [parameters] and [vary], as in every kind), and any autopilot parameter
(``"ap.NAME"``, written with the fixed ones of [sitl.ap] into an extra parameter file given to the autopilot
after the base ones: ArduPilot's .parm, or PX4's NAME VALUE file, each name checked against the PX4 build's
parameter metadata before anything flies).  ``replicate`` changes nothing but the run's id: the same draw flown
again (a SITL flight is not reproducible to the bit, docs/sitl.md).

Each flight claims a SITL instance machine-wide (sitl/instances.py) and a core (sitl/affinity.py, through the
flight's default ``cpu = "auto"``), so that flights side by side on a worker machine never share a port and
the autopilots' scratch directories are apart (each flight has its own).  The study's files (the mission, the
base parameter files) travel inside the task, so the workers need no shared file system; each worker needs the
ArduPlane binary (``[sitl] ardupilot``, else the search of ``sitl ardupilot``) or the PX4 build (``[sitl] px4``,
else the search of ``sitl px4``) and the loop library.

The flight itself is :func:`fly`, the one call into the SITL layer.  Its outcome:

* landed upright (the summary's criterion) is a success; a crash (the session's criteria: on the ground
  more than 60 deg from vertical or touching it faster than 4 m/s), a flight that ended off its tail, or a
  mission that did not end within the time limit is a completed flight that is not a success, with a note
  saying how (the phase and the cause of a crash);
* a flight that could not be flown (ArduPilot died or stopped answering, the bridge stopped on a fault, an
  autopilot parameter ArduPilot does not have) is a failed run with the message;
* every failed or unsuccessful flight keeps its CSV and the autopilot's log (DIR/runs/<id>.csv, and .bin or .ulg) for
  ``python -m viewer``; with keep_trajectories, every flight does.
"""

from __future__ import annotations

import math
import re
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .errors import Err, RunFailed, suggest
from .kind import Kind, Outcome
from .task import Task

AUTOPILOTS = ("ardupilot", "px4")
WHO = {"ardupilot": "ArduPilot", "px4": "PX4"}
SHIPPED_MISSIONS = {"circuit": {"ardupilot": "circuit.waypoints", "px4": "circuit.plan"}}
LOG_SUFFIX = {"ardupilot": ".bin", "px4": ".ulg"}
PARM_SUFFIX = {"ardupilot": ".parm", "px4": ".params"}     # the extra file of a flight's autopilot parameters
AP_PREFIX = "ap."
AP_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")   # ArduPilot's and PX4's parameter names: at most 16 characters
# the bridge's settings tables a study sets and varies: [sitl.wind], [sitl.turbulence], [sitl.sampling] (the
# settings file's [sitl] table: how the turbulence is sampled); [sitl.sensors]: PX4 only (the simulated sensors)
SETTINGS_TABLES = {"wind": "wind", "turbulence": "turbulence", "sampling": "sitl", "sensors": "sensors"}
SIMPLE_KEYS = ("autopilot", "mission", "defaults", "ardupilot", "px4", "speedup", "time_limit", "record_rate",
               "startup_timeout", "pin", "spin_us")
MAX_SPEEDUP = 10000.0
TIME_LIMIT_MAX = 7200.0              # s simulated (the wind table's longest, environment.MAX_DURATION)


@dataclass(frozen=True)
class SitlSpec:
    """kind = "sitl": one flight of ``autopilot`` ("ardupilot", "px4") of ``mission`` (a shipped name or the
    text of a waypoint file or, for PX4, a QGroundControl plan).

    ``defaults``/``defaults_texts``: the base autopilot parameter files (names as given, and their text: the
    study carries them to the workers; empty: the shipped mavion.parm, or mavion-px4.params for PX4).
    ``settings``: the bridge's settings tables flattened (``"wind.speed"``, ``"turbulence.intensity"``,
    ``"sampling.advection_speed"``, PX4's ``"sensors.seed"``).  ``ap``: autopilot parameters written after the
    base files.  ``ardupilot``: the ArduPlane binary on the workers; ``px4``: the PX4 build (empty: found as
    ``sitl ardupilot``/``sitl px4`` find them).  ``speedup``: ArduPilot's --speedup; for PX4 the bridge's cap
    on simulated seconds per wall second, 0 as fast as PX4 answers (a study file's default for PX4)."""

    # fields that joined after campaigns had been flown: left out of the fingerprint at these values, so that
    # a campaign of before resumes (study.fingerprint)
    FINGERPRINT_DEFAULTS: ClassVar[dict[str, object]] = {"px4": ""}

    autopilot: str = "ardupilot"
    mission: str = "circuit"
    mission_text: str = ""
    defaults: tuple[str, ...] = ()
    defaults_texts: tuple[str, ...] = ()
    ardupilot: str = ""
    px4: str = ""
    settings: dict[str, float | str] = field(default_factory=dict)
    ap: dict[str, float] = field(default_factory=dict)
    replicate: float = 0.0
    speedup: float = 100.0
    time_limit: float = 900.0
    record_rate: float = 100.0
    startup_timeout: float = 60.0
    pin: bool = True               # the autopilot and the bridge on one claimed core (docs/sitl.md, Speed)
    spin_us: float = 0.0           # the bridge's spin before it blocks for a packet (us)
    base_dir: str = "."


FIGURES = {
    "success": "1 if the vehicle landed upright (on the ground at the end, the nose within 15 deg of vertical), "
               "else 0",
    "touchdown_distance": "horizontal distance of the touchdown from the mission's landing point (m)",
    "touchdown_speed": "speed at touchdown, |v| (m/s)",
    "touchdown_vertical_speed": "downward speed at touchdown (m/s)",
    "touchdown_tilt_deg": "the nose from the vertical at touchdown (deg)",
    "final_tilt_deg": "the nose from the vertical at the end (deg)",
    "rest_distance": "horizontal distance of where it ends from the landing point (m)",
    "touchdown_n": "touchdown north of the landing point (m)",
    "touchdown_e": "touchdown east of the landing point (m)",
    "max_vtol_drift": "largest horizontal drift from home in the VTOL take-off and the final descent (m)",
    "min_circuit_airspeed": "lowest airspeed of the circuit (fixed-wing flight before the landing item, m/s)",
    "circuit_airspeed": "mean airspeed of the circuit (m/s)",
    "peak_height": "highest point above home (m)",
    "flight_time": "take-off to touchdown (s)",
    "crashed": "1 if the flight crashed (the session's criteria: on the ground > 60 deg from vertical or "
               "touching it faster than 4 m/s), else 0",
    "crash_time": "simulated time of the crash (s)",
    "crash_phase": "the flight phase at the crash (code of flight/phases.py: 0 hover, 1 transition, 2 cruise, "
                   "3 back-transition, 6 ground, 7 take-off, 10 landing)",
    "wall_time": "wall-clock time of the whole flight, start to end (s)",
    "real_time_factor": "simulated over wall time from the autopilot's first packet",
    "instance": "the SITL instance number the flight claimed",
    "cpu": "the core the autopilot and the bridge were pinned to (-1: not pinned)",
}
DEFAULT_FIGURES = ("success", "touchdown_distance", "touchdown_speed", "touchdown_tilt_deg", "max_vtol_drift",
                   "min_circuit_airspeed", "peak_height", "crash_phase", "wall_time", "real_time_factor")
ALWAYS = ("success", "crashed", "wall_time", "instance", "cpu")   # every completed flight has these


def shipped_mission(name: str, autopilot: str = "ardupilot") -> Path:
    from ..sitl.flight import data_file

    return data_file(SHIPPED_MISSIONS[name][autopilot])


def shipped_parm(autopilot: str = "ardupilot") -> Path:
    from ..sitl.flight import DEFAULT_PARM, data_file

    if autopilot == "px4":
        from ..sitl.px4_flight import DEFAULT_PARAMS

        return data_file(DEFAULT_PARAMS)
    return data_file(DEFAULT_PARM)


def parse_params(autopilot: str, text: str, source: str) -> dict[str, float]:
    """An autopilot's parameter file: ArduPilot's (:func:`parse_parm`) or PX4's (sitl/px4_params.py: NAME VALUE
    or QGroundControl's saved parameters); ValueError naming the line."""
    if autopilot == "px4":
        from ..sitl import px4_params

        return px4_params.parse(text, source)
    return parse_parm(text, source)


def px4_romfs(spec: "SitlSpec") -> Path | None:
    """The PX4 build's ROMFS (where its parameter metadata is), None when there is no build here."""
    from ..sitl.px4 import Px4Error, find_build

    try:
        return find_build(spec.px4 or None).romfs
    except Px4Error:
        return None


def px4_refuses(spec: "SitlSpec", values: Mapping[str, float]) -> str | None:
    """Why the PX4 build refuses these parameters (sitl/px4_params.check: a name it does not have, with the
    closest one it has, a fraction for an integer, a value out of range), without the file's name; None:
    it takes them (or there is no build or metadata to ask)."""
    from ..sitl import px4_params

    romfs = px4_romfs(spec)
    if romfs is None:
        return None
    try:
        px4_params.check(dict(values), romfs, "")
    except px4_params.Px4ParamsError as e:
        return str(e).removeprefix(": ")
    return None


def parse_parm(text: str, source: str = "<parm>") -> dict[str, float]:
    """An ArduPilot parameter file (``NAME VALUE`` or ``NAME,VALUE`` per line, ``#`` comments): name -> value;
    ValueError naming the line otherwise."""
    out: dict[str, float] = {}
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = s.replace(",", " ").replace("\t", " ").split()
        if len(parts) < 2:
            raise ValueError(f"{source}:{n}: {line.strip()!r} is not NAME VALUE")
        try:
            out[parts[0]] = float(parts[1])
        except ValueError:
            raise ValueError(f"{source}:{n}: {parts[1]!r} is not a number") from None
    return out


def format_parm(values: Mapping[str, float], header: str) -> str:
    lines = [f"# {h}" for h in header.splitlines()]
    lines += [f"{k} {float(v):.9g}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def _settings_data(spec: SitlSpec, values: Mapping[str, float | str] | None = None) -> dict[str, dict]:
    """The settings tables ({"wind": {...}, "turbulence": {...}, "sitl": {...}}) of the spec and ``values``."""
    data: dict[str, dict] = {}
    for k, v in {**spec.settings, **(values or {})}.items():
        t, key = k.split(".", 1)
        data.setdefault(SETTINGS_TABLES[t], {})[key] = v
    return data


def environment(spec: SitlSpec, values: Mapping[str, float | str] | None = None):  # type: ignore[no-untyped-def]
    """The flight's environment (sitl.environment.Environment); ScenarioError if the settings are bad."""
    from ..sitl.environment import parse_environment

    return parse_environment(_settings_data(spec, values), "[sitl]")


def base_parameters(spec: SitlSpec) -> dict[str, float]:
    """The autopilot parameters of the base files, in order, then the fixed [sitl.ap] ones."""
    out: dict[str, float] = {}
    texts = spec.defaults_texts or (shipped_parm(spec.autopilot).read_text(encoding="utf-8"),)
    names = spec.defaults or (str(shipped_parm(spec.autopilot)),)
    for name, text in zip(names, texts):
        out.update(parse_params(spec.autopilot, text, name))
    return out


@dataclass(frozen=True)
class FlightFiles:
    """What a flight reads, written into its own scratch directory."""

    mission: Path
    defaults: tuple[Path, ...]


def write_inputs(spec: SitlSpec, ap: Mapping[str, float], work: Path) -> FlightFiles:
    if spec.mission in SHIPPED_MISSIONS and not spec.mission_text:
        mission = shipped_mission(spec.mission, spec.autopilot)
    else:
        suffix = (Path(spec.mission).suffix or ".plan") if spec.autopilot == "px4" else ".waypoints"
        mission = work / f"mission{suffix}"
        mission.write_text(spec.mission_text, encoding="utf-8")
    base: list[Path] = []
    if spec.defaults_texts:
        for i, (name, text) in enumerate(zip(spec.defaults, spec.defaults_texts)):
            p = work / f"base{i}-{Path(name).name}"
            p.write_text(text, encoding="utf-8")
            base.append(p)
    else:
        base.append(shipped_parm(spec.autopilot))
    if ap:
        extra = work / f"campaign{PARM_SUFFIX[spec.autopilot]}"
        extra.write_text(format_parm(ap, "this flight's autopilot parameters (a sitl study), after the base files"),
                         encoding="utf-8")
        base.append(extra)
    return FlightFiles(mission, tuple(base))


def fly(autopilot: str, cfg: Any) -> Any:
    """The one call of a study into the SITL layer: one whole flight of ``autopilot`` (a Result)."""
    if autopilot in AUTOPILOTS:
        from ..sitl.flight import run

        return run(replace(cfg, autopilot=autopilot))
    raise RunFailed(f"autopilot {autopilot!r} is not wired to the sitl study kind")


def landing_point(items: list, home_lat: float, home_lon: float) -> tuple[float, float]:
    """North and east (m) of the mission's last landing item from home (0, 0 when it lands where it is)."""
    from ..sitl.mavlink import mavlink

    land = [it for it in items if it.command in (mavlink.MAV_CMD_NAV_VTOL_LAND, mavlink.MAV_CMD_NAV_LAND)]
    if not land or (land[-1].lat == 0.0 and land[-1].lon == 0.0):
        return 0.0, 0.0
    r = 6378137.0   # WGS-84 equatorial radius: flat earth over a few hundred metres
    lat0 = math.radians(home_lat)
    return (math.radians(land[-1].lat - home_lat) * r, math.radians(land[-1].lon - home_lon) * r * math.cos(lat0))


def log_parameters(path: Path) -> dict[str, float]:
    """The parameters ArduPilot logged (PARM messages of its DataFlash log), name -> the last value."""
    from pymavlink import DFReader

    out: dict[str, float] = {}
    r = DFReader.DFReader_binary(str(path))
    try:
        while True:
            m = r.recv_match(type=["PARM"])
            if m is None:
                break
            out[m.Name] = float(m.Value)
    finally:
        r.close() if hasattr(r, "close") else None
    return out


def ulog_parameters(path: Path) -> dict[str, float]:
    """The parameters PX4 logged (its ULog's parameters at the start, then their changes), name -> the last
    value."""
    from pyulog import ULog

    log = ULog(str(path), message_name_filter_list=[], parse_header_only=False)
    out = {k: float(v) for k, v in log.initial_parameters.items()}
    for _, k, v in log.changed_parameters:
        out[k] = float(v)
    return out


def check_logged(ap: Mapping[str, float], logged: Mapping[str, float], who: str = "ArduPilot") -> str | None:
    """Why the autopilot parameters of the flight are not what ``who`` flew with (None: they are)."""
    for k, v in ap.items():
        if k not in logged:
            close = suggest(k, list(logged))
            return (f"{who} has no parameter {k!r}{close}: it is not among the {len(logged)} its log records "
                    "(a typo, or a parameter of another firmware or version)")
        want = float(np.float32(v))
        if not math.isclose(logged[k], want, rel_tol=1e-6, abs_tol=1e-6):
            return f"{who} flew with {k} = {logged[k]:g}, not {v:g} (outside its range, or set again by another file)"
    return None


def flight_figures(res: Any, landing: tuple[float, float], instance: int, cpu: int | None
                   ) -> tuple[dict[str, float], str | None, bool]:
    """(figures, note, success) of a finished flight (sitl.flight.Result)."""
    from ..flight.phases import PHASES
    from ..sitl.session import RECORD_COLUMNS, find_crash

    nan = math.nan
    ix = {n: i for i, n in enumerate(RECORD_COLUMNS)}
    rows, s = res.rows, res.summary
    f: dict[str, float] = {k: nan for k in FIGURES}
    f.update(wall_time=float(res.wall), instance=float(instance), cpu=float(-1 if cpu is None else cpu))
    crash = find_crash(rows, ix) if len(rows) else None
    f["crashed"] = float(crash is not None)
    note = None
    if crash is not None:
        k = int(np.searchsorted(rows[:, 0], crash.time))
        phase = int(rows[min(k, len(rows) - 1), ix["phase"]])
        f.update(crash_time=crash.time, crash_phase=float(phase))
        note = f"crashed at t = {crash.time:.1f} s in {PHASES.get(phase, phase)}: it {crash.reason}"
    if s is not None:
        f.update(touchdown_vertical_speed=s.touchdown_speed, touchdown_tilt_deg=s.touchdown_tilt_deg,
                 final_tilt_deg=s.final_tilt_deg, max_vtol_drift=s.max_hover_drift,
                 min_circuit_airspeed=s.min_cruise_airspeed, circuit_airspeed=s.cruise_airspeed,
                 peak_height=s.max_altitude, flight_time=s.flight_time, real_time_factor=s.real_time_factor)
        ln, le = landing
        if math.isfinite(s.landing_time):
            k = min(int(np.searchsorted(rows[:, 0], s.landing_time)), len(rows) - 1)
            n, e = rows[k, ix["pos_n"]] - ln, rows[k, ix["pos_e"]] - le
            v = [rows[max(0, k - 1), ix[f"vel_{c}"]] for c in "ned"]
            f.update(touchdown_n=float(n), touchdown_e=float(e), touchdown_distance=float(math.hypot(n, e)),
                     touchdown_speed=float(math.sqrt(sum(x * x for x in v))))
        f["rest_distance"] = float(math.hypot(rows[-1, ix["pos_n"]] - ln, rows[-1, ix["pos_e"]] - le))
    success = bool(s is not None and s.landed_upright and crash is None and res.error is None)
    f["success"] = float(success)
    if not success and note is None:
        if res.error:
            note = res.error
        elif s is None or not math.isfinite(s.landing_time):
            note = "it did not touch down"
        else:
            note = f"not upright at the end: {s.final_tilt_deg:.0f} deg from vertical"
    return f, note, success


class SitlKind(Kind):
    name = "sitl"
    spec_type = SitlSpec
    needs_fmu = True
    trajectories = True           # keep_trajectories: every flight's CSV and log, not only the failures'
    notes = True
    figures = FIGURES
    default_figures = DEFAULT_FIGURES
    optional_figures = frozenset(FIGURES) - frozenset(ALWAYS)
    INPUT_TABLES = {"wind": ("speed", "from_deg", "rise"),
                    "turbulence": ("wind_20ft", "exceedance", "scale", "seed", "rise"),
                    "sampling": ("advection_speed", "turbulence_height", "duration")}

    @property
    def default_workers(self) -> int:   # one autopilot per core
        import os

        return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)

    # --- what a study may set and vary ---------------------------------------------------------------
    def inputs(self, spec: SitlSpec) -> dict[str, float]:
        try:
            env = environment(spec)
        except Exception:
            env = None
        out: dict[str, float] = {}
        if env is not None:
            objs = {"wind": env.wind, "turbulence": env.turbulence, "sampling": env.sitl}
            for t, keys in self.INPUT_TABLES.items():
                for k in keys:
                    v = getattr(objs[t], k)
                    out[f"{t}.{k}"] = 0.0 if v is None else float(v)
        out["replicate"] = float(spec.replicate)
        try:
            base = base_parameters(spec)
        except ValueError:
            base = {}
        out.update({AP_PREFIX + k: v for k, v in {**base, **spec.ap}.items()})
        return out

    def accepts(self, spec: SitlSpec, name: str) -> bool:
        return name.startswith(AP_PREFIX) and bool(AP_NAME.match(name[len(AP_PREFIX):]))

    def refuses_input(self, spec: SitlSpec, name: str) -> str | None:
        """A PX4 study's ``ap.NAME`` that the build's parameter metadata does not have (with the closest)."""
        if spec.autopilot != "px4" or not name.startswith(AP_PREFIX):
            return None
        from ..sitl import px4_params

        romfs = px4_romfs(spec)
        meta = px4_params.metadata(romfs) if romfs is not None else None
        ap_name = name[len(AP_PREFIX):]
        if meta is None or ap_name in meta:
            return None
        import difflib

        close = difflib.get_close_matches(ap_name, list(meta), n=1)
        return f"PX4 has no parameter {ap_name}" + (f" (did you mean {close[0]}?)" if close else "")

    def base_value(self, spec: SitlSpec, name: str) -> float | None:
        return self.inputs(spec).get(name)

    def integer_inputs(self, spec: Any = None) -> frozenset[str]:
        return frozenset({"turbulence.seed", "replicate"})

    def refuses_parameter(self, name: str) -> str | None:
        from ..sitl.flight import FORCED
        from ..variables import INITIAL_STATE_PARAMETERS

        if name in INITIAL_STATE_PARAMETERS:
            return "an initial state: a sitl flight starts standing on its tail at home"
        if name in FORCED:
            return f"a sitl flight always has {name} = {FORCED[name]:g} (it takes off from the ground)"
        return None

    def with_inputs(self, spec: SitlSpec, values: Mapping[str, float]) -> SitlSpec:
        if not values:
            return spec
        settings, ap = dict(spec.settings), dict(spec.ap)
        replicate = spec.replicate
        for k, v in values.items():
            if k.startswith(AP_PREFIX):
                ap[k[len(AP_PREFIX):]] = float(v)
            elif k == "replicate":
                replicate = float(v)
            else:
                settings[k] = float(v)
        return replace(spec, settings=settings, ap=ap, replicate=replicate)

    def check_input(self, spec: SitlSpec, name: str, value: float) -> str | None:
        from ..flight.settings import ScenarioError

        if name.startswith(AP_PREFIX):
            if not math.isfinite(value):
                return "not a finite number"
            return px4_refuses(spec, {name[len(AP_PREFIX):]: value}) if spec.autopilot == "px4" else None
        if name == "replicate":
            return None if value >= 0 and value == int(value) else "must be an integer >= 0"
        try:
            environment(spec, {name: value})
        except ScenarioError as e:
            return str(e).split(": ", 1)[-1]
        return None

    def validate(self, spec: SitlSpec, overrides: Mapping[str, float], err: Err) -> None:
        from ..flight.settings import ScenarioError
        from ..parameters import ParameterError
        from ..sitl import mission as missions

        if spec.autopilot not in AUTOPILOTS:
            raise err(f"autopilot = {spec.autopilot!r}: unknown autopilot{suggest(spec.autopilot, AUTOPILOTS)}; "
                      f"autopilots: {', '.join(AUTOPILOTS)}", "sitl", "autopilot")
        px4 = spec.autopilot == "px4"
        who = WHO[spec.autopilot]
        other = "ardupilot" if px4 else "px4"
        if getattr(spec, other):
            raise err(f"{other} = {getattr(spec, other)!r} is {WHO[other]}'s build, and this study flies {who} "
                      f"(autopilot = {spec.autopilot!r}; give {spec.autopilot} = PATH)", "sitl", other)
        try:
            if spec.mission_text:
                if spec.mission_text.lstrip().startswith("{"):
                    items = missions.parse_plan(spec.mission_text, spec.mission)
                else:
                    items = missions.parse(spec.mission_text, spec.mission)
                if px4:
                    missions.check_px4(items, spec.mission)
        except missions.MissionError as e:
            raise err(str(e), "sitl", "mission") from None
        for name, text in zip(spec.defaults, spec.defaults_texts):
            try:
                parse_params(spec.autopilot, text, name)
            except ValueError as e:
                raise err(str(e), "sitl", "defaults") from None
        for k, v in spec.ap.items():
            if not AP_NAME.match(k):
                raise err(f"{k!r} is not {'a PX4' if px4 else 'an ArduPilot'} parameter name (capitals, digits and "
                          "_, at most 16)", "sitl", "ap", k)
        for k, lo, hi in (("speedup", 0.0, MAX_SPEEDUP), ("time_limit", 0.0, TIME_LIMIT_MAX),
                          ("record_rate", 0.0, 1200.0), ("startup_timeout", 0.0, 3600.0)):
            v = getattr(spec, k)
            if px4 and k == "speedup":
                if not 0.0 <= v <= hi:
                    raise err(f"speedup = {v!r} must be within [0, {hi:g}] (PX4: simulated seconds per wall second "
                              "at most; 0 as fast as PX4 answers)", "sitl", k)
            elif not lo < v <= hi:
                raise err(f"{k} = {v!r} must be within ({lo:g}, {hi:g}]", "sitl", k)
        from ..sitl.bridge import MAX_SPIN_US

        if not (0 <= spec.spin_us <= MAX_SPIN_US and spec.spin_us == int(spec.spin_us)):
            raise err(f"spin_us = {spec.spin_us!r} must be an integer from 0 to {MAX_SPIN_US}", "sitl", "spin_us")
        try:
            env = environment(spec)
        except ScenarioError as e:
            msg = str(e).split(": ", 1)[-1]
            m = re.match(r"\[(\w+)\] (\w+)", msg) or re.search(r"in \[(\w+)\]", msg)
            table = {v: k for k, v in SETTINGS_TABLES.items()}.get(m.group(1), m.group(1)) if m else None
            keys = [k for k in spec.settings if m and m.lastindex == 2 and k == f"{table}.{m.group(2)}"]
            raise err(msg, "sitl", *(keys[0].split(".", 1) if keys else ((table,) if table else ()))) from None
        if spec.time_limit > env.sitl.duration:
            raise err(f"time_limit = {spec.time_limit:g} s is longer than the wind table ([sitl.sampling] duration = "
                      f"{env.sitl.duration:g} s)", "sitl", "time_limit")
        from ..sitl.flight import Config, start_values

        if px4:
            self._validate_px4(spec, env, err)
        else:
            if env.has_sensors:
                raise err("[sitl.sensors] is for autopilot = \"px4\" (ArduPilot simulates its own sensors from the "
                          "state the bridge sends)", "sitl", "sensors")
            from ..sitl.ardupilot import ArduPilotError, find_binary

            try:
                find_binary(spec.ardupilot or None)
            except ArduPilotError as e:
                raise err(str(e), "sitl", "ardupilot") from None
        try:
            start_values(Config(fmu=Path("."), loop_library=Path("."), environment=env, params=dict(overrides)))
        except ParameterError as e:
            raise err(f"the vehicle's start values are refused: {e}", "parameters") from None

    def _validate_px4(self, spec: SitlSpec, env: Any, err: Err) -> None:
        """The PX4 build where the study is started, and every autopilot parameter checked against its
        parameter metadata: the base files' (key defaults) and [sitl.ap]'s (key sitl.ap.NAME)."""
        from ..sitl import px4_params
        from ..sitl.px4 import Px4Error, find_build

        if spec.record_rate > env.sensors.rate:
            raise err(f"record_rate = {spec.record_rate:g} Hz: at most PX4's frame rate, {env.sensors.rate:g} Hz",
                      "sitl", "record_rate")
        try:
            romfs = find_build(spec.px4 or None).romfs
        except Px4Error as e:
            raise err(str(e), "sitl", "px4") from None
        names = spec.defaults or (str(shipped_parm("px4")),)
        texts = spec.defaults_texts or (shipped_parm("px4").read_text(encoding="utf-8"),)
        for name, text in zip(names, texts):
            try:
                px4_params.check(px4_params.parse(text, name), romfs, name)
            except px4_params.Px4ParamsError as e:
                raise err(str(e), "sitl", "defaults") from None
        for k, v in spec.ap.items():
            why = px4_refuses(spec, {k: v})
            if why:
                raise err(why, "sitl", "ap", k)

    # --- one flight ------------------------------------------------------------------------------------
    def evaluate(self, task: Task, fmu: Any, controller: Any = None) -> Outcome:
        from ..fmu import loop_library
        from ..sitl import mission as missions
        from ..sitl.core import Home
        from ..sitl.flight import TIME_LIMIT, Config, write_rows
        from ..sitl.instances import claim

        spec: SitlSpec = task.spec
        px4 = spec.autopilot == "px4"
        avoid: frozenset[int] = frozenset()
        if px4:   # PX4's instance numbers 1..MAX_INSTANCE (its ports of N + 1 ... overlap nobody's below that)
            from ..sitl.px4 import MAX_INSTANCE, UNUSABLE_INSTANCES, bound_ports
            last, avoid = MAX_INSTANCE, UNUSABLE_INSTANCES
        else:
            from ..sitl.ardupilot import bound_ports
            last = 100
        env = environment(spec)
        lib = loop_library()
        if lib is None:
            raise RunFailed("the compiled SITL bridge (tsloop) is not available on this worker")
        work = Path(tempfile.mkdtemp(prefix="tailsitter-campaign-"))
        try:
            files = write_inputs(spec, spec.ap, work)
            home = Home()
            landing = landing_point(missions.load(files.mission), home.lat, home.lon)
            inst = claim(spec.autopilot, bound_ports, first=1, last=last, avoid=avoid)
            try:
                cfg = Config(fmu=Path(fmu.path), loop_library=lib, ardupilot=Path(spec.ardupilot) if spec.ardupilot
                             else None, defaults=files.defaults, mission=files.mission,
                             log=work / f"flight{LOG_SUFFIX[spec.autopilot]}",
                             environment=env, params=dict(task.overrides), instance=inst.number,
                             speedup=spec.speedup, home=home, record_rate=spec.record_rate,
                             time_limit=spec.time_limit, startup_timeout=spec.startup_timeout, say=lambda s: None,
                             cpu="auto" if spec.pin else None, spin_us=int(spec.spin_us))
                if px4:
                    cfg = replace(cfg, autopilot="px4", px4=Path(spec.px4) if spec.px4 else None)
                    res = _fly_px4(cfg)
                else:
                    res = fly(spec.autopilot, cfg)
            finally:
                inst.release()
            figures, note, success = flight_figures(res, landing, inst.number, res.cpu)
            problem = None
            if res.log is not None and spec.ap:
                if px4:
                    try:
                        logged = ulog_parameters(res.log)
                    except Exception:   # noqa: BLE001 -- a ULog cut short by a fault: the flight's error says more
                        logged = None
                    problem = check_logged(spec.ap, logged, "PX4") if logged else None
                else:
                    problem = check_logged(spec.ap, log_parameters(res.log))
            timed_out = bool(res.error and res.error.startswith(TIME_LIMIT))
            failed = problem or (res.error if res.error and not figures["crashed"] and not timed_out else None)
            if not len(res.rows) and not failed:
                failed = "the flight recorded nothing"
            kept: dict[str, bytes] = {}
            if failed or not success or task.keep_trajectory:
                if len(res.rows):
                    write_rows(res.rows, work / "flight.csv")
                    kept[".csv"] = (work / "flight.csv").read_bytes()
                if res.log is not None and res.log.is_file():
                    kept[LOG_SUFFIX[spec.autopilot]] = res.log.read_bytes()
            if failed:
                raise RunFailed(failed, kept)
            return Outcome(figures, None, {}, note, kept)
        finally:
            shutil.rmtree(work, ignore_errors=True)

    # --- replaying one flight ----------------------------------------------------------------------------
    def replay(self, task: Task, directory: Path, run_id: str) -> tuple[dict[str, str], str]:
        """Files (name -> text) that fly ``task`` again with ``tailsitter-fmu sitl ardupilot`` (or ``sitl px4``),
        and the command (paths inside ``directory``)."""
        spec: SitlSpec = task.spec
        cmd = spec.autopilot
        env_data = _settings_data(spec)
        env_data["parameters"] = dict(task.overrides)
        files = {f"{run_id}.toml": _toml(env_data, f"flight {run_id} of a sitl study: the settings of "
                                                   f"`tailsitter-fmu sitl {cmd} --settings`")}
        args = ["tailsitter-fmu", "sitl", cmd]
        mission = ("circuit" if spec.mission in SHIPPED_MISSIONS and not spec.mission_text else
                   str(Path(spec.base_dir) / spec.mission))
        args += ["--mission", mission]
        bases = [str(Path(spec.base_dir) / d) for d in spec.defaults] or [str(shipped_parm(cmd))]
        for b in bases:
            args += ["--defaults", b]
        if spec.ap:
            name = f"{run_id}{PARM_SUFFIX[cmd]}"
            files[name] = format_parm(spec.ap, f"flight {run_id} of a sitl study: its autopilot parameters, after "
                                               "the base files")
            args += ["--defaults", str(directory / name)]
        args += ["--settings", str(directory / f"{run_id}.toml")]
        if spec.ardupilot:
            args += ["--ardupilot", spec.ardupilot]
        if spec.px4:
            args += ["--px4", spec.px4]
        if cmd == "ardupilot" or spec.speedup > 0:   # (PX4's --mission: as fast as it answers unless told)
            args += ["--speedup", f"{spec.speedup:g}"]
        args += ["--time-limit", f"{spec.time_limit:g}", "--out", str(directory / f"{run_id}-again.csv")]
        return files, " ".join(_quote(a) for a in args)


def _fly_px4(cfg: Any) -> Any:
    """One PX4 flight (:func:`fly`); what stops it before it starts (the build, a parameter PX4 refuses, a port
    taken) is a RunFailed with the message."""
    from ..parameters import ParameterError
    from ..sitl.config import SitlError
    from ..sitl.mission import MissionError
    from ..sitl.mixer import MixerError
    from ..sitl.px4 import Px4Error

    try:
        return fly("px4", cfg)
    except (SitlError, Px4Error, MissionError, MixerError, ParameterError) as e:
        raise RunFailed(str(e)) from None


def _quote(s: str) -> str:
    import shlex

    return shlex.quote(s)


def _toml(tables: Mapping[str, Mapping[str, Any]], header: str) -> str:
    lines = [f"# {header}"]
    for t, kv in tables.items():
        if not kv:
            continue
        lines.append(f"\n[{t}]")
        for k, v in kv.items():
            lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(v))


# --- reading [sitl] from a study file ----------------------------------------------------------------

def parse_spec(data: Mapping[str, Any], err: Err, source: str | None) -> SitlSpec:
    from ..files import read_text

    base_dir = Path(source).parent if source else Path(".")
    kwargs: dict[str, Any] = {"base_dir": str(base_dir)}
    settings: dict[str, float | str] = {}
    ap: dict[str, float] = {}
    autopilot = data.get("autopilot", "ardupilot")
    who = "PX4" if autopilot == "px4" else "ArduPilot"
    for k, v in data.items():
        if k in SETTINGS_TABLES:
            if not isinstance(v, dict):
                raise err(f"[sitl.{k}] must be a table", "sitl", k)
            for kk, vv in v.items():
                if isinstance(vv, bool) or not isinstance(vv, (int, float, str)):
                    raise err(f"{kk} = {vv!r} must be a number or a string", "sitl", k, kk)
                settings[f"{k}.{kk}"] = vv if isinstance(vv, str) else _number(vv, err, "sitl", k, kk)
        elif k == "ap":
            if not isinstance(v, dict):
                raise err(f"[sitl.ap] must be a table of NAME = value ({who} parameters)", "sitl", "ap")
            for kk, vv in v.items():
                if not AP_NAME.match(kk):
                    raise err(f"{kk!r} is not {'a PX4' if who == 'PX4' else 'an ArduPilot'} parameter name "
                              "(capitals, digits and _, at most 16)", "sitl", "ap", kk)
                ap[kk] = _number(vv, err, "sitl", "ap", kk)
        elif k in ("autopilot", "mission", "ardupilot", "px4"):
            if not isinstance(v, str):
                raise err(f"{k} = {v!r} must be a string", "sitl", k)
            kwargs[k] = v
        elif k == "defaults":
            if isinstance(v, str):
                v = [v]
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v) or not v:
                raise err(f"defaults = {v!r} must be a list of {who} parameter files", "sitl", k)
            kwargs[k] = tuple(v)
        elif k in ("speedup", "time_limit", "record_rate", "startup_timeout", "spin_us"):
            kwargs[k] = _number(v, err, "sitl", k)
        elif k == "pin":
            if not isinstance(v, bool):
                raise err(f"pin = {v!r} must be true (the autopilot and the bridge on one core) or false", "sitl", k)
            kwargs[k] = v
        else:
            raise err(f"unknown key {k!r}{suggest(k, [*SIMPLE_KEYS, *SETTINGS_TABLES, 'ap'])}; keys: "
                      f"{', '.join(SIMPLE_KEYS)}, and tables [sitl.wind], [sitl.turbulence], [sitl.sampling], "
                      "[sitl.sensors] (PX4), [sitl.ap]", "sitl", k)
    mission = kwargs.get("mission", "circuit")
    if mission not in SHIPPED_MISSIONS:
        p = base_dir / mission
        if not p.is_file():
            raise err(f"mission {mission!r}: no such waypoint file (relative to the study file; or one of "
                      f"{', '.join(SHIPPED_MISSIONS)})", "sitl", "mission")
        kwargs["mission_text"] = read_text(p, "waypoint file", lambda m: err(m, "sitl", "mission"))
    texts = []
    for d in kwargs.get("defaults", ()):
        p = base_dir / d
        if not p.is_file():
            raise err(f"defaults: {who} parameter file {d!r} does not exist (relative to the study file)",
                      "sitl", "defaults")
        texts.append(read_text(p, "parameter file", lambda m: err(m, "sitl", "defaults")))
    kwargs["defaults_texts"] = tuple(texts)
    if autopilot == "px4" and "speedup" not in kwargs:
        kwargs["speedup"] = 0.0   # as fast as PX4 answers, as `sitl px4 --mission` flies
    return SitlSpec(settings=settings, ap=ap, **kwargs)


def _number(x: object, err: Err, *path: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
        raise err(f"{x!r} is not a finite number", *path)
    return float(x)


__all__ = ["SitlSpec", "SitlKind", "FIGURES", "DEFAULT_FIGURES", "fly", "parse_spec", "parse_parm", "parse_params",
           "environment"]
