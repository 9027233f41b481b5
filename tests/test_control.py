"""Linearisation through the FMU, the gain schedule and the control-law helpers."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.flight import control
from tailsitter_fmu.flight.control import ForceTrim, TrimTable, Weights, augmented, build_schedule, lqr
from tailsitter_fmu.linearize import (STATE_NAMES, OperatingPoint, euler_from_quat, linearize, quat_exp,
                                      quat_from_euler, quat_log, quat_mul)
from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.trim import trim

P = default_parameters()
I = {n: i for i, n in enumerate(STATE_NAMES)}


def hover_op() -> OperatingPoint:
    return OperatingPoint(math.pi / 2, 0.0, hover_omega(P), 0.0)


def cruise_op(V: float = 12.0) -> OperatingPoint:
    return TrimTable.build(P).at(V)


@pytest.fixture(scope="module")
def lin_hover(unpacked):
    return linearize(unpacked, P, hover_op())


@pytest.fixture(scope="module")
def lin_cruise(unpacked):
    return linearize(unpacked, P, cruise_op())


# --- quaternion helpers ---------------------------------------------------------------------------

@pytest.mark.parametrize("a", [np.zeros(3), np.array([1e-5, 0, 0]), np.array([0, 1e-5, 0]), np.array([0, 0, 1e-5]),
                               np.array([0.3, -0.2, 0.1])])
@pytest.mark.parametrize("theta", [math.pi / 2, 0.2, -math.pi / 2])
def test_euler_round_trip_through_the_hover_singularity(a: np.ndarray, theta: float) -> None:
    """Rotation errors about the trim attitude survive the FMU's ZYX initial-state parameters, also at
    pitch +-90 deg where the Euler angles are singular (the reason the error state is a quaternion)."""
    q = quat_mul(quat_from_euler(0.0, theta, 0.0), quat_exp(a))
    q2 = quat_from_euler(*euler_from_quat(q))
    assert min(np.abs(q - q2).max(), np.abs(q + q2).max()) < 1e-13
    back = quat_log(quat_mul(np.array([1, -1, -1, -1]) * quat_from_euler(0.0, theta, 0.0), q2))
    assert np.allclose(back, a, atol=1e-12)


# --- linearisation ----------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["hover", "cruise"])
def test_linearisation_agrees_with_itself_at_a_second_step(unpacked, which, lin_hover, lin_cruise) -> None:
    """The finite-difference Jacobians do not depend on the step h used to measure them (logm of the
    step map is exact for the linear part): h = 0.01 s and h = 0.004 s with other eps agree to 1e-4 of
    the largest entry.  Not tighter: at hover the drag ~ |v| v is not differentiable at v = 0, so the
    velocity columns there are of the order of eps itself (central differences give k eps)."""
    lin = lin_hover if which == "hover" else lin_cruise
    other = linearize(unpacked, P, lin.op, h=0.004, eps_x=control.np.array(
        [2e-3, 2e-3, 2e-3, 3e-4, 3e-4, 3e-4, 3e-5, 3e-5, 3e-5, 3e-4, 3e-4, 3e-4]),
        eps_u=np.array([3e-2, 3e-2, 3e-5, 3e-5]))
    scale_A = np.abs(lin.A).max()
    scale_B = np.abs(lin.B).max(axis=0)
    assert np.abs(other.A - lin.A).max() < 1e-4 * scale_A
    assert np.all(np.abs(other.B - lin.B).max(axis=0) < 1e-4 * scale_B)
    # and the unperturbed trim is an equilibrium of the FMU: drift (m/s2, rad/s2) below 1e-5 g, the
    # interpolation error of the trim table (4000 pitch angles) at 12 m/s
    assert np.abs(lin.drift).max() < 1e-4


def test_hover_jacobian_structure(lin_hover) -> None:
    A, B = lin_hover.A, lin_hover.B
    g = P["g"]
    # thrust: omega2 (> 0) up, omega1 (< 0) more negative = more thrust; along the nose b1
    assert B[I["du"], 1] > 0 and B[I["du"], 0] < 0
    assert B[I["du"], 1] == pytest.approx(2 * P["kf"] * hover_omega(P) * (1 - 0.5 * P["wing_area"] / (
        2 * math.pi * P["prop_radius"] ** 2) * P["Cd0"]) / P["mass"], rel=1e-4)
    # gravity coupling: tilting the nose (body x up) about b3 / b2 tilts the thrust
    assert A[I["dv"], I["a_z"]] == pytest.approx(g, rel=1e-6)
    assert A[I["dw"], I["a_y"]] == pytest.approx(-g, rel=1e-6)
    assert abs(A[I["du"], I["a_y"]]) < 1e-6 and abs(A[I["du"], I["a_z"]]) < 1e-6
    # kinematics: body x is up (-down), body z is north at hover, heading 0
    assert A[I["dp_d"], I["du"]] == pytest.approx(-1.0, abs=1e-9)
    assert A[I["dp_n"], I["dw"]] == pytest.approx(1.0, abs=1e-9)
    for k in ("p", "q", "r"):
        assert A[I["a_" + "xyz"["pqr".index(k)]], I[k]] == pytest.approx(1.0, abs=1e-9)
    # elevons: symmetric -> pitch (b2) moment, positive = nose down; differential -> b1 moment
    assert B[I["q"], 2] < 0 and B[I["q"], 3] < 0
    assert B[I["p"], 2] == pytest.approx(-B[I["p"], 3], rel=1e-6) and abs(B[I["p"], 2]) > 1
    # nothing depends on the position
    assert np.abs(A[:, 0:3]).max() < 1e-9


def test_cruise_jacobian_kinematics(lin_cruise) -> None:
    op = lin_cruise.op
    A = lin_cruise.A
    # position error rates: R(theta) dv + (v x) terms; along-track from du is cos(theta)
    assert A[I["dp_n"], I["du"]] == pytest.approx(math.cos(op.theta), abs=1e-9)
    assert A[I["dp_d"], I["a_y"]] == pytest.approx(-op.V, rel=1e-6)  # pitching up climbs
    # gravity: pitch-up error decelerates along b1 by g cos(theta)
    assert A[I["du"], I["a_y"]] == pytest.approx(-P["g"] * math.cos(op.theta), rel=1e-6)


# --- the schedule -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def schedule(unpacked):
    t = time.perf_counter()
    s = build_schedule(unpacked, P, 20.0)
    return s, time.perf_counter() - t


def test_closed_loop_is_stable_at_every_scheduling_point(schedule) -> None:
    schedule, _ = schedule
    assert schedule.V[0] == 0.0 and schedule.V[-1] >= 20.0
    for V, ev in zip(schedule.V, schedule.closed_loop_eigenvalues()):
        assert ev.real.max() < -0.05, f"V = {V}: slowest closed-loop eigenvalue {ev.real.max():.3g}"
    # and between the points, with the interpolated gains, at the neighbouring linearisations
    for j in range(len(schedule.V) - 1):
        Vm = 0.5 * (schedule.V[j] + schedule.V[j + 1])
        for lin in schedule.linearizations[j:j + 2]:
            A, B = augmented(lin)
            assert np.linalg.eigvals(A - B @ schedule.gains(Vm)).real.max() < 0


def test_schedule_is_cached(unpacked, schedule, tmp_path, monkeypatch) -> None:
    """Seconds, not minutes; the second time without touching the FMU (memory cache); on disk only
    under the cache dir."""
    schedule, seconds = schedule
    assert seconds < 60
    import tailsitter_fmu.linearize as lin_mod

    def refuse(*a, **k):
        raise AssertionError("the cached schedule instantiated the FMU again")

    monkeypatch.setattr(lin_mod, "Instance", refuse)
    again = build_schedule(unpacked, P, 20.0)
    assert np.array_equal(again.K, schedule.K)
    control._MEMORY.clear()  # the disk cache alone
    again = build_schedule(unpacked, P, 20.0)
    assert np.allclose(again.K, schedule.K, rtol=0, atol=0)
    assert list(control._cache_dir().glob("*.npz"))
    assert str(control._cache_dir()).startswith(str(tmp_path.parent.parent))  # the test's temp cache
    repo = Path(__file__).resolve().parent.parent
    assert not [f for f in repo.glob("**/*.npz") if ".venv" not in f.relative_to(repo).parts]  # nothing in the repo


def test_lqr_rejects_an_unstabilisable_design(lin_hover) -> None:
    broken = type(lin_hover)(op=lin_hover.op, A=lin_hover.A, B=np.zeros_like(lin_hover.B), h=lin_hover.h,
                             drift=lin_hover.drift)
    with pytest.raises(control.ControlDesignError):
        lqr(broken, Weights())


# --- feedforward ------------------------------------------------------------------------------------

@pytest.mark.parametrize("V", [0.0, 3.0, 6.0, 12.0, 20.0])
def test_force_trim_is_phi_trim_in_level_flight(V: float) -> None:
    table = TrimTable.build(P)
    op = table.at(V)
    ft = ForceTrim(P)
    x, res = ft.solve(np.array([op.theta + 0.03, op.omega + 15, op.delta + 0.02]), V, 0.0, 0.0,
                      -P["mass"] * P["g"], iterations=12)
    assert res < 1e-9
    ref = trim(op.theta, P)
    assert x[0] == pytest.approx(op.theta, abs=2e-6)
    assert x[1] == pytest.approx(ref.omega[0], rel=1e-5)
    assert x[2] == pytest.approx(ref.delta[0], abs=2e-5)


def test_trim_table_matches_the_brief() -> None:
    t = TrimTable.build(P)
    op = t.at(12.0)
    assert math.degrees(op.theta) == pytest.approx(9.8, abs=1.0)
    assert op.omega == pytest.approx(425, abs=5)
    assert math.degrees(op.delta) == pytest.approx(-13.3, abs=1.5)
    assert t.v_max > 30.0
    assert t.feasible(12.0) and not t.feasible(t.v_max + 1.0)


@pytest.mark.parametrize("theta_deg", [90.0, 35.0, 10.0])
def test_directional_and_finite_difference_linearisations_agree(unpacked, theta_deg: float) -> None:
    """The exact Jacobians (complex-step directional derivatives inside the FMU) and the measured ones
    (central differences of the step map) describe the same linear model; agreement to 1e-4 of the
    largest entry is what the finite differences' O(eps^2) and solver errors allow."""
    from tailsitter_fmu import linearize as L
    from tailsitter_fmu.trim import trim

    th = math.radians(theta_deg)
    r = trim(np.array([th]), P)
    op = L.OperatingPoint(theta=th, V=float(r.airspeed[0]), omega=float(r.omega[0]), delta=float(r.delta[0]))
    a = L.linearize(unpacked, P, op, method="directional")
    b = L.linearize(unpacked, P, op, method="finite-differences")
    assert np.abs(a.A - b.A).max() < 1e-4 * np.abs(a.A).max()
    assert np.abs(a.B - b.B).max() < 1e-4 * np.abs(a.B).max()
    assert np.abs(a.drift).max() < 1e-9   # a phi-trim point is an equilibrium of the FMU


