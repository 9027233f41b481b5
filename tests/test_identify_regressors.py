"""The identification's regressors are the FMU's wrench: the Python sum ``eta X_q beta + X_p beta +
g0`` (tailsitter_fmu/identify/regressors.py) reproduces the FMU's outputs F_x..M_z to round-off, at
rest in a wind (every wind-tunnel condition, odd geometry included) and along flights with body
rates (the rate columns of Phi, the gyroscopic and spin-up torques)."""

from __future__ import annotations

import numpy as np
import pytest

from tailsitter_fmu.identify.campaign import CONDITIONS, Campaign
from tailsitter_fmu.identify.flight_data import rotation
from tailsitter_fmu.identify.regressors import COEFFICIENTS, Flow, coefficients, depends_on, regressors, wrench
from tailsitter_fmu.identify.synthetic import fmu_wrench, standard_conditions
from tailsitter_fmu.parameters import hover_omega, with_overrides
from tailsitter_fmu.simulation import simulate

WRENCH = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")
# every term of the wrench non-zero: dry area, fore-aft and vertical arms, propeller offsets, Jpn
ODD = dict(Cd0=0.13, Cy0=0.17, Cla=5.7, ac_offset=-0.027, xi_f=0.29, xi_m=0.74, kf=4.9e-6, km=2.7e-7,
           phi_mw_p=0.31, phi_mw_q=0.22, phi_mw_r=0.27, phi=0.23, dry_area=0.02, a1_x=0.004, a1_z=0.002,
           a2_x=-0.003, a2_z=-0.002, p1_z=0.01, p2_x=0.028, Jpx=4e-6, Jpn=1.5e-6, Jxz=2e-4)
ROUND_OFF = 1e-13   # of each component's largest magnitude


def _rel_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.max(np.abs(a - b), axis=0) / np.maximum(np.max(np.abs(b), axis=0), 1e-300)


def test_wind_tunnel_conditions_reproduce_the_fmu_to_round_off(unpacked) -> None:
    p = with_overrides(None, ODD)
    rng = np.random.default_rng(7)
    n = 200
    random = np.column_stack([rng.uniform(0, 25, n), rng.uniform(-180, 180, n), rng.uniform(-90, 90, n),
                              rng.uniform(-850, 850, n), rng.uniform(-850, 850, n), rng.uniform(-0.5, 0.5, n),
                              rng.uniform(-0.5, 0.5, n)])
    cond = np.vstack([standard_conditions(), random])
    measured = fmu_wrench(unpacked, p, cond)
    camp = Campaign("test", cond, measured, np.arange(cond.shape[0]))
    err = _rel_error(wrench(camp.flow(), p), measured)
    assert np.all(err < ROUND_OFF), dict(zip(WRENCH, err))
    # negative control: a change of one lifted coefficient by 1e-9 of itself is seen
    p2 = dict(p, xi_m=p["xi_m"] * (1 + 1e-9))
    assert np.max(_rel_error(wrench(camp.flow(), p2), measured)) > 100 * ROUND_OFF


def _flight_columns(result: np.ndarray, shift_inputs: bool) -> tuple[Flow, np.ndarray]:
    """The flow of a simulate() result and its recorded wrench.  simulate() records a row's outputs
    before it sets that row's inputs: the outputs of row k saw the inputs (and wind) of row k-1,
    which the *_act outputs show for the actuators."""
    r = result[1:]
    prev = result[:-1] if shift_inputs else result[1:]
    R = rotation(np.stack([r["quat_w"], r["quat_x"], r["quat_y"], r["quat_z"]], axis=1))
    vb = np.stack([r["u"], r["v"], r["w"]], axis=1)
    wind = np.stack([prev["wind_n"], prev["wind_e"], prev["wind_d"]], axis=1)
    va = vb - np.einsum("kji,kj->ki", R, wind)
    om = np.stack([r["p"], r["q"], r["r"]], axis=1)
    prop = np.stack([r["omega1_act"], r["omega2_act"]], axis=1)
    delta = np.stack([r["delta1_act"], r["delta2_act"]], axis=1)
    rate = (np.stack([r["der(lag_omega1)"], r["der(lag_omega2)"]], axis=1)
            if "der(lag_omega1)" in r.dtype.names else None)
    return Flow(va, om, prop, delta, rate), np.stack([r[n] for n in WRENCH], axis=1)


