"""Checks of a scenario against the vehicle, before any FMU instance exists: the parameters, the
speeds inside the phi-trim envelope, the bank of a turn, and what the controller cannot fly.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping

import numpy as np

from ..parameters import ParameterError, Params
from .control import ControlDesignError, TrimTable
from .heading import Weathervane
from .plan import Plan, plan
from .settings import MAX_BANK_DEG, MAX_TAILWIND, Scenario, ScenarioError
from .turbulence import FT, HIGH_ALTITUDE_FT, LOW_ALTITUDE_FT


def speed_needed(sc: Scenario, pl: Plan | None = None) -> float:
    """The largest airspeed the scenario asks of the vehicle (for the envelope check and the schedule):
    the planned speed plus the gust and the steady wind, plus the largest turbulence of the plan."""
    s = sc.spec
    v = {"hover": 0.0, "transition": getattr(s, "cruise_speed", 0.0), "turn": getattr(s, "speed", 0.0),
         "deadstick": getattr(s, "speed", 0.0), "mission": getattr(s, "cruise_speed", 0.0)}[sc.kind]
    v = v + sc.gust.speed + sc.wind.speed
    if pl is not None and sc.turbulence.on:
        v += float(np.linalg.norm(pl.wind - pl.wind_mean, axis=1).max())
    return v


def planned_heading(sc: Scenario, pl: Plan) -> np.ndarray:
    """The heading the controller would fly along the plan in the mean wind (gust and steady wind,
    no turbulence): the plan's, or the heading law's (flight/heading.py) when it weathervanes."""
    if not sc.controller.weathervane or not np.any(pl.wind_mean):
        return pl.yaw
    key = hashlib.sha1(repr((sc.controller, sc.step)).encode() + pl.vel.tobytes() + pl.yaw.tobytes()
                       + pl.yaw_rate.tobytes() + pl.wind_mean.tobytes() + pl.vane_offset.tobytes()
                       + np.asarray(pl.cut).tobytes()).digest()
    if key not in _HEADINGS:   # a run validates the simulated and the design vehicle on the same plan
        if len(_HEADINGS) >= 8:
            _HEADINGS.pop(next(iter(_HEADINGS)))
        law = Weathervane(sc.controller)
        # with the plan's vane offset; where the motors are off (on the ground) the controller is not
        # called: it starts at its first call
        _HEADINGS[key] = np.array(law.run(pl.vel.tolist(), pl.yaw.tolist(), pl.yaw_rate.tolist(),
                                          pl.wind_mean.tolist(), sc.step, pl.vane_offset.tolist(),
                                          np.asarray(pl.cut, dtype=bool).tolist()))
    return _HEADINGS[key].copy()


_HEADINGS: dict[bytes, np.ndarray] = {}


def _tailwind(sc: Scenario, pl: Plan) -> None:
    psi = planned_heading(sc, pl)
    air = pl.vel - pl.wind_mean
    along = np.cos(psi) * air[:, 0] + np.sin(psi) * air[:, 1]
    along[pl.cut] = 0.0  # nobody flies a dead stick
    if along.min() >= -MAX_TAILWIND:
        return
    k = int(np.argmin(along))
    head = (f"{sc.source}: at t = {pl.t[k]:.2f} s the air would come from behind at {-along[k]:.2f} m/s (more than "
            f"{MAX_TAILWIND:g} m/s): ")
    law = sc.controller
    if law.weathervane:
        raise ScenarioError(head + "the controller flies with the belly into the wind only, and its heading law "
                            f"cannot turn it there in time (at most {law.max_rate_deg:g} deg/s, and only below "
                            f"{law.blend_end:g} m/s of planned ground speed); let the wind rise more slowly ([wind] or "
                            "[gust] rise), or turn heading_deg into the wind")
    raise ScenarioError(head + "this controller flies with the belly into the wind only and its heading law is off "
                        "([controller] weathervane = false); turn heading_deg (or the gust's from_deg) into the wind, "
                        "or set weathervane = true")


def _turbulence_heights(sc: Scenario, pl: Plan, ground_d: float) -> None:
    t = sc.turbulence
    if not t.on:
        return
    h_ft = ((ground_d if sc.kind == "mission" else 0.0) - pl.pos[:, 2]) / FT
    if t.exceedance == 0.0 and h_ft.max() > LOW_ALTITUDE_FT:
        raise ScenarioError(f"{sc.source}: [turbulence] the flight reaches {h_ft.max():.0f} ft above the ground, where "
                            "the Dryden intensity comes from the medium/high-altitude curves: give exceedance (or an "
                            "intensity name)")
    if t.wind_20ft == 0.0 and h_ft.min() < HIGH_ALTITUDE_FT:
        raise ScenarioError(f"{sc.source}: [turbulence] the flight goes down to {max(h_ft.min(), 0.0):.0f} ft above "
                            "the ground, where the Dryden intensity comes from the wind at 20 ft: give wind_20ft (or "
                            "an intensity name)")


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
    if sc.kind in ("turn", "mission"):
        v = s.speed if sc.kind == "turn" else s.cruise_speed + sc.wind.speed
        bank = math.degrees(math.atan(v * math.radians(s.turn_rate_deg) / p["g"]))
        if bank > MAX_BANK_DEG:
            raise ScenarioError(f"{sc.source}: [{sc.kind}] turn_rate_deg = {s.turn_rate_deg:g} at {v:g} m/s needs a "
                                f"bank of {bank:.0f} deg (at most {MAX_BANK_DEG:g})")
    if sc.kind == "mission" and p["ground_contact"] != 1:
        raise ScenarioError(f"{sc.source}: the mission starts and ends standing on the ground: it needs "
                            "ground_contact = 1 (the built-in mission sets it in [parameters])")
    pl = plan(sc, table, p)
    _turbulence_heights(sc, pl, p["ground_d"])
    _tailwind(sc, pl)
    need = speed_needed(sc, pl)
    if need > table.V[-1]:
        what = "with the gust, the wind and the turbulence" if sc.turbulence.on else "with the gust and the wind"
        raise ScenarioError(f"{sc.source}: speed {need:.2f} m/s ({what}) is beyond the phi-trim envelope "
                            f"({table.V[-1]:.2f} m/s)")
    return p, table
