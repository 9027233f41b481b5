"""Actuator dynamics (actuator_dynamics = 1): first-order lags of the propeller speeds and elevon
deflections, the elevon rate limit, the commanded and actual outputs, the propeller spin-up torque; and
how the integrators (RK4, DOPRI5, an ME importer's CVode) converge through the rate limit's kink.

The analytic responses: a step D of the command from rest gives D (1 - exp(-t/tau)); with the rate
limit R active (D / tau > R) the deflection first ramps at R until (D - x)/tau = R, at
t1 = (D - R tau) / R, then approaches D as D - R tau exp(-(t - t1)/tau): C1, with a jump of the second
derivative at t1."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import Instance, simulate

P = default_parameters()
WH = hover_omega(P)
TAU_W, TAU_D, RATE = P["tau_omega"], P["tau_delta"], P["delta_rate_max"]
ON = {"actuator_dynamics": 1, "g": 0.0}   # (no gravity: the airframe stays put while the actuators move)


def lag(D: float, t: np.ndarray, tau: float, rate: float = math.inf) -> np.ndarray:
    """The response of the rate-limited lag to a step D from 0 at t = 0 (0 before)."""
    t = np.asarray(t, dtype=float)
    if abs(D) / tau <= rate:
        return np.where(t < 0, 0.0, D * -np.expm1(-np.maximum(t, 0.0) / tau))
    s = math.copysign(1.0, D)
    t1 = (abs(D) - rate * tau) / rate
    return np.where(t < 0, 0.0, np.where(t < t1, s * rate * t, D - s * rate * tau * np.exp(-(t - t1) / tau)))


def step(unpacked, inputs: dict, stop: float = 0.25, **params) -> np.ndarray:
    """Inputs set after initialisation (the lag states start at rest at the initial inputs, 0), 1 ms
    communication steps, tight tolerance."""
    rec = ["omega1_act", "omega2_act", "delta1_act", "delta2_act", "omega2_cmd", "delta1_cmd", "lag_omega2",
           "lag_delta1", "thrust2", "der(lag_delta1)"]
    return simulate(unpacked, stop, 0.001, params={**ON, **params}, inputs=inputs, record=rec, tolerance=1e-11)


def test_propeller_step_is_the_first_order_response(unpacked) -> None:
    r = step(unpacked, {"omega2": 0.9 * WH})
    t = r["time"]
    want = lag(0.9 * WH, t, TAU_W)
    err = np.max(np.abs(r["omega2_act"] - want)) / (0.9 * WH)
    assert err < 1e-9, err
    assert r["omega2_act"][0] == 0.0 and r["omega2_cmd"][0] == pytest.approx(0.9 * WH)
    k = int(round(TAU_W / 0.001))
    assert r["omega2_act"][k] == pytest.approx(0.9 * WH * (1 - math.exp(-1.0)), rel=1e-9)   # 63 % at t = tau
    assert np.array_equal(r["omega2_act"], r["lag_omega2"])
    np.testing.assert_allclose(r["thrust2"], P["kf"] * r["omega2_act"] ** 2, rtol=1e-15)    # the airframe sees it


def test_elevon_step_below_the_rate_limit_is_the_first_order_response(unpacked) -> None:
    D = 0.05   # D / tau = 2.5 rad/s < 6 rad/s
    r = step(unpacked, {"delta1": D})
    err = np.max(np.abs(r["delta1_act"] - lag(D, r["time"], TAU_D))) / D
    assert err < 1e-9, err


@pytest.mark.parametrize("D", [0.4, -0.45])
def test_a_large_elevon_step_is_a_rate_limited_ramp_then_the_lag(D, unpacked) -> None:
    r = step(unpacked, {"delta1": D})
    t = r["time"]
    t1 = (abs(D) - RATE * TAU_D) / RATE
    ramp = (t > 0) & (t < t1 - 0.002)
    np.testing.assert_allclose(r["der(lag_delta1)"][ramp], math.copysign(RATE, D), rtol=0, atol=0)  # exactly R
    err = np.max(np.abs(r["delta1_act"] - lag(D, t, TAU_D, RATE))) / abs(D)
    assert err < 1e-7, err


def test_commands_beyond_the_limits_are_saturated_before_the_lag(unpacked) -> None:
    r = step(unpacked, {"omega2": 2000.0, "delta1": -3.0}, stop=0.3)
    assert r["omega2_cmd"][0] == P["omega_max"] and r["delta1_cmd"][0] == -P["delta_max"]
    assert np.max(np.abs(r["omega2_act"])) <= P["omega_max"] and np.min(r["delta1_act"]) >= -P["delta_max"]
    assert r["omega2_act"][-1] == pytest.approx(P["omega_max"], rel=1e-3)


def test_with_the_dynamics_off_the_actual_values_are_the_commands(unpacked) -> None:
    r = simulate(unpacked, 0.1, 0.01, params={"g": 0.0}, inputs=dict(omega1=-500.0, omega2=900.0, delta1=0.7,
                 delta2=-0.2), record=["omega1_act", "omega2_act", "delta1_act", "delta2_act", "omega2_cmd",
                                       "delta1_cmd", "lag_omega1", "lag_delta1", "der(lag_omega1)", "der(lag_delta1)"])
    assert np.all(r["omega1_act"] == -500.0) and np.all(r["omega2_act"] == P["omega_max"])
    assert np.all(r["delta1_act"] == P["delta_max"]) and np.all(r["delta2_act"] == -0.2)
    assert np.array_equal(r["omega2_cmd"], r["omega2_act"]) and np.array_equal(r["delta1_cmd"], r["delta1_act"])
    # the lag states are held (at the inputs of the initialisation: 0) with derivative exactly 0
    assert np.all(r["lag_omega1"] == 0.0) and np.all(r["lag_delta1"] == 0.0)
    assert np.all(r["der(lag_omega1)"] == 0.0) and np.all(r["der(lag_delta1)"] == 0.0)


def test_a_propeller_spinning_up_pushes_back_on_the_airframe(unpacked) -> None:
    """M_x at hover (no rates, no elevon): the reaction torques -km w|w| of Eq. 94 plus -Jpx dw_i/dt of
    the propellers' angular momentum Jpx (P + w_i) (Eq. 85): the second only with the lags."""
    inst = Instance(unpacked, params={**ON, "omega1": -WH, "omega2": WH}, tolerance=1e-10)
    try:
        inst.set(omega2=1.1 * WH)   # at rest, the lag states at the old speeds: only the torques act
        w1, w2, d1, d2, mx = inst.get(["omega1_act", "omega2_act", "der(lag_omega1)", "der(lag_omega2)", "M_x"])
    finally:
        inst.close()
    assert d2 == pytest.approx(0.1 * WH / TAU_W, rel=1e-12) and d1 == 0.0 and w2 == WH
    spin_up = -P["Jpx"] * (d1 + d2)
    assert mx == pytest.approx(-P["km"] * (w1 * abs(w1) + w2 * abs(w2)) + spin_up, rel=1e-6)
    assert abs(spin_up) > 1e-3 * abs(mx)


