"""kind = "sitl": each run is one whole autopilot flight of a mission (docs/sweeps.md, "The sitl kind").

What varies, per flight: the steady wind and the turbulence (the SITL bridge's settings tables, named
``"wind.speed"``, ``"wind.from_deg"``, ``"turbulence.seed"``, ``"turbulence.wind_20ft"``, ...), the vehicle's FMU
parameters (the study's [parameters] and [vary], as in every kind), and any autopilot parameter
(``"ap.NAME"``, written with the fixed ones of [sitl.ap] into an extra parameter file given to ArduPilot after
the base ones).  ``replicate`` changes nothing but the run's id: the same draw flown again (a SITL flight is
not reproducible to the bit, docs/sitl.md).

Each flight claims a SITL instance machine-wide (sitl/instances.py) and a core (sitl/affinity.py, through the
flight's default ``cpu = "auto"``), so that flights side by side on a worker machine never share a port and
ArduPilot's scratch directories are apart (each flight has its own).  The study's files (the mission, the base
parameter files) travel inside the task, so the workers need no shared file system; each worker needs the
ArduPlane binary (``[sitl] ardupilot``, else the search of ``sitl ardupilot``) and the loop library.

The flight itself is :func:`fly`, the one call into the SITL layer.  Its outcome:

* landed upright (the summary's criterion) is a success; a crash (the session's criteria: on the ground
  more than 60 deg from vertical or touching it faster than 4 m/s), a flight that ended off its tail, or a
  mission that did not end within the time limit is a completed flight that is not a success, with a note
  saying how (the phase and the cause of a crash);
* a flight that could not be flown (ArduPilot died or stopped answering, the bridge stopped on a fault, an
  autopilot parameter ArduPilot does not have) is a failed run with the message;
* every failed or unsuccessful flight keeps its CSV and ArduPilot's log (DIR/runs/<id>.csv, .bin) for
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
from typing import Any

import numpy as np

from .errors import Err, RunFailed, suggest
from .kind import Kind, Outcome
from .task import Task

AUTOPILOTS = ("ardupilot",)          # "px4": when its bridge exists
PLANNED_AUTOPILOTS = ("px4",)
SHIPPED_MISSIONS = {"circuit": "circuit.waypoints"}
AP_PREFIX = "ap."
AP_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")   # ArduPilot's parameter names: at most 16 characters
# the bridge's settings tables a study sets and varies: [sitl.wind], [sitl.turbulence], [sitl.sampling] (the
# settings file's [sitl] table: how the turbulence is sampled)
SETTINGS_TABLES = {"wind": "wind", "turbulence": "turbulence", "sampling": "sitl"}
SIMPLE_KEYS = ("autopilot", "mission", "defaults", "ardupilot", "speedup", "time_limit", "record_rate",
               "startup_timeout", "pin", "spin_us")
MAX_SPEEDUP = 10000.0
TIME_LIMIT_MAX = 7200.0              # s simulated (the wind table's longest, environment.MAX_DURATION)


@dataclass(frozen=True)
class SitlSpec:
    """kind = "sitl": one autopilot flight of ``mission`` (a shipped name or the text of a waypoint file).

    ``defaults``/``defaults_texts``: the base ArduPilot parameter files (names as given, and their text: the
    study carries them to the workers; empty: the shipped mavion.parm).  ``settings``: the bridge's settings
    tables flattened (``"wind.speed"``, ``"turbulence.intensity"``, ``"sampling.advection_speed"``).  ``ap``:
    autopilot parameters written after the base files.  ``ardupilot``: the ArduPlane binary on the workers
    (empty: found as ``sitl ardupilot`` finds it)."""

    autopilot: str = "ardupilot"
    mission: str = "circuit"
    mission_text: str = ""
    defaults: tuple[str, ...] = ()
    defaults_texts: tuple[str, ...] = ()
    ardupilot: str = ""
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


def shipped_mission(name: str) -> Path:
    from ..sitl.flight import data_file

    return data_file(SHIPPED_MISSIONS[name])


def shipped_parm() -> Path:
    from ..sitl.flight import DEFAULT_PARM, data_file

    return data_file(DEFAULT_PARM)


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
    texts = spec.defaults_texts or (shipped_parm().read_text(encoding="utf-8"),)
    names = spec.defaults or (str(shipped_parm()),)
    for name, text in zip(names, texts):
        out.update(parse_parm(text, name))
    return out


@dataclass(frozen=True)
class FlightFiles:
    """What a flight reads, written into its own scratch directory."""

    mission: Path
    defaults: tuple[Path, ...]


def write_inputs(spec: SitlSpec, ap: Mapping[str, float], work: Path) -> FlightFiles:
    if spec.mission in SHIPPED_MISSIONS and not spec.mission_text:
        mission = shipped_mission(spec.mission)
    else:
        mission = work / "mission.waypoints"
        mission.write_text(spec.mission_text, encoding="utf-8")
    base: list[Path] = []
    if spec.defaults_texts:
        for i, (name, text) in enumerate(zip(spec.defaults, spec.defaults_texts)):
            p = work / f"base{i}-{Path(name).name}"
            p.write_text(text, encoding="utf-8")
            base.append(p)
    else:
        base.append(shipped_parm())
    if ap:
        extra = work / "campaign.parm"
        extra.write_text(format_parm(ap, "this flight's autopilot parameters (a sitl study), after the base files"),
                         encoding="utf-8")
        base.append(extra)
    return FlightFiles(mission, tuple(base))


def fly(autopilot: str, cfg: Any) -> Any:
    """The one call of a study into the SITL layer: one whole flight of ``autopilot`` (a Result)."""
    if autopilot == "ardupilot":
        from ..sitl.flight import run

        return run(cfg)
    raise RunFailed(f"autopilot {autopilot!r} is not wired to the sitl study kind yet")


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


def check_logged(ap: Mapping[str, float], logged: Mapping[str, float]) -> str | None:
    """Why the autopilot parameters of the flight are not what ArduPilot flew with (None: they are)."""
    for k, v in ap.items():
        if k not in logged:
            close = suggest(k, list(logged))
            return (f"ArduPilot has no parameter {k!r}{close}: it is not among the {len(logged)} its log records "
                    "(a typo, or a parameter of another firmware or version)")
        want = float(np.float32(v))
        if not math.isclose(logged[k], want, rel_tol=1e-6, abs_tol=1e-6):
            return f"ArduPilot flew with {k} = {logged[k]:g}, not {v:g} (outside its range, or set again by another file)"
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
            return None if math.isfinite(value) else "not a finite number"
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
            why = (" is not wired to campaigns yet" if spec.autopilot in PLANNED_AUTOPILOTS else
                   f": unknown autopilot{suggest(spec.autopilot, AUTOPILOTS)}")
            raise err(f"autopilot = {spec.autopilot!r}{why}; autopilots: {', '.join(AUTOPILOTS)}", "sitl",
                      "autopilot")
        try:
            if spec.mission_text:
                missions.parse(spec.mission_text, spec.mission)
        except missions.MissionError as e:
            raise err(str(e), "sitl", "mission") from None
        for name, text in zip(spec.defaults, spec.defaults_texts):
            try:
                parse_parm(text, name)
            except ValueError as e:
                raise err(str(e), "sitl", "defaults") from None
        for k, v in spec.ap.items():
            if not AP_NAME.match(k):
                raise err(f"{k!r} is not an ArduPilot parameter name (capitals, digits and _, at most 16)", "sitl",
                          "ap", k)
        for k, lo, hi in (("speedup", 0.0, MAX_SPEEDUP), ("time_limit", 0.0, TIME_LIMIT_MAX),
                          ("record_rate", 0.0, 1200.0), ("startup_timeout", 0.0, 3600.0)):
            v = getattr(spec, k)
            if not lo < v <= hi:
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
        from ..sitl.ardupilot import ArduPilotError, find_binary
        from ..sitl.flight import Config, start_values

        try:
            find_binary(spec.ardupilot or None)
        except ArduPilotError as e:
            raise err(str(e), "sitl", "ardupilot") from None
        try:
            start_values(Config(fmu=Path("."), loop_library=Path("."), environment=env, params=dict(overrides)))
        except ParameterError as e:
            raise err(f"the vehicle's start values are refused: {e}", "parameters") from None

    # --- one flight ------------------------------------------------------------------------------------
    def evaluate(self, task: Task, fmu: Any, controller: Any = None) -> Outcome:
        from ..fmu import loop_library
        from ..sitl import mission as missions
        from ..sitl.ardupilot import bound_ports
        from ..sitl.flight import Config, Home, write_rows
        from ..sitl.instances import claim

        spec: SitlSpec = task.spec
        env = environment(spec)
        lib = loop_library()
        if lib is None:
            raise RunFailed("the compiled SITL bridge (tsloop) is not available on this worker")
        work = Path(tempfile.mkdtemp(prefix="tailsitter-campaign-"))
        try:
            files = write_inputs(spec, spec.ap, work)
            home = Home()
            landing = landing_point(missions.load(files.mission), home.lat, home.lon)
            inst = claim("ardupilot", bound_ports, first=1, last=100)
            try:
                cfg = Config(fmu=Path(fmu.path), loop_library=lib, ardupilot=Path(spec.ardupilot) if spec.ardupilot
                             else None, defaults=files.defaults, mission=files.mission, log=work / "flight.bin",
                             environment=env, params=dict(task.overrides), instance=inst.number,
                             speedup=spec.speedup, home=home, record_rate=spec.record_rate,
                             time_limit=spec.time_limit, startup_timeout=spec.startup_timeout, say=lambda s: None,
                             cpu="auto" if spec.pin else None, spin_us=int(spec.spin_us))
                res = fly(spec.autopilot, cfg)
            finally:
                inst.release()
            figures, note, success = flight_figures(res, landing, inst.number, res.cpu)
            problem = None
            if res.log is not None and spec.ap:
                problem = check_logged(spec.ap, log_parameters(res.log))
            timed_out = bool(res.error and res.error.startswith("the mission did not end within"))
            failed = problem or (res.error if res.error and not figures["crashed"] and not timed_out else None)
            if not len(res.rows) and not failed:
                failed = "the flight recorded nothing"
            kept: dict[str, bytes] = {}
            if failed or not success or task.keep_trajectory:
                if len(res.rows):
                    write_rows(res.rows, work / "flight.csv")
                    kept[".csv"] = (work / "flight.csv").read_bytes()
                if res.log is not None and res.log.is_file():
                    kept[".bin"] = res.log.read_bytes()
            if failed:
                raise RunFailed(failed, kept)
            return Outcome(figures, None, {}, note, kept)
        finally:
            shutil.rmtree(work, ignore_errors=True)

    # --- replaying one flight ----------------------------------------------------------------------------
    def replay(self, task: Task, directory: Path, run_id: str) -> tuple[dict[str, str], str]:
        """Files (name -> text) that fly ``task`` again with ``tailsitter-fmu sitl ardupilot``, and the command
        (paths inside ``directory``)."""
        spec: SitlSpec = task.spec
        env_data = _settings_data(spec)
        env_data["parameters"] = dict(task.overrides)
        files = {f"{run_id}.toml": _toml(env_data, f"flight {run_id} of a sitl study: the settings of "
                                                   "`tailsitter-fmu sitl ardupilot --settings`")}
        args = ["tailsitter-fmu", "sitl", "ardupilot"]
        mission = ("circuit" if spec.mission in SHIPPED_MISSIONS and not spec.mission_text else
                   str(Path(spec.base_dir) / spec.mission))
        args += ["--mission", mission]
        bases = [str(Path(spec.base_dir) / d) for d in spec.defaults] or [str(shipped_parm())]
        for b in bases:
            args += ["--defaults", b]
        if spec.ap:
            files[f"{run_id}.parm"] = format_parm(spec.ap, f"flight {run_id} of a sitl study: its autopilot "
                                                           "parameters, after the base files")
            args += ["--defaults", str(directory / f"{run_id}.parm")]
        args += ["--settings", str(directory / f"{run_id}.toml")]
        if spec.ardupilot:
            args += ["--ardupilot", spec.ardupilot]
        args += ["--speedup", f"{spec.speedup:g}", "--time-limit", f"{spec.time_limit:g}",
                 "--out", str(directory / f"{run_id}-again.csv")]
        return files, " ".join(_quote(a) for a in args)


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
                raise err("[sitl.ap] must be a table of NAME = value (ArduPilot parameters)", "sitl", "ap")
            for kk, vv in v.items():
                if not AP_NAME.match(kk):
                    raise err(f"{kk!r} is not an ArduPilot parameter name (capitals, digits and _, at most 16)",
                              "sitl", "ap", kk)
                ap[kk] = _number(vv, err, "sitl", "ap", kk)
        elif k in ("autopilot", "mission", "ardupilot"):
            if not isinstance(v, str):
                raise err(f"{k} = {v!r} must be a string", "sitl", k)
            kwargs[k] = v
        elif k == "defaults":
            if isinstance(v, str):
                v = [v]
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v) or not v:
                raise err(f"defaults = {v!r} must be a list of ArduPilot parameter files", "sitl", k)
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
                      "[sitl.ap]", "sitl", k)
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
            raise err(f"defaults: ArduPilot parameter file {d!r} does not exist (relative to the study file)",
                      "sitl", "defaults")
        texts.append(read_text(p, "parameter file", lambda m: err(m, "sitl", "defaults")))
    kwargs["defaults_texts"] = tuple(texts)
    return SitlSpec(settings=settings, ap=ap, **kwargs)


def _number(x: object, err: Err, *path: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
        raise err(f"{x!r} is not a finite number", *path)
    return float(x)


__all__ = ["SitlSpec", "SitlKind", "FIGURES", "DEFAULT_FIGURES", "fly", "parse_spec", "parse_parm", "environment"]
