"""Closed-loop flight scenarios through the FMU: the public face of the scenario layer.

A scenario is one of four kinds (``hover``, ``transition``, ``turn``, ``deadstick``) with its
settings, an optional wind gust, steady wind and Dryden turbulence, the controller's heading law,
vehicle parameter overrides and the initial altitude / heading.
Built-in scenarios are the TOML files in ``tailsitter_fmu/flight/builtin/`` (one per kind); a user's
file has the same layout (docs/control.md).

The work is split by job, and everything is re-exported here (``scenarios.run``, ``scenarios.load``,
``scenarios.validate``, ...):

* ``settings``: the settings dataclasses, limits and errors;
* ``scenario_file``: TOML loading and the checks that need no vehicle (``load``, ``from_dict``,
  ``validate_settings``);
* ``plan``: the references, the phases, the gust, the steady wind and the turbulence (``plan``, ``Plan``);
* ``validation``: the checks against the vehicle (``validate``);
* ``runner``: the controller design and the co-simulation loop (``run``);
* ``metrics``: the result, its figures and its summary (``ScenarioResult``, ``compute_metrics``, ``summarize``).

Every problem with a request (unknown table or key, misspelt kind, unknown parameter, NaN, negative
duration, step <= 0, a cruise speed beyond the phi-trim envelope, an unreasonable gust) raises
``ScenarioError`` naming it, from ``load``/``validate``, before any FMU instance exists.
"""

from __future__ import annotations

from .metrics import ScenarioResult, compute_metrics, longest_run, saturation_time, summarize, terminal_speed
from .plan import Plan, gust_profile, plan
from .runner import ON_ROWS_PERIOD, REF_COLUMNS, RESULT_COLUMNS, RESULT_DTYPE, reference_euler, run
from .scenario_file import TABLES, builtin_names, from_dict, load, validate_settings, with_settings
from .settings import (KINDS, MAX_BANK_DEG, MAX_CLIMB_RATE, MAX_DURATION, MAX_GUST, MAX_STEP, MAX_STEPS,
                       MAX_TAILWIND, SCENARIO_DIR, SPECS, Common, DeadstickSpec, FlightError, Gust, HoverSpec,
                       Scenario, ScenarioError, TransitionSpec, Turbulence, TurnSpec, Wind, turn_time)
from .heading import HeadingLaw
from .plan import wind_profile
from .validation import planned_heading, speed_needed, validate

__all__ = ["Scenario", "ScenarioError", "FlightError", "ScenarioResult", "Plan", "KINDS", "load", "from_dict",
           "validate", "validate_settings", "run", "plan", "summarize", "compute_metrics", "terminal_speed",
           "SCENARIO_DIR", "Common", "Gust", "HoverSpec", "TransitionSpec", "TurnSpec", "DeadstickSpec", "SPECS",
           "speed_needed", "gust_profile", "builtin_names", "longest_run", "saturation_time", "turn_time",
           "Wind", "Turbulence", "HeadingLaw", "with_settings", "TABLES", "REF_COLUMNS", "RESULT_COLUMNS",
           "RESULT_DTYPE", "ON_ROWS_PERIOD", "reference_euler", "planned_heading", "wind_profile",
           "MAX_BANK_DEG", "MAX_CLIMB_RATE", "MAX_DURATION", "MAX_GUST", "MAX_STEP", "MAX_STEPS", "MAX_TAILWIND"]