# --- the integrators and the rate limit --------------------------------------------------------------

def rk4_errors(unpacked, D: float, steps=(0.002, 0.001, 0.0005, 0.00025)) -> list[float]:
    out = []
    for h in steps:
        r = simulate(unpacked, 0.2, 0.01, params={**ON, "solver": 1, "fixed_step": h}, inputs={"delta1": D},
                     record=["lag_delta1"])
        out.append(float(np.max(np.abs(r["lag_delta1"] - lag(D, r["time"], TAU_D, RATE)))))
    return out


def test_rk4_is_fourth_order_without_the_rate_limit_and_third_order_through_it(unpacked) -> None:
    """The kink of the rate limit (a jump of the second derivative at t1, inside an RK4 step) costs one
    order: the local error of that one step is O(h^3), and it is the global error."""
    smooth, kinked = rk4_errors(unpacked, 0.05), rk4_errors(unpacked, 0.4)
    o_smooth = [math.log2(a / b) for a, b in zip(smooth, smooth[1:])]
    o_kinked = [math.log2(a / b) for a, b in zip(kinked, kinked[1:])]
    assert min(o_smooth) > 3.8, (smooth, o_smooth)
    assert all(2.5 < o < 3.5 for o in o_kinked), (kinked, o_kinked)
    assert kinked[-1] < 1e-8   # still converges


def test_dopri5_converges_through_the_rate_limit_as_the_tolerance_shrinks(unpacked) -> None:
    """The error estimate sees the kink: the step shrinks there, and the error follows the tolerance."""
    errors = []
    for tol in (1e-5, 1e-7, 1e-9, 1e-11):
        r = simulate(unpacked, 0.2, 0.01, params={**ON, "max_step": 0.01}, inputs={"delta1": 0.4}, record=["lag_delta1"],
                     tolerance=tol)
        errors.append(float(np.max(np.abs(r["lag_delta1"] - lag(0.4, r["time"], TAU_D, RATE)))))
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-8 and errors[0] < 1e-3


@pytest.mark.parametrize("D", [0.05, 0.4])
def test_cvode_on_the_model_exchange_interface_converges_with_and_without_the_rate_limit(D, fmu_path) -> None:
    """FMPy's CVode (BDF, error control, no event indicator for the kink) on the ME interface, with the
    step of the command at t = 0.05 s: the error against the analytic response follows the tolerance."""
    sig = np.array([(0.0, 0.0), (0.05, 0.0), (0.05, D), (0.3, D)], dtype=[("time", float), ("delta1", float)])
    errors = []
    for rtol in (1e-4, 1e-6, 1e-8):
        r = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=rtol,
                         stop_time=0.3, output_interval=0.005, start_values=ON, input=sig, output=["lag_delta1"])
        errors.append(float(np.max(np.abs(r["lag_delta1"] - lag(D, r["time"] - 0.05, TAU_D, RATE)))))
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 1e-6 * max(1.0, abs(D) / 0.05), errors
