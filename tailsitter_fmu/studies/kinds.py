"""The computations a study can run, one per ``kind``: phi-trim envelopes, open-loop FMU runs and
closed-loop scenarios.  Each kind declares its settings (a frozen dataclass), its figures, which of
its settings a [vary] entry may name, how to validate it on the nominal vehicle, and how to run one
task.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import Err, RunFailed, suggest
from .kind import Kind, Outcome
from .task import Task


@dataclass(frozen=True)
class TrimSpec:
    """kind = "trim": phi-trim over a pitch grid (degrees, ``n`` equally spaced angles)."""

    theta_min_deg: float = 0.5
    theta_max_deg: float = 90.0
    n: int = 180


@dataclass(frozen=True)
class FmuSpec:
    """kind = "fmu": an open-loop FMU run from a phi-trim point.

    ``mode = "hold_trim"``: start at the level-flight trim at ``theta_deg`` and hold its inputs for
    ``duration`` s (drift from the ideal straight line measures the open-loop instability).
    ``mode = "deadstick"``: same start, propellers stopped, elevons held at the trim deflection.
    ``trim_for = "run"``: the trim of each run's own vehicle (an exact equilibrium: only
    ``pitch_offset_deg`` or the wind perturb it); ``"nominal"``: the trim of the nominal vehicle
    (the study's [parameters]) flown by each run's perturbed vehicle, a model-mismatch study.
    ``pitch_offset_deg``: initial pitch perturbation from the trim attitude (deg).
    A constant wind (``wind_n``, ``wind_e``, ``wind_d``, m/s) can be applied from t = 0.
    """

    mode: str = "hold_trim"
    theta_deg: float = 30.0
    duration: float = 5.0
    step: float = 0.01
    branch: int = 0
    trim_for: str = "run"
    pitch_offset_deg: float = 0.0
    wind_n: float = 0.0
    wind_e: float = 0.0
    wind_d: float = 0.0


FMU_MODES = ("hold_trim", "deadstick")
FMU_TRIM_FOR = ("run", "nominal")


@dataclass(frozen=True)
class ScenarioSpec:
    """kind = "scenario": a closed-loop scenario of ``tailsitter_fmu.flight.scenarios``.

    ``name``: a built-in scenario (hover, transition, turn, deadstick) or a scenario TOML file
    (relative to the study file).  ``settings``: overrides of the scenario's own tables, flattened
    as ``"table.key"`` (``"gust.speed"``, ``"transition.cruise_speed"``, ``"scenario.step"``,
    ``"turbulence.seed"``, ``"turbulence.intensity"``, ``"controller.weathervane"``): numbers, or the
    strings and booleans those keys take.
    ``design``: the controller is designed on the ``"nominal"`` vehicle (the study's
    [parameters]; a robustness study) or on each run's ``"perturbed"`` vehicle.
    ``success_max_position_error``: a run is a success (figure ``success`` = 1) when the flight
    completes and its largest position error from the reference stays below this (m).
    ``controller_fmu``: fly through the controller FMU (the law in C, ``flight/closed_loop.py``; the
    default) or, false, with the Python controller of ``flight/control.py`` (the reference).
    """

    name: str = "transition"
    settings: dict[str, float | str | bool] = field(default_factory=dict)
    design: str = "nominal"
    success_max_position_error: float = 2.0
    base_dir: str = "."
    controller_fmu: bool = True


SCENARIO_DESIGNS = ("nominal", "perturbed")


class TrimKind(Kind):
    name = "trim"
    spec_type = TrimSpec
    figures = {
        "max_speed": "largest airspeed of a cruise point within omega_max and delta_max (m/s)",
        "min_speed": "smallest airspeed of a cruise point within the limits (m/s)",
        "peak_delta_deg": "largest |elevon deflection| over all cruise points of the grid (deg)",
        "theta_at_peak_deg": "pitch angle of that largest deflection (deg)",
        "hover_omega": "propeller speed of the hover trim, theta = 90 deg (rad/s)",
        "envelope_fraction": "fraction of the pitch grid with a cruise point within the limits",
    }
    default_figures = ("max_speed", "peak_delta_deg", "theta_at_peak_deg", "hover_omega")

    def validate(self, spec: TrimSpec, overrides: Mapping[str, float], err: Err) -> None:
        from ..trim import TrimInputError, theta_grid

        if isinstance(spec.n, bool) or not isinstance(spec.n, int):
            raise err(f"n = {spec.n!r} must be an integer", "trim", "n")
        try:
            theta_grid(spec.theta_min_deg, spec.theta_max_deg, spec.n)
        except TrimInputError as e:
            raise err(str(e), "trim") from None

    def evaluate(self, task: Task, fmu: Any, controller: Any = None) -> Outcome:
        from ..trim import theta_grid, trim

        spec, overrides = task.spec, task.overrides

        res = trim(theta_grid(spec.theta_min_deg, spec.theta_max_deg, spec.n), overrides)
        hover = trim(math.pi / 2, overrides)
        w = res.within_limits
        nan = float("nan")
        f: dict[str, float] = {}
        reasons: dict[str, str] = {}
        if w.any():
            f["max_speed"] = float(res.airspeed[w].max())
            f["min_speed"] = float(res.airspeed[w].min())
        else:
            f["max_speed"] = f["min_speed"] = nan
            reasons["max_speed"] = reasons["min_speed"] = "no cruise point within omega_max and delta_max"
        if len(res):
            j = int(np.argmax(np.abs(res.delta)))
            f["peak_delta_deg"] = float(np.degrees(abs(res.delta[j])))
            f["theta_at_peak_deg"] = float(np.degrees(res.point_theta[j]))
        else:
            f["peak_delta_deg"] = f["theta_at_peak_deg"] = nan
            reasons["peak_delta_deg"] = reasons["theta_at_peak_deg"] = "no cruise point on the pitch grid"
        f["hover_omega"] = float(hover.omega[0]) if len(hover) else nan
        if not len(hover):
            reasons["hover_omega"] = "no hover trim"
        f["envelope_fraction"] = float(np.unique(res.index[w]).size / res.theta.size)
        return Outcome(f, None, reasons)


class FmuKind(Kind):
    name = "fmu"
    spec_type = FmuSpec
    needs_fmu = True
    trajectories = True
    figures = {
        "final_drift": "distance at the end from the ideal straight level line of the trim (m)",
        "max_rate": "largest body rate |(p, q, r)| during the run (deg/s)",
        "terminal_speed": "airspeed at the end (m/s)",
        "speed_change": "airspeed at the end minus the trim airspeed (m/s)",
        "altitude_loss": "pos_d(end) - pos_d(0): height lost (m, < 0: climbed)",
        "attitude_change_deg": "rotation angle between the initial and final attitude (deg)",
        "trim_airspeed": "airspeed of the starting trim point (m/s)",
    }
    default_figures = ("final_drift", "max_rate", "terminal_speed")
    INPUTS = ("theta_deg", "duration", "pitch_offset_deg", "wind_n", "wind_e", "wind_d")

    def inputs(self, spec: FmuSpec) -> dict[str, float]:
        return {k: float(getattr(spec, k)) for k in self.INPUTS}

    def validate(self, spec: FmuSpec, overrides: Mapping[str, float], err: Err) -> None:
        if spec.mode not in FMU_MODES:
            raise err(f"unknown mode {spec.mode!r}{suggest(spec.mode, FMU_MODES)}; modes: {', '.join(FMU_MODES)}",
                      "fmu", "mode")
        if spec.trim_for not in FMU_TRIM_FOR:
            raise err(f"trim_for = {spec.trim_for!r} must be one of {', '.join(FMU_TRIM_FOR)}", "fmu", "trim_for")
        if not abs(spec.pitch_offset_deg) <= 90.0:
            raise err(f"pitch_offset_deg = {spec.pitch_offset_deg:g} must be within +-90 deg", "fmu",
                      "pitch_offset_deg")
        for k in ("duration", "step"):
            if not getattr(spec, k) > 0:
                raise err(f"{k} = {getattr(spec, k)!r} must be > 0", "fmu", k)
        n = round(spec.duration / spec.step)
        if abs(n * spec.step - spec.duration) > 1e-9 * max(1.0, spec.duration):
            raise err(f"duration = {spec.duration:g} s is not a whole number of steps of {spec.step:g} s", "fmu",
                      "duration")
        if n > 10_000_000:
            raise err(f"{n} steps per run is too many", "fmu", "duration")
        if not 0.0 < spec.theta_deg <= 90.0:
            raise err(f"theta_deg = {spec.theta_deg:g} must be within (0, 90] deg", "fmu", "theta_deg")
        if spec.branch not in (0, 1):
            raise err(f"branch = {spec.branch!r} must be 0 or 1", "fmu", "branch")
        try:
            _trim_point(spec, overrides)
        except RunFailed as e:
            raise err(f"{e} for the nominal vehicle", "fmu", "theta_deg") from None

    def evaluate(self, task: Task, fmu: Any, controller: Any = None) -> Outcome:
        from ..simulation import RECORD_DEFAULT, simulate

        spec, overrides, keep = task.spec, task.overrides, task.keep_trajectory

        th = math.radians(spec.theta_deg)
        V, om, d = _trim_point(spec, task.nominal if spec.trim_for == "nominal" else overrides)
        p = dict(overrides)
        p.update(pos_n0=0.0, pos_e0=0.0, pos_d0=0.0, u0=V * math.cos(th), v0=0.0, w0=V * math.sin(th),
                 p0=0.0, q0=0.0, r0=0.0, roll0=0.0, pitch0=th + math.radians(spec.pitch_offset_deg), yaw0=0.0)
        w = 0.0 if spec.mode == "deadstick" else om
        inputs = {"omega1": -w, "omega2": w, "delta1": d, "delta2": d,
                  "wind_n": spec.wind_n, "wind_e": spec.wind_e, "wind_d": spec.wind_d}
        record = RECORD_DEFAULT if keep else ("pos_n", "pos_e", "pos_d", "p", "q", "r", "airspeed",
                                              "quat_w", "quat_x", "quat_y", "quat_z")
        r = simulate(fmu, spec.duration, spec.step, params=p, inputs=inputs, record=record)
        t = r["time"]
        drift = np.sqrt((r["pos_n"][-1] - V * t[-1]) ** 2 + r["pos_e"][-1] ** 2 + r["pos_d"][-1] ** 2)
        q0 = np.array([r[c][0] for c in ("quat_w", "quat_x", "quat_y", "quat_z")])
        q1 = np.array([r[c][-1] for c in ("quat_w", "quat_x", "quat_y", "quat_z")])
        f = {"final_drift": float(drift),
             "max_rate": float(np.degrees(np.sqrt(r["p"] ** 2 + r["q"] ** 2 + r["r"] ** 2).max())),
             "terminal_speed": float(r["airspeed"][-1]),
             "speed_change": float(r["airspeed"][-1] - V),
             "altitude_loss": float(r["pos_d"][-1] - r["pos_d"][0]),
             "attitude_change_deg": float(np.degrees(2.0 * math.acos(min(1.0, abs(float(q0 @ q1)))))),
             "trim_airspeed": float(V)}
        return Outcome(f, r if keep else None)


def _trim_point(spec: FmuSpec, overrides: Mapping[str, float]) -> tuple[float, float, float]:
    from ..trim import trim

    res = trim(math.radians(spec.theta_deg), overrides)
    if not len(res):
        raise RunFailed(f"no level-flight trim at theta = {spec.theta_deg:g} deg")
    j = int(np.flatnonzero(res.branch == spec.branch)[0]) if (res.branch == spec.branch).any() else 0
    return float(res.airspeed[j]), float(res.omega[j]), float(res.delta[j])


# Figures of scenarios.compute_metrics, per scenario kind (checked against a real run by the tests).
SCENARIO_COMMON = {
    "duration": "simulated time (s)",
    "max_position_error": "largest distance from the reference (m)",
    "final_position_error": "distance from the reference at the end (m)",
    "longest_saturation": "longest continuous actuator saturation (s)",
}
SCENARIO_METRICS: dict[str, tuple[str, ...]] = {
    "hover": ("peak_position_error", "max_altitude_error", "min_pitch_deg"),
    "transition": ("transition_time", "cruise_speed_error", "cruise_altitude_error", "cruise_pitch_deg",
                   "back_transition_time", "back_climb", "final_speed", "final_pitch_deg",
                   "hover_max_position_error"),
    "turn": ("heading_change_deg", "heading_change_requested_deg", "altitude_gained", "altitude_requested",
             "max_sideslip_deg", "max_bank_deg", "max_speed_error"),
    "deadstick": ("terminal_speed_expected", "terminal_speed", "terminal_speed_error_pct", "final_pitch_deg",
                  "final_vel_d", "altitude_lost"),
    "mission": ("liftoff_time", "touchdown_time", "touchdown_vertical_speed", "touchdown_horizontal_speed",
                "touchdown_tilt_deg", "touchdown_pitch_deg", "touchdown_position_error", "max_penetration",
                "max_tracking_error", "cruise_max_position_error", "final_tilt_deg"),
}
SCENARIO_EXTRA = {
    "success": "1 if the flight completed with max_position_error <= success_max_position_error, else 0",
    "peak_elevon_deg": "largest |elevon deflection| during the flight (deg)",
    "peak_omega": "largest |propeller speed| during the flight (rad/s)",
}


class ScenarioKind(Kind):
    name = "scenario"
    spec_type = ScenarioSpec
    needs_fmu = True
    trajectories = True
    figures = {**SCENARIO_EXTRA, **SCENARIO_COMMON}  # plus the scenario kind's metrics
    default_figures = ("success", "max_position_error", "peak_elevon_deg")

    def scenario(self, spec: ScenarioSpec, values: Mapping[str, float] | None = None):
        """The scenario of ``spec`` with its settings (and ``values``) applied; ScenarioError if bad."""
        from ..flight import scenarios

        name = spec.name
        path = Path(spec.base_dir) / name
        sc = scenarios.load(str(path) if (name not in scenarios.KINDS and path.exists()) else name)
        settings = {**spec.settings, **(values or {})}
        return scenarios.with_settings(sc, settings) if settings else sc

    @staticmethod
    def _tables(sc) -> tuple[tuple[str, Any], ...]:
        """The scenario's tables a study can set: (table name, settings object)."""
        return (("scenario", sc.common), ("gust", sc.gust), ("wind", sc.wind), ("turbulence", sc.turbulence),
                ("controller", sc.controller), (sc.kind, sc.spec))

    def _settings(self, sc) -> dict[str, float]:
        """The numeric settings (what [vary] may name) and their values; a wind direction left to
        the heading (from_deg unset) is the heading."""
        out = {}
        for t, obj in self._tables(sc):
            for f in fields(obj):
                v = getattr(obj, f.name)
                if v is None and f.name == "from_deg":
                    v = sc.common.heading_deg
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    out[f"{t}.{f.name}"] = float(v)
        return out

    def _keys(self, sc) -> list[str]:
        """Every setting a study may fix (numbers, strings, booleans)."""
        return [f"{t}.{f.name}" for t, obj in self._tables(sc) for f in fields(obj)]

    def inputs(self, spec: ScenarioSpec) -> dict[str, float]:
        for s in (spec, replace(spec, settings={})):  # the study's settings applied, if they are valid
            try:
                return self._settings(self.scenario(s))
            except Exception:
                continue
        return {}

    def with_inputs(self, spec: ScenarioSpec, values: Mapping[str, float]) -> ScenarioSpec:
        return replace(spec, settings={**spec.settings, **values}) if values else spec

    def integer_inputs(self, spec: Any = None) -> frozenset[str]:
        return frozenset({"turbulence.seed"})

    def check_input(self, spec: ScenarioSpec, name: str, value: float) -> str | None:
        from ..flight import scenarios

        try:
            self.scenario(spec, {name: value})
        except scenarios.ScenarioError as e:
            return str(e).split(": ", 1)[-1]
        except Exception:  # the study's own settings are reported by validate()
            return None
        return None

    def available_figures(self, spec: ScenarioSpec) -> dict[str, str]:
        try:
            kind = self.scenario(replace(spec, settings={})).kind
        except Exception:
            kind = None
        extra = {m: f"scenario metric ({kind})" for m in SCENARIO_METRICS.get(kind, ())}
        return {**self.figures, **extra}

    def validate(self, spec: ScenarioSpec, overrides: Mapping[str, float], err: Err) -> None:
        from ..flight import scenarios

        if not isinstance(spec.controller_fmu, bool):
            raise err(f"controller_fmu = {spec.controller_fmu!r} must be true or false", "scenario", "controller_fmu")
        if spec.design not in SCENARIO_DESIGNS:
            raise err(f"design = {spec.design!r} must be one of {', '.join(SCENARIO_DESIGNS)}", "scenario", "design")
        if not spec.success_max_position_error > 0:
            raise err(f"success_max_position_error = {spec.success_max_position_error!r} must be > 0", "scenario",
                      "success_max_position_error")
        try:
            base = self.scenario(replace(spec, settings={}))
        except scenarios.ScenarioError as e:
            raise err(str(e), "scenario", "name") from None
        known = self._keys(base)
        for k in spec.settings:
            if k not in known:
                raise err(f"unknown scenario setting {k!r}{suggest(k, list(known))}", "scenario", *k.split(".", 1))
        try:
            self.scenario(spec)
        except scenarios.ScenarioError as e:  # point at the setting the message names, if the study sets it
            msg = str(e).split(": ", 1)[-1]
            m = re.match(r"\[(\w+)\] (\w+)", msg)
            keys = [k for k in spec.settings if m and k.split(".", 1)[0] == m.group(1)]
            named = [k for k in keys if m and k == f"{m.group(1)}.{m.group(2)}"]
            at = (named or keys)[:1]
            raise err(msg if at else str(e), "scenario", *(at[0].split(".", 1) if at else ())) from None
        try:
            sc = self.scenario(spec)
            scenarios.validate(sc, overrides)
        except scenarios.ScenarioError as e:
            raise err(str(e), "scenario") from None

    def needs_controller(self, spec: ScenarioSpec) -> bool:
        return bool(spec.controller_fmu)

    def evaluate(self, task: Task, fmu: Any, controller: Any = None) -> Outcome:
        from ..flight import scenarios

        spec, keep = task.spec, task.keep_trajectory
        sc = self.scenario(spec)
        design = None if spec.design == "perturbed" else dict(task.nominal)
        if spec.controller_fmu:   # the law in the controller FMU, a data file per run (flight/closed_loop.py)
            from ..flight import closed_loop

            res = closed_loop.run(sc, fmu=fmu, controller=controller, params=dict(task.overrides),
                                  design_params=design)
        else:
            res = scenarios.run(sc, fmu=fmu, params=dict(task.overrides), design_params=design)
        f = {k: float(v) for k, v in res.metrics.items()}
        r = res.result
        f["peak_elevon_deg"] = float(np.degrees(max(np.abs(r["delta1"]).max(), np.abs(r["delta2"]).max())))
        f["peak_omega"] = float(max(np.abs(r["omega1"]).max(), np.abs(r["omega2"]).max()))
        f["success"] = float(f["max_position_error"] <= spec.success_max_position_error)
        return Outcome(f, r if keep else None)


KINDS: dict[str, Kind] = {"trim": TrimKind(), "fmu": FmuKind(), "scenario": ScenarioKind()}

from .sitl_kind import SitlKind  # noqa: E402  (it builds on Kind and Outcome above)

KINDS["sitl"] = SitlKind()