def _tumble_inputs(p):
    wh = hover_omega(p)

    def inputs(t, y):
        return dict(omega1=-wh * (1.05 + 0.2 * np.sin(3.1 * t)), omega2=wh * (0.9 + 0.25 * np.sin(4.7 * t + 1)),
                    delta1=0.3 * np.sin(5.3 * t), delta2=-0.25 * np.cos(2.9 * t),
                    wind_n=3.0 * np.sin(1.3 * t), wind_e=-2.0 + np.cos(2.2 * t), wind_d=0.7 * np.sin(3.7 * t))
    return inputs


@pytest.mark.parametrize("dynamics", [0, 1])
def test_a_tumbling_flight_reproduces_the_fmu_to_round_off(unpacked, dynamics: int) -> None:
    """Rates, sideslip, both spin directions, wind and elevons moving: every column of X_q, X_p, g0.
    With the actuator lags on, the propellers' spin-up torque -Jpx d(omega_i)/dt (from der(lag_omega_i))."""
    given = dict(ODD, actuator_dynamics=dynamics, pitch0=1.2, roll0=0.3, u0=4.0, v0=-1.0, w0=1.5, p0=1.5, q0=-1.2,
                 r0=0.9)
    p = with_overrides(None, given)
    record = WRENCH + ("u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z", "omega1_act",
                       "omega2_act", "delta1_act", "delta2_act", "wind_n", "wind_e", "wind_d")
    if dynamics:
        record += ("der(lag_omega1)", "der(lag_omega2)")
    res = simulate(unpacked, 1.5, 0.01, params=given, inputs=_tumble_inputs(p), record=record)
    flow, measured = _flight_columns(res, shift_inputs=True)
    assert np.max(np.abs(flow.omega)) > 1.0 and np.max(np.abs(flow.va[:, 1])) > 1.0
    err = _rel_error(wrench(flow, p), measured)
    assert np.all(err < ROUND_OFF), dict(zip(WRENCH, err))
    # negative control: the damping and phi enter; the inputs' alignment matters
    assert np.max(_rel_error(wrench(flow, dict(p, phi_mw_p=p["phi_mw_p"] * (1 + 1e-8))), measured)) > 100 * ROUND_OFF
    flow_bad, _ = _flight_columns(res, shift_inputs=False)
    assert np.max(_rel_error(wrench(flow_bad, p), measured)) > 1e-4


def test_the_wrench_is_affine_in_each_parameter_but_phi() -> None:
    """The claim the solver relies on (lsq.py: one Gauss-Newton step for an affine parameter): for every
    parameter but phi, the wrench at theta + s e_k is exactly linear in s; phi is not."""
    p = with_overrides(None, ODD)
    rng = np.random.default_rng(3)
    n = 50
    flow = Flow(rng.normal(0, 8, (n, 3)), rng.normal(0, 2, (n, 3)), rng.uniform(-800, 800, (n, 2)),
                rng.uniform(-0.5, 0.5, (n, 2)))
    reg = regressors(flow, p)
    for name in ("Cd0", "Cy0", "Cla", "ac_offset", "xi_f", "xi_m", "kf", "km", "phi_mw_p", "phi_mw_q", "phi_mw_r"):
        w = [reg.wrench(coefficients(dict(p, **{name: p[name] + s})), p["phi"]) for s in (0.0, 0.5, 1.0)]
        second = w[2] - 2 * w[1] + w[0]
        assert np.max(np.abs(second)) <= 1e-12 * np.max(np.abs(w[2] - w[0])), name
    w = [reg.wrench(coefficients(p), p["phi"] + s) for s in (0.0, 0.5, 1.0)]
    assert np.max(np.abs(w[2] - 2 * w[1] + w[0])) > 1e-6 * np.max(np.abs(w[2] - w[0]))


def test_lifted_coefficients_name_their_factors() -> None:
    assert len(COEFFICIENTS) == len(set(COEFFICIENTS)) == coefficients(with_overrides(None, {})).size
    assert depends_on("kf*ac*phi33*xi_m") == {"kf", "ac_offset", "Cla", "Cd0", "xi_m"}
    assert depends_on("phi22") == {"Cy0"}
    assert set(CONDITIONS) == {"airspeed", "alpha_deg", "beta_deg", "omega1", "omega2", "delta1", "delta2"}