# --- vehicles that cannot trim level flight everywhere ------------------------------------------------

def test_the_mavion_trims_level_flight_from_hover_to_its_fastest_point() -> None:
    t = TrimTable.build(P)
    assert t.gap(t.v_max) is None and t.gap_start(t.v_max) is None
    assert t.gap_start(float(t.V[-1])) == pytest.approx(t.v_max, abs=0.5)   # the omega_max end of the envelope


def test_a_stretch_without_trim_is_found_where_the_elevon_runs_out() -> None:
    """xi_m = 0.6 (the MAVion's 0.66 less 10 %): between about 4.7 and 8 m/s level flight needs more
    elevon than delta_max; the gap's ends are where |delta| of phi-trim crosses delta_max."""
    t = TrimTable.build({**P, "xi_m": 0.6})
    start = t.gap_start(12.0)
    why = t.gap(12.0)
    assert start == pytest.approx(4.67, abs=0.05)
    assert why is not None and "from 4.67 m/s up to 8.02 m/s" in why and "beyond delta_max = 0.5 rad" in why
    i0 = int(np.flatnonzero(t.V == start)[0])
    assert abs(t.delta[i0]) > P["delta_max"] >= abs(t.delta[i0 - 1])
    i1 = int(np.flatnonzero((t.V > start) & t.within_limits)[0])
    assert abs(t.delta[i1]) <= P["delta_max"] < abs(t.delta[i1 - 1])
    assert t.V[i1] == pytest.approx(8.02, abs=0.05) and t.feasible(10.0) and not t.feasible(6.0)


