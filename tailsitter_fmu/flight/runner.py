"""Flying a scenario through the FMU: controller design, the co-simulation loop, the result.

The result is a structured array (float columns): ``time``, every FMU output and input (FMPy's
layout, as before), then ``phase`` (the flight phase code of flight/phases.py) and the setpoints
``ref_<variable>`` (REF_COLUMNS): the planned position and velocity, the attitude the controller
tracks (ZYX Euler angles of its reference attitude, the heading law's heading included) and the
airspeed it schedules its gains on.  Where there is no setpoint (a dead stick after the cut) the
reference columns are NaN.

``run(..., on_rows=f)`` calls ``f(rows)`` during the flight with the rows recorded since the
previous call: a slice of the result array (same dtype; rows in order, each row exactly once, never
empty), whenever 0.1 s of simulated time has passed since the last row of the previous call, and
once with the last row at the end.  A flight that fails stops calling it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ..linearize import initial_parameters
from ..parameters import Params
from ..simulation import RECORD_DEFAULT, FMUError, Instance, Unpacked, unpack
from ..variables import INITIAL_STATE_PARAMETERS
from .control import OBSERVED, Controller, ControlDesignError, TrimTable, build_schedule
from .metrics import ScenarioResult, compute_metrics
from .phases import PHASE_COLUMN, REF_PREFIX
from .plan import Plan, plan
from .settings import PROGRESS_AFTER, FlightError, Scenario
from .validation import speed_needed, validate

REF_VARIABLES = ("pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "roll", "pitch", "yaw", "airspeed")
REF_COLUMNS = tuple(REF_PREFIX + v for v in REF_VARIABLES)
RESULT_COLUMNS = ("time", *RECORD_DEFAULT, PHASE_COLUMN, *REF_COLUMNS)
RESULT_DTYPE = np.dtype([(c, float) for c in RESULT_COLUMNS])
ON_ROWS_PERIOD = 0.1  # s of simulated time between calls of on_rows
RowsHook = Callable[[np.ndarray], object]


def reference_euler(q: np.ndarray, heading: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) of the reference attitude ``q`` by the FMU's formulas; at
    pitch +-90 deg, where they leave roll and yaw undefined, roll 0 and yaw = the controller's heading."""
    w, x, y, z = (float(c) for c in q / np.linalg.norm(q))
    sp = min(max(2.0 * (w * y - z * x), -1.0), 1.0)
    r00, r10 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (w * z + x * y)
    if math.hypot(r00, r10) < 1e-9:
        return 0.0, math.asin(sp), math.atan2(math.sin(heading), math.cos(heading))
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)), math.asin(sp), math.atan2(r10, r00)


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
        on_validated: Callable[[], None] | None = None, on_rows: RowsHook | None = None) -> ScenarioResult:
    """Validate, design the controller, fly the scenario through the FMU.

    ``params``: extra overrides for the simulated vehicle (over the file's [parameters]).
    ``design_params``: overrides for the vehicle the controller is designed on (default: the
    simulated one); robustness studies design on the nominal vehicle and fly a perturbed one.
    ``on_validated`` is called once validation passed (before any FMU instance exists).
    ``on_rows(rows)`` is called during the flight with the rows recorded since its previous call
    (about every 0.1 s of simulated time, and once at the end; see the module doc).
    """
    p_sim, p_des, table, pl = prepare(sc, params, design_params)
    if on_validated is not None:
        on_validated()
    unpacked, owns = _resolve_fmu(fmu)
    try:
        result = _fly(sc, unpacked, p_sim, scenario_controller(sc, unpacked, p_des, table, pl), pl, progress, on_rows)
    finally:
        if owns:
            unpacked.close()
    return ScenarioResult(scenario=sc, result=result, plan=pl, metrics=compute_metrics(sc, result, pl, p_sim),
                          params=p_sim)


