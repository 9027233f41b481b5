"""The integrators inside the FMU: convergence, tolerance, exact communication points, RK4 mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import Instance, simulate

P = default_parameters()
WH = hover_omega(P)
STATE = ["pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z"]


def manoeuvre(t: float, _: dict) -> dict:
    """A busy flight: pitching over from hover with differential thrust and elevons."""
    return dict(omega1=-WH * (1.05 + 0.05 * math.sin(2 * t)), omega2=WH * (1.05 - 0.04 * math.sin(3 * t)),
                delta1=-0.1 + 0.15 * math.sin(1.5 * t), delta2=-0.1 + 0.1 * math.cos(t), wind_n=1.0)


def run(tol: float | None, step: float = 0.05, stop: float = 3.0, **params) -> np.ndarray:
    return simulate(FMU_HOLDER["u"], stop, step, params=params, inputs=manoeuvre, record=STATE, tolerance=tol)


FMU_HOLDER: dict = {}


@pytest.fixture(autouse=True)
def _fmu(unpacked):
    FMU_HOLDER["u"] = unpacked


def err(a: np.ndarray, b: np.ndarray) -> float:
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in STATE)


def test_adaptive_solver_converges_as_tolerance_shrinks() -> None:
    ref = run(1e-12, max_step=0.002)
    assert np.max(np.abs(ref["pos_n"])) > 1.0, "the reference flight must go somewhere"
    # max_step as large as the communication step, so that the tolerance alone sets the steps
    errors = [err(run(tol, max_step=0.05), ref) for tol in (1e-3, 1e-5, 1e-7, 1e-9)]
    assert all(e2 < e1 for e1, e2 in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-6
    # the error follows the tolerance (within a couple of decades): the tolerance is honoured
    assert errors[0] < 1e-1 and errors[2] < 1e-4


def test_default_tolerance_parameter_is_used_without_setup_tolerance() -> None:
    ref = run(1e-12, max_step=0.002)
    loose = err(run(None, default_tolerance=1e-3, max_step=0.05), ref)
    tight = err(run(None, default_tolerance=1e-9, max_step=0.05), ref)
    assert tight < 1e-2 * loose


def test_rk4_fixed_step_converges_at_fourth_order() -> None:
    ref = run(1e-12, max_step=0.002)
    e = [err(run(None, solver=1, fixed_step=h), ref) for h in (0.01, 0.005, 0.0025)]
    orders = [math.log2(e[0] / e[1]), math.log2(e[1] / e[2])]
    assert min(orders) > 3.5, (e, orders)   # 4 for a 4th-order method
    assert e[2] < 1e-6


def test_rk4_is_deterministic_and_independent_of_tolerance() -> None:
    a = run(1e-3, solver=1, fixed_step=0.01)
    b = run(1e-9, solver=1, fixed_step=0.01)
    for n in STATE:
        assert np.array_equal(a[n], b[n])


def test_variable_communication_steps_land_on_every_point(unpacked) -> None:
    """Uneven communication steps, each landing exactly: same trajectory as a uniform grid."""
    inst = Instance(unpacked, tolerance=1e-10, params=dict(pitch0=1.0, u0=4.0))
    steps = [0.013, 0.5, 0.001, 0.2, 0.286]   # sums to exactly 1.0 s
    try:
        inst.set(omega1=-WH, omega2=WH, delta1=-0.2, delta2=-0.2)
        for h in steps:
            inst.step(h)
        assert inst.slave.getRealStatus(2) == pytest.approx(1.0, abs=1e-15)  # fmi2LastSuccessfulTime
        x_uneven = inst.get(STATE)
    finally:
        inst.close()
    r = simulate(unpacked, 1.0, 0.001, params=dict(pitch0=1.0, u0=4.0), tolerance=1e-10, record=STATE,
                 inputs=dict(omega1=-WH, omega2=WH, delta1=-0.2, delta2=-0.2))
    np.testing.assert_allclose(x_uneven, [r[n][-1] for n in STATE], atol=1e-7)


def test_quaternion_stays_unit_norm_over_a_long_tumble(unpacked) -> None:
    r = simulate(unpacked, 60.0, 0.1, params=dict(p0=8.0, q0=-5.0, r0=3.0, g=0.0, solver=1, fixed_step=0.01),
                 record=["quat_w", "quat_x", "quat_y", "quat_z"])
    n = np.sqrt(r["quat_w"] ** 2 + r["quat_x"] ** 2 + r["quat_y"] ** 2 + r["quat_z"] ** 2)
    assert np.max(np.abs(n - 1.0)) < 1e-12
