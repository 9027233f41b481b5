"""Flying a scenario through the controller FMU: the same design as ``flight/runner.py`` (validation,
plan, gain schedule on the FMU's linearisations), written into the controller's data file
(``controller_export``), then the TailSitter FMU and the controller FMU co-simulated by a master
(``masters``: compiled C by default, Python as the fallback).  The result has the runner's columns
and metrics; with the same design the trajectories equal the Python controller's to round-off
(tests/test_closed_loop.py; docs/controller_fmu.md).

``run(sc)`` is ``runner.run(sc)`` with the law in C: ``scenarios.run`` stays the Python reference.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..controller_variables import DATA_FILE, OBSERVED
from ..parameters import Params
from ..simulation import RECORD_DEFAULT, FMUError, Unpacked, unpack
from ..variables import BY_NAME
from .control import Controller, TrimTable
from .controller_export import controller_data, profile
from .masters import Loop, run_c, run_python
from .metrics import ScenarioResult, compute_metrics
from .plan import Plan
from .runner import REF_COLUMNS, RESULT_COLUMNS, RESULT_DTYPE, prepare, scenario_controller, start_parameters
from .settings import FlightError, Scenario

CONTROLLER = "TailSitterController"
MASTERS = ("auto", "c", "python")
# The controller outputs that fill the ref_* columns (REF_COLUMNS order).
CTL_RECORD = ("ref_pos_n", "ref_pos_e", "ref_pos_d", "ref_vel_n", "ref_vel_e", "ref_vel_d", "ref_roll", "ref_pitch",
              "ref_yaw", "ref_airspeed")
assert tuple("ref_" + c[4:] for c in CTL_RECORD) == REF_COLUMNS


@dataclass
class Design:
    """What flies one scenario: the vehicles, the plan and the Python controller of the runner."""

    scenario: Scenario
    params: Params          # the simulated vehicle
    design_params: Params   # the vehicle the controller is designed on
    plan: Plan
    controller: Controller

    def data(self, plant_guid: str = "") -> bytes:
        """The controller FMU's data file: this design with the scenario's plan as profile 1."""
        return controller_data(self.controller, [profile(self.scenario, self.plan, self.params)], plant_guid=plant_guid,
                               description=f"scenario {self.scenario.source}")


def design(sc: Scenario, fmu: Unpacked, prepared: tuple[Params, Params, TrimTable, Plan]) -> Design:
    """The runner's controller design (the same calls) for a scenario ``prepare``d."""
    p_sim, p_des, table, pl = prepared
    return Design(sc, p_sim, p_des, pl, scenario_controller(sc, fmu, p_des, table, pl))


_LOCAL = threading.local()


def _resource_dir() -> Path:
    """This thread's resource directory for the per-run data file (made once, removed at exit)."""
    d = getattr(_LOCAL, "dir", None)
    if d is None or not d.is_dir():
        shm = Path("/dev/shm")   # memory, where there is such a file system (Linux): no disk per run
        base = str(shm) if shm.is_dir() and os.access(shm, os.W_OK) else None
        d = _LOCAL.dir = Path(tempfile.mkdtemp(prefix="tailsitter-controller-", dir=base))
        atexit.register(shutil.rmtree, d, True)
    return d


def loop_library() -> Path | None:
    """The compiled master for this platform, if there is one (see ``fmu.loop_library``)."""
    from ..fmu import loop_library as find

    return find()


def _resolve(fmu: str | Path | Unpacked | None, name: str, plant: Unpacked | None = None) -> tuple[Unpacked, bool]:
    if isinstance(fmu, Unpacked):
        return fmu, False
    from ..fmu import FMUNotFound, controller_for, default_fmu

    try:
        if fmu is not None:
            path = Path(fmu)
        elif name == CONTROLLER:   # the controller beside the plant FMU, else the default one
            path = controller_for(plant.path if plant is not None else None)
        else:
            path = default_fmu(name)
    except FMUNotFound as e:
        raise FlightError(str(e)) from None
    return unpack(path), True


def fly(d: Design, plant: Unpacked, controller: Unpacked, master: str = "auto") -> np.ndarray:
    """The result array (RESULT_DTYPE) of flying design ``d`` through both FMUs."""
    if master not in MASTERS:
        raise ValueError(f"master {master!r}: use one of {', '.join(MASTERS)}")
    sc, pl = d.scenario, d.plan
    n = pl.t.size - 1
    sim = start_parameters(d.params, pl)
    real = {k: float(v) for k, v in sim.items() if BY_NAME[k].type == "Real"}
    ints = {k: int(v) for k, v in sim.items() if BY_NAME[k].type == "Integer"}
    out = np.zeros(n + 1, dtype=RESULT_DTYPE)
    flat = out.view((float, len(RESULT_COLUMNS)))
    nrec = 1 + len(RECORD_DEFAULT)
    tmp = _resource_dir()
    try:
        (tmp / DATA_FILE).write_bytes(d.data(plant.guid))   # read once, at the controller's instantiation
        loop = Loop(plant=plant, plant_real=real, plant_int=ints, controller=controller, resources=tmp,
                    ctl_int={"profile": 1}, t0=0.0, h=sc.step, n_steps=n, observed=OBSERVED, wind=pl.wind,
                    record=RECORD_DEFAULT, ctl_record=CTL_RECORD, rows=flat, rec_col=1, ctl_col=nrec + 1)
        lib = loop_library() if master in ("auto", "c") else None
        if master == "c" and lib is None:
            raise FlightError("no compiled closed-loop master for this platform (build.py builds dist/loop/); "
                              "use master = 'python'")
        try:
            if lib is not None:
                run_c(loop, lib)
            else:
                run_python(loop)
        except FMUError as e:
            raise FlightError(f"FMI call failed: {e}") from None
    finally:
        (tmp / DATA_FILE).unlink(missing_ok=True)
    flat[:, 0] = pl.t
    flat[:, nrec] = pl.phase
    flat[pl.cut, nrec + 1:] = np.nan   # no setpoint once the propellers are cut (as the runner)
    if not np.all(np.isfinite(flat[:, 1:nrec])):
        k = int(np.flatnonzero(~np.all(np.isfinite(flat[:, 1:nrec]), axis=1))[0])
        raise FlightError(f"the state became non-finite at t = {pl.t[k]:.3f} s")
    return out


def run(sc: Scenario, fmu: str | Path | Unpacked | None = None, controller: str | Path | Unpacked | None = None,
        params: Mapping[str, object] | None = None, design_params: Mapping[str, object] | None = None,
        master: str = "auto", on_validated: Callable[[], None] | None = None) -> ScenarioResult:
    """``runner.run`` with the law in the controller FMU (each FMU by default ``fmu.default_fmu``)."""
    prepared = prepare(sc, params, design_params)
    if on_validated is not None:
        on_validated()
    plant, owns_plant = _resolve(fmu, "TailSitter")
    try:
        d = design(sc, plant, prepared)
        ctl, owns_ctl = _resolve(controller, CONTROLLER, plant)
        try:
            result = fly(d, plant, ctl, master)
        finally:
            if owns_ctl:
                ctl.close()
    finally:
        if owns_plant:
            plant.close()
    return ScenarioResult(scenario=sc, result=result, plan=d.plan,
                          metrics=compute_metrics(sc, result, d.plan, d.params), params=d.params)
