"""One hour of simulated flight with the fixed-step RK4 solver (solver = 1, fixed_step = 2 ms,
communication step 0.1 s: 36 000 steps, 1.8 million RK4 substeps per run):

* exact hover equilibrium (pitch 90 deg, omega1 = -omega2 = hover speed, no wind): nothing moves
  beyond round-off, the quaternion stays unit to 1e-12;
* hover with a small symmetric (longitudinal) perturbation under gravity, props at hover speed: the
  open-loop vehicle departs from hover, but the outputs stay finite, speeds stay bounded (terminal
  velocity) and the quaternion unit;
* dissipation: g = 0, props off, initial translation and pitch rate: the kinetic energy
  1/2 m |v|^2 + 1/2 w.J w never increases over the hour (Theorem III.1: Phi positive definite makes
  the aerodynamics dissipative).

* one hour of closed-loop hover under the LQR (scenario `hover`, adaptive solver, 20 ms steps).

The figures are printed and written to test-artifacts/long_run.json (quoted in docs/hardening.md), the wall
time among them: a figure of this machine's speed, not a pass mark (bench/ measures speed)."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import Instance

P = default_parameters()
WH = hover_omega(P)
T_END, H, FIXED = 3600.0, 0.1, 0.002
NAMES = ["pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z", "pitch",
         "airspeed", "F_x", "M_y"]
IDX = {n: i for i, n in enumerate(NAMES)}
FIGURES: dict[str, dict] = {}


def fly(unpacked, params: dict, inputs: dict) -> tuple[np.ndarray, float]:
    inst = Instance(unpacked, params=dict(params, solver=1, fixed_step=FIXED))
    try:
        inst.set(**inputs)
        n = int(round(T_END / H))
        out = np.empty((n + 1, len(NAMES)))
        vr = [unpacked.vr[x] for x in NAMES]
        slave = inst.slave
        out[0] = slave.getReal(vr)
        t0 = time.perf_counter()
        for k in range(n):
            slave.doStep(k * H, H)
            out[k + 1] = slave.getReal(vr)
        return out, time.perf_counter() - t0
    finally:
        inst.close()


def quat_error(out: np.ndarray) -> float:
    q = out[:, IDX["quat_w"]:IDX["quat_z"] + 1]
    return float(np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)))


def kinetic_energy(out: np.ndarray, p: dict) -> np.ndarray:
    v2 = out[:, IDX["u"]] ** 2 + out[:, IDX["v"]] ** 2 + out[:, IDX["w"]] ** 2
    rot = p["Jxx"] * out[:, IDX["p"]] ** 2 + p["Jyy"] * out[:, IDX["q"]] ** 2 + p["Jzz"] * out[:, IDX["r"]] ** 2
    return 0.5 * p["mass"] * v2 + 0.5 * rot


def record(name: str, figures: dict, artifacts_dir) -> None:
    FIGURES[name] = figures
    print(f"{name}: {json.dumps(figures)}")
    (artifacts_dir / "long_run.json").write_text(json.dumps(FIGURES, indent=2) + "\n")


def test_one_hour_at_exact_hover_equilibrium(unpacked, artifacts_dir) -> None:
    out, wall = fly(unpacked, {}, dict(omega1=-WH, omega2=WH))
    assert np.isfinite(out).all()
    drift = {n: float(np.max(np.abs(out[:, IDX[n]]))) for n in NAMES[:9]}
    qerr = quat_error(out)
    pitch_err = float(np.max(np.abs(out[:, IDX["pitch"]] - math.pi / 2)))
    ke = kinetic_energy(out, P)
    record("hover_equilibrium", {"wall_s": round(wall, 2), "max_quat_norm_error": qerr, "max_abs": drift,
                                 "max_pitch_error_rad": pitch_err, "max_kinetic_energy_J": float(ke.max()),
                                 "F_x_minus_weight_N": float(np.max(np.abs(out[:, IDX["F_x"]] - P["mass"] * P["g"])))},
           artifacts_dir)
    assert qerr < 1e-12
    assert max(drift.values()) < 1e-6      # measured ~1.4e-8 m (pos_d) after one hour
    assert pitch_err < 1e-9
    assert ke.max() < 1e-12


def test_one_hour_after_a_small_symmetric_perturbation_stays_finite_and_bounded(unpacked, artifacts_dir) -> None:
    out, wall = fly(unpacked, dict(u0=0.01, pitch0=math.pi / 2 - 1e-3), dict(omega1=-WH, omega2=WH))
    assert np.isfinite(out).all()
    qerr = quat_error(out)
    speed = np.sqrt(out[:, IDX["u"]] ** 2 + out[:, IDX["v"]] ** 2 + out[:, IDX["w"]] ** 2)
    rates = np.abs(out[:, IDX["p"]:IDX["r"] + 1])
    lateral = float(np.max(np.abs(out[:, [IDX["pos_e"], IDX["v"], IDX["p"], IDX["r"]]])))
    record("hover_perturbed", {"wall_s": round(wall, 2), "max_quat_norm_error": qerr,
                               "max_speed_m_s": float(speed.max()), "final_speed_m_s": float(speed[-1]),
                               "max_rate_rad_s": float(rates.max()), "final_position_m": out[-1, :3].tolist(),
                               "max_lateral_asymmetry": lateral}, artifacts_dir)
    assert qerr < 1e-12
    assert speed.max() < 100.0          # bounded by drag: terminal velocity ~40 m/s
    assert rates.max() < 50.0
    assert lateral == 0.0               # a symmetric perturbation stays exactly in the symmetry plane


def test_one_hour_without_gravity_or_thrust_only_dissipates_kinetic_energy(unpacked, artifacts_dir) -> None:
    params = dict(g=0.0, u0=5.0, w0=2.0, q0=1.0)
    out, wall = fly(unpacked, params, dict(omega1=0.0, omega2=0.0))
    assert np.isfinite(out).all()
    ke = kinetic_energy(out, P)
    d = np.diff(ke)
    qerr = quat_error(out)
    record("dissipation", {"wall_s": round(wall, 2), "max_quat_norm_error": qerr, "kinetic_energy_start_J": float(ke[0]),
                           "kinetic_energy_end_J": float(ke[-1]), "largest_energy_increment_J": float(d.max()),
                           "increasing_steps": int((d > 0).sum())}, artifacts_dir)
    assert ke[0] == pytest.approx(0.5 * P["mass"] * 29.0 + 0.5 * P["Jyy"], rel=1e-12)
    assert np.all(d <= 0.0), f"energy increases at {np.flatnonzero(d > 0)[:5]} by up to {d.max()}"
    assert ke[-1] < 1e-3 * ke[0]
    assert qerr < 1e-12


def test_one_hour_of_closed_loop_hover_under_the_controller(unpacked, artifacts_dir) -> None:
    """One hour of the `hover` scenario (LQR through the FMU, 20 ms steps, the adaptive solver) with
    its 5 m/s gust at the start: the quaternion stays unit, the vehicle returns to the hover point and
    stays there, its mechanical energy stays put once the gust is over, outputs stay finite, and no
    actuator sits at a limit. About 90 s of wall time."""
    from tailsitter_fmu.flight import scenarios

    sc = scenarios.from_dict({"scenario": {"kind": "hover", "name": "hover-hour", "step": 0.02, "altitude": 50.0},
                              "hover": {"duration": 3600.0},
                              "gust": {"speed": 5.0, "start": 2.0, "rise": 1.0, "hold": 8.0, "fall": 1.0}})
    res = scenarios.run(sc, unpacked)
    r = res.result
    assert r["time"][-1] == pytest.approx(3600.0)
    assert all(np.isfinite(r[n]).all() for n in r.dtype.names)
    q = np.sqrt(r["quat_w"] ** 2 + r["quat_x"] ** 2 + r["quat_y"] ** 2 + r["quat_z"] ** 2)
    late = r["time"] > 60.0
    pos_err = np.sqrt(r["pos_n"] ** 2 + r["pos_e"] ** 2 + (r["pos_d"] + 50.0) ** 2)
    ke = 0.5 * P["mass"] * (r["u"] ** 2 + r["v"] ** 2 + r["w"] ** 2)
    energy = ke - P["mass"] * P["g"] * r["pos_d"]
    figures = {"max_quat_norm_error": float(np.max(np.abs(q - 1))),
               "peak_position_error_m": float(pos_err.max()),
               "position_error_after_60s_m": float(pos_err[late].max()),
               "energy_drift_after_60s_J": float(np.ptp(energy[late])),
               "max_speed_after_60s_mps": float(np.sqrt(2 * ke[late] / P["mass"]).max()),
               "longest_saturation_s": float(res.metrics["longest_saturation"])}
    record("closed_loop_hover_hour", figures, artifacts_dir)
    assert figures["max_quat_norm_error"] < 1e-12
    assert figures["peak_position_error_m"] < 1.0            # the gust itself (0.38 m nominally)
    assert figures["position_error_after_60s_m"] < 1e-3      # back on the point and no drift over the hour
    assert figures["max_speed_after_60s_mps"] < 1e-3
    assert figures["energy_drift_after_60s_J"] < 1e-3        # m g dh for dh < 0.2 mm
    assert figures["longest_saturation_s"] < 0.5