def prepare(sc: Scenario, params: Mapping[str, object] | None = None,
            design_params: Mapping[str, object] | None = None) -> tuple[Params, Params, TrimTable, Plan]:
    """Validation and plan: (simulated vehicle, design vehicle, the design vehicle's trim table, the
    plan); ScenarioError before any FMU exists."""
    p_sim, table_sim = validate(sc, params)
    if design_params is None:
        p_des, table = p_sim, table_sim
    else:
        p_des, table = validate(sc, design_params)
    return p_sim, p_des, table, plan(sc, table, p_sim)


def scenario_controller(sc: Scenario, fmu: Unpacked, p_des: Params, table: TrimTable, pl: Plan) -> Controller:
    """The controller for a prepared scenario: one schedule through the FMU's linearisations up to the
    plan's fastest speed + 2 m/s (at most the trim table's)."""
    try:
        need = speed_needed(sc, pl)
        schedule = build_schedule(fmu, p_des, min(need + 2.0, float(table.V[-1])), table=table, v_required=need)
    except ControlDesignError as e:
        raise FlightError(f"controller design failed: {e}") from None
    except FMUError as e:
        raise FlightError(f"FMI call failed while linearising the FMU: {e}") from None
    return Controller(schedule, p_des, heading=sc.controller)


def start_parameters(params: Mapping[str, object], pl: Plan) -> dict[str, object]:
    """The TailSitter's start values for a flight: every parameter of the simulated vehicle (the
    actuator dynamics, the ground ... as the scenario sets them), the initial state from the plan."""
    init = initial_parameters(pl.start, np.zeros(12))
    init.update(pos_n0=float(pl.pos[0, 0]), pos_e0=float(pl.pos[0, 1]), pos_d0=float(pl.pos[0, 2]),
                yaw0=float(pl.yaw[0]))
    out: dict[str, object] = {k: v for k, v in params.items() if k not in INITIAL_STATE_PARAMETERS}
    out.update(init)
    return out


def _fly(sc: Scenario, fmu: Unpacked, params: Params, ctl: Controller, pl: Plan, progress: bool,
         on_rows: RowsHook | None = None) -> np.ndarray:
    dt = sc.step
    n = pl.t.size - 1
    sim_params = start_parameters(params, pl)
    record = list(RECORD_DEFAULT)
    out = np.zeros(n + 1, dtype=RESULT_DTYPE)
    nrec = 1 + len(record)
    flat = out.view((float, len(RESULT_COLUMNS)))
    flat[:, nrec] = pl.phase
    flat[:, nrec + 1:nrec + 4] = pl.pos
    flat[:, nrec + 4:nrec + 7] = pl.vel
    sent, sent_t = 0, float(pl.t[0])
    inputs = ["omega1", "omega2", "delta1", "delta2", "wind_n", "wind_e", "wind_d"]
    bar = None
    t = 0.0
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
                flat[k, nrec + 1:] = np.nan  # no setpoint once the propellers are cut
            else:
                u = ctl(y, pl.reference(k), dt)
                flat[k, nrec + 7:nrec + 10] = reference_euler(ctl.q_ref, ctl.last["yaw_ref"])
                flat[k, nrec + 10] = ctl.last["V_sched"]
            inst._call(inst.slave.setReal, vr_in, [*u.tolist(), *pl.wind[k].tolist()])
            flat[k, 0] = t
            flat[k, 1:nrec] = inst.get(record)
            if on_rows is not None and (k == n or t >= sent_t + ON_ROWS_PERIOD - 1e-9):
                on_rows(out[sent:k + 1])
                sent, sent_t = k + 1, t
            if k < n:
                inst.time = t
                inst.step(dt)
            if bar is not None:
                bar.update(1)
    except FMUError as e:
        raise FlightError(f"FMI call failed at t = {t:.3f} s: {e}") from None
    finally:
        if bar is not None:
            bar.close()
        inst.close()
    return out
