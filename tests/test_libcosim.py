"""A second, independent importer: libcosim (PyPI libcosimpy, the Open Simulation Platform engine)
runs the same FMU and agrees with FMPy."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import simulate
from tailsitter_fmu.variables import BY_NAME

P = default_parameters()
WH = hover_omega(P)
INPUTS = dict(omega1=-WH * 1.03, omega2=WH * 1.01, delta1=-0.15, delta2=-0.05, wind_n=3.0, wind_e=-1.0)
PARAMS = dict(pitch0=1.3, u0=2.0, w0=0.5, q0=0.1, mass=0.45, solver=1, fixed_step=0.001)
NAMES = ["pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "pitch", "roll", "airspeed", "F_x", "M_y"]
STEP, STOP = 0.01, 2.0


def run_libcosim(fmu: Path) -> dict[str, np.ndarray]:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(int(round(STEP * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="tailsitter"))
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    for k, v in {**PARAMS, **INPUTS}.items():
        if BY_NAME[k].type == "Integer":
            ex.integer_initial_value(idx, BY_NAME[k].vr, int(v))
        else:
            ex.real_initial_value(idx, BY_NAME[k].vr, float(v))
    for n in NAMES:
        obs.start_time_series(idx, value_reference=BY_NAME[n].vr, variable_type=CosimVariableType.REAL)
    n_steps = int(round(STOP / STEP))
    assert ex.step(n_steps), "libcosim step failed"
    out = {}
    for n in NAMES:
        times, steps, values = obs.time_series_real_samples(idx, BY_NAME[n].vr, from_step=0, sample_count=n_steps + 1)
        out[n] = np.asarray(values, dtype=float)
        out["time"] = np.asarray(times, dtype=float) * 1e-9
    return out


def test_libcosim_agrees_with_fmpy(fmu_path: Path, unpacked) -> None:
    lc = run_libcosim(fmu_path)
    fp = simulate(unpacked, STOP, STEP, params=PARAMS, inputs=INPUTS, record=NAMES)
    assert len(lc["time"]) >= int(STOP / STEP)
    assert lc["time"][-1] >= STOP - STEP - 1e-9   # (libcosimpy trims one sample off the end)
    assert np.max(np.abs(fp["pos_n"])) > 0.5, "the flight must move for the comparison to mean anything"
    for n in NAMES:
        ref = np.interp(lc["time"], fp["time"], fp[n])
        scale = max(1.0, float(np.max(np.abs(fp[n]))))
        # identical binary, inputs and fixed-step solver: agreement to round-off
        assert np.max(np.abs(lc[n] - ref)) < 1e-9 * scale, n
