"""The design a controller FMU carries: one gain schedule (the runner's, over the fastest of the
scenarios it is designed for) and one reference profile per scenario.

``design_data(plant, [sc])`` for a single scenario is exactly the design ``runner.run(sc)`` flies
(the same validation, plan, schedule grid, LQR weights and heading law).  The default controller
FMU (``build.py``: ``dist/TailSitterController.fmu``) carries the built-in scenarios, profile 1 =
transition, 2 = hover, 3 = turn, 4 = deadstick, 5 = mission (``DEFAULT_PROFILES``), for the MAVion.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from ..simulation import FMUError, Unpacked
from ..variables import VEHICLE_PARAMETERS
from .control import Controller, ControlDesignError, build_schedule
from .controller_export import controller_data, profile
from .plan import plan
from .scenario_file import load
from .settings import FlightError, Scenario, ScenarioError
from .validation import speed_needed, validate

DEFAULT_PROFILES: tuple[str, ...] = ("transition", "hover", "turn", "deadstick", "mission")


def design_controller(plant: Unpacked, scenarios: Sequence[Scenario],
                      params: Mapping[str, object] | None = None) -> tuple[Controller, list]:
    """The Python controller for all ``scenarios`` (one schedule up to the fastest of them), their plans
    and simulated vehicles.  ScenarioError if a scenario does not validate on the vehicle, or if they
    disagree on the vehicle or on the heading law (one design holds one of each).  The vehicle is the
    design's (VEHICLE_PARAMETERS, the data file's): the plant's features beyond the paper may differ
    (the mission flies with the actuator lags and the ground; the design is on the paper's model
    whatever they say, linearize.paper_model)."""
    if not scenarios:
        raise ScenarioError("no scenario to design the controller for")
    checked = [(sc, *validate(sc, params)) for sc in scenarios]
    sc0, p, table = checked[0]
    for sc, p_k, _ in checked[1:]:
        diff = [k for k in VEHICLE_PARAMETERS if p_k[k] != p[k]]
        if diff:
            raise ScenarioError(f"{sc.source}: its vehicle differs from {sc0.source}'s ({', '.join(diff)}): one "
                                "controller data file holds one vehicle")
        if sc.controller != sc0.controller:
            raise ScenarioError(f"{sc.source}: its [controller] table differs from {sc0.source}'s: one controller "
                                "data file holds one heading law")
    plans = [plan(sc, table, p_k) for sc, p_k, _ in checked]
    need = max(speed_needed(sc, pl) for (sc, _, _), pl in zip(checked, plans))
    top = min(need + 2.0, float(table.V[-1]))
    try:
        schedule = build_schedule(plant, p, top, table=table, v_required=need)
    except ControlDesignError as e:
        raise FlightError(f"controller design failed: {e}") from None
    except FMUError as e:
        raise FlightError(f"FMI call failed while linearising the FMU: {e}") from None
    return Controller(schedule, p, heading=sc0.controller), list(zip(plans, [p_k for _, p_k, _ in checked]))


def design_data(plant: Unpacked, scenarios: Sequence[Scenario], params: Mapping[str, object] | None = None,
                description: str = "") -> bytes:
    """The data file (``controller_export``) of the controller designed for ``scenarios`` on the vehicle
    ``params`` through the TailSitter FMU ``plant``; profile k is scenarios[k - 1]."""
    ctl, plans = design_controller(plant, scenarios, params)
    names = ", ".join(f"{k} {sc.common.name or sc.kind}" for k, sc in enumerate(scenarios, start=1))
    return controller_data(ctl, [profile(sc, pl, p) for sc, (pl, p) in zip(scenarios, plans)], plant_guid=plant.guid,
                           description=description or f"profiles: {names}")


def default_data(plant: Unpacked, params: Mapping[str, object] | None = None) -> bytes:
    """The data file of the default controller FMU: the built-in scenarios, in DEFAULT_PROFILES order."""
    return design_data(plant, [load(n) for n in DEFAULT_PROFILES], params)