def test_a_schedule_through_the_stretch_is_refused_saying_why(unpacked) -> None:
    with pytest.raises(control.ControlDesignError, match=r"from 4.67 m/s up to 8.02 m/s .* beyond delta_max = 0.5 rad"
                       r".*needs level-flight trims from hover to 12.00 m/s"):
        build_schedule(unpacked, {**P, "xi_m": 0.6}, 14.0, v_required=12.0)


def test_a_stretch_in_the_margin_only_ends_the_schedule_below_it(unpacked) -> None:
    """xi_m = 0.65: trims run out between 5.49 and 6.52 m/s, above the 5 m/s a flight needs but inside
    the schedule's margin. The schedule stops below the stretch (it used to fail there: no LQR solution
    with the elevon saturated) and is stable at every point."""
    p = {**P, "xi_m": 0.65}
    s = build_schedule(unpacked, p, 8.0, v_required=5.0)
    assert 5.0 <= s.V[-1] < 5.49
    for V, ev in zip(s.V, s.closed_loop_eigenvalues()):
        assert ev.real.max() < -0.05, f"V = {V}: slowest closed-loop eigenvalue {ev.real.max():.3g}"
    with pytest.raises(control.ControlDesignError, match="from 5.49 m/s up to 6.52 m/s"):
        build_schedule(unpacked, p, 8.0)   # the whole 8 m/s required: refused


def test_the_hover_gust_flies_a_vehicle_whose_trims_end_in_the_margin(unpacked) -> None:
    from tailsitter_fmu.flight import scenarios
    from tailsitter_fmu.flight.runner import FlightError

    res = scenarios.run(scenarios.load("hover"), fmu=unpacked, params={"xi_m": 0.65})
    assert res.metrics["peak_position_error"] < 0.5
    with pytest.raises(FlightError, match="controller design failed: this vehicle has no level-flight trim"):
        scenarios.run(scenarios.load("transition"), fmu=unpacked, params={"xi_m": 0.6})
