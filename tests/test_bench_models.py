"""The benchmark's numpy model (bench/numpy_model.py) is the FMU's model, so that the speed ratio
of bench/scipy_bench.py compares like with like.

* wrench: the FMU's force and moment outputs at a state equal the numpy wrench to 1e-12 relative
  (several states, all terms active: airspeed, rates, wind, elevons, differential thrust);
* trajectories: 3 s of flight from the same initial state with the same constant inputs, the FMU
  (adaptive solver, tolerance 1e-10, 0.1 s communication steps) and numpy + solve_ivp (RK45,
  rtol = atol = 1e-10) agree to max_i |x_i - x_fmu,i| / max(|x_fmu,i|, 1) < 1e-6 at every 0.1 s.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.numpy_model import NumpyModel, initial_state, simulate  # noqa: E402
from tailsitter_fmu.parameters import default_parameters, hover_omega  # noqa: E402
from tailsitter_fmu.simulation import Instance  # noqa: E402

STATE = ("pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z")
WRENCH = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")
TRAJ_TOL = 1e-6

CASES = {
    "hover_offset": dict(init=dict(pitch0=math.radians(80), u0=1.0, w0=-0.5, q0=0.2),
                         inputs=(-1.02, 1.0, 0.05, 0.05), wind=(0.0, 0.0, 0.0)),
    "cruise_asym": dict(init=dict(pitch0=math.radians(15), roll0=0.1, yaw0=0.4, u0=8.0, v0=0.5, w0=0.8,
                                  p0=0.3, q0=-0.2, r0=0.1),
                        inputs=(-0.8, 0.85, 0.12, -0.04), wind=(1.5, -0.7, 0.2)),
    "backwards_wind": dict(init=dict(pitch0=math.radians(120), u0=-2.0, w0=3.0, r0=-0.4),
                           inputs=(-0.95, 0.9, -0.2, 0.3), wind=(-3.0, 2.0, 0.0)),
}


def _setup(case: dict) -> tuple[dict, np.ndarray, dict]:
    p = default_parameters()
    p.update(case["init"])
    wh = hover_omega(p)
    u = np.array([case["inputs"][0] * wh, case["inputs"][1] * wh, case["inputs"][2], case["inputs"][3]])
    inputs = dict(omega1=u[0], omega2=u[1], delta1=u[2], delta2=u[3],
                  wind_n=case["wind"][0], wind_e=case["wind"][1], wind_d=case["wind"][2])
    return p, u, inputs


@pytest.mark.parametrize("name", sorted(CASES))
def test_wrench_matches_fmu(unpacked, name: str) -> None:
    case = CASES[name]
    p, u, inputs = _setup(case)
    inst = Instance(unpacked, params=case["init"])
    try:
        inst.set(**inputs)
        fmu = inst.get(WRENCH)
        x_fmu = inst.get(STATE)
    finally:
        inst.close()
    model = NumpyModel(p)
    x0 = initial_state(p)
    np.testing.assert_allclose(x0, x_fmu, rtol=0, atol=1e-15)
    F, M, _ = model.wrench(x0, model.saturate(u), np.array(case["wind"]))
    ours = np.concatenate([F, M])
    scale = np.abs(fmu).max()
    assert np.abs(ours - fmu).max() <= 1e-12 * scale, (ours, fmu)


@pytest.mark.parametrize("name", sorted(CASES))
def test_trajectory_matches_fmu(unpacked, name: str) -> None:
    case = CASES[name]
    p, u, inputs = _setup(case)
    t_end, h, tol = 3.0, 0.1, 1e-10
    n = int(round(t_end / h))
    inst = Instance(unpacked, params=case["init"], tolerance=tol)
    try:
        inst.set(**inputs)
        xs = [inst.get(STATE)]
        for _ in range(n):
            inst.step(h)
            xs.append(inst.get(STATE))
    finally:
        inst.close()
    x_fmu = np.array(xs)
    model = NumpyModel(p)
    t_eval = np.linspace(0.0, t_end, n + 1)
    sol = simulate(model, initial_state(p), u, t_end, tol, wind=case["wind"], t_eval=t_eval)
    assert sol.success, sol.message
    x_np = sol.y.T
    # the FMU renormalises its quaternion after each step; compare the unit quaternion of both
    x_np[:, 9:13] /= np.linalg.norm(x_np[:, 9:13], axis=1, keepdims=True)
    err = np.abs(x_np - x_fmu) / np.maximum(np.abs(x_fmu), 1.0)
    assert err.max() < TRAJ_TOL, f"max relative disagreement {err.max():.3g} at t = {t_eval[err.max(axis=1).argmax()]}"
    # the flight is not trivial: the state moved
    assert np.abs(x_fmu[-1] - x_fmu[0]).max() > 0.5
