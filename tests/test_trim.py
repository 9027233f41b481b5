"""phi-trim (Sec. VII, Theorem VII.1): hand checks, residuals, Lemma VII.1, Corollary VII.2, bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from tailsitter_fmu.parameters import ParameterError, check, default_parameters, hover_omega, with_overrides
from tailsitter_fmu.trim import (
    RTOL, Status, TrimInputError, _roots, det_eq107, envelope, equilibrium_forces, equilibrium_residual,
    linear_system, normalised_det, resolve_parameters, theta_grid, trim,
)

DEG = math.pi / 180.0
P0 = default_parameters()


def relative_residual(res_theta, V, omega, delta, p):
    """Residual of the 6 force/moment components over the size of the terms that cancel.

    Force scale: weight + thrust + the largest aerodynamic term; moment scale: that times the chord.
    """
    F, M = equilibrium_forces(res_theta, V, omega, delta, p)
    phi_max = max(abs(p["Cd0"]), abs(p["Cy0"]), abs(p["Cla"] + p["Cd0"]))
    f_scale = p["mass"] * p["g"] + 2 * p["kf"] * omega**2 * (1 + p["wing_area"] * phi_max / (math.pi * p["prop_radius"] ** 2)) \
        + 0.5 * p["rho"] * p["wing_area"] * phi_max * V**2
    return np.abs(F) / f_scale[:, None], np.abs(M) / (f_scale[:, None] * p["chord"])


# --- hand-checkable cases ------------------------------------------------------------------------

def test_hover_matches_hand_formula():
    r = trim(math.pi / 2)
    assert r.status[0] == Status.OK and r.n_points[0] == 1 and len(r) == 1
    assert r.airspeed[0] < 1e-6
    assert r.omega[0] == pytest.approx(hover_omega(P0), rel=1e-12)
    assert abs(r.delta[0]) < 1e-12
    # by hand: 2 T - 2 (S/2)/(2 Sp) Cd0 T = m g
    Sp = math.pi * 0.105**2
    T = 0.438 * 9.81 / (2 - 0.0882 * 0.1 / (2 * Sp))
    assert r.thrust[0] == pytest.approx(T, rel=1e-12)
    assert r.omega[0] == pytest.approx(715.65, abs=0.01)
    np.testing.assert_array_equal(r.omega1, -r.omega)


def test_hover_with_half_dry_wing():
    p = {"dry_area": 0.0441}  # only half the wing in the propwash: S_wet = S/2
    r = trim(math.pi / 2, p)
    Sp = math.pi * 0.105**2
    T = 0.438 * 9.81 / (2 - 0.0441 * 0.1 / (2 * Sp))
    assert r.thrust[0] == pytest.approx(T, rel=1e-12)
    assert r.omega[0] == pytest.approx(hover_omega(with_overrides(None, p)), rel=1e-12)


def test_moment_balance_by_hand():
    """For the thin-airfoil class (Phi_mv e1 = 0, arms a_i on b2) the b2 moment alone gives, by hand,

    -k sin(th) V^2 - k xi_m cos(th) delta V^2 - s xi_m delta T = 0,  k = rho S / 2, s = S/(2 Sp),
    i.e. delta = -k sin(th) V^2 / (xi_m (k cos(th) V^2 + s T)).
    """
    r = envelope(2, 89, 88)
    k = 0.5 * 1.225 * 0.0882
    s = 0.0882 / (2 * math.pi * 0.105**2)
    th, V, T = r.point_theta, r.airspeed, r.thrust
    expected = -k * np.sin(th) * V**2 / (0.66 * (k * np.cos(th) * V**2 + s * T))
    np.testing.assert_allclose(r.delta, expected, rtol=1e-10)


def test_regression_figures_of_the_prototype():
    """Independent prototype of the same algebra (engineer's figures): 36 deg and 3.6 deg."""
    r = trim(np.array([36.0, 3.6]) * DEG)
    assert r.airspeed[0] == pytest.approx(5.86, abs=0.01)
    assert r.omega[0] == pytest.approx(566.6, abs=0.1)
    assert math.degrees(r.delta[0]) == pytest.approx(-28.39, abs=0.01)
    assert r.airspeed[1] == pytest.approx(20.0, abs=0.15)
    assert r.omega[1] == pytest.approx(536, abs=1)


# --- residual of the full nonlinear equations ------------------------------------------------------

def random_parameter_sets(n: int, seed: int = 7) -> list[dict[str, float]]:
    """Random vehicles the FMU accepts (PD Phi), left/right symmetric so lateral balance holds too."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        ax, az, pz, px = rng.uniform(-0.03, 0.03, 4)
        o = {"mass": rng.uniform(0.2, 1.5), "rho": rng.uniform(0.9, 1.3), "chord": rng.uniform(0.1, 0.4),
             "span": rng.uniform(0.3, 1.0), "wing_area": rng.uniform(0.03, 0.3), "prop_radius": rng.uniform(0.05, 0.2),
             "kf": rng.uniform(2e-6, 1e-5), "Cd0": rng.uniform(0.01, 0.5), "Cy0": rng.uniform(0.01, 0.5),
             "Cla": rng.uniform(1.0, 8.0), "ac_offset": rng.uniform(-0.05, 0.05), "xi_f": rng.uniform(-1, 1),
             "xi_m": rng.uniform(-1, 1), "a1_x": ax, "a2_x": ax, "a1_z": az, "a2_z": az, "p1_z": pz, "p2_z": pz,
             "p1_x": px, "p2_x": px}
        o["dry_area"] = rng.uniform(0, 0.8) * o["wing_area"]
        p = with_overrides(None, o)
        try:
            check(p)
        except ParameterError:
            continue
        out.append(p)
    return out


RANDOM_SETS = random_parameter_sets(40)
THETA_ALL = np.linspace(-179.5, 179.5, 719) * DEG


def test_every_point_satisfies_the_full_nonlinear_equilibrium():
    n_points = 0
    n_two = 0
    for p in [P0] + RANDOM_SETS:
        r = trim(THETA_ALL, p)
        n_points += len(r)
        n_two += int((r.n_points == 2).sum())
        assert np.all(np.isfinite(r.airspeed)) and np.all(np.isfinite(r.omega)) and np.all(np.isfinite(r.delta))
        assert np.all(r.airspeed >= 0) and np.all(r.omega > 0) and np.all(r.thrust > 0)
        rf, rm = relative_residual(r.point_theta, r.airspeed, r.omega, r.delta, p)
        assert rf.max(initial=0) < 1e-9 and rm.max(initial=0) < 1e-9, (rf.max(initial=0), rm.max(initial=0))
    assert n_points > 5000
    assert n_two > 50  # the random sets do exercise the two-point case of Corollary VII.2


def test_equilibrium_residual_is_the_longitudinal_part():
    r = envelope(5, 85, 17)
    res = equilibrium_residual(r.point_theta, r.airspeed, r.omega, r.delta)
    assert res.shape == (17, 3) and np.abs(res).max() < 1e-9
    # a 1 % thrust error is a ~1e-2 g force error: the residual sees it
    bad = equilibrium_residual(r.point_theta, r.airspeed, r.omega * 1.005, r.delta)
    assert np.abs(bad[:, :2]).max() > 1e-3 * P0["mass"] * P0["g"]


def test_no_solution_is_missed_compared_with_a_multistart_root_finder():
    """Every valid root fsolve finds from a grid of starts is one of phi-trim's points (and vice versa)."""
    p = RANDOM_SETS[0]
    ws = math.sqrt(p["mass"] * p["g"] / p["kf"])
    n_found = 0
    for th in np.array([-150, -100, -60, -20, 10, 30, 60, 85, 120, 160]) * DEG:
        r = trim(th, p)
        found = []
        for V0 in (0.5, 3, 10, 30):
            for w0 in (0.3, 1.0, 2.0):
                for d0 in (-1.0, 0.0, 1.0):
                    def f(x):
                        return equilibrium_residual(th, x[0], x[1] * ws, x[2], p)[0] / (p["mass"] * p["g"])
                    x, info, ier, _ = fsolve(f, [V0, w0, d0], full_output=True, xtol=1e-13)
                    if ier == 1 and np.abs(f(x)).max() < 1e-9 and x[0] > 1e-3 and x[1] > 0:
                        found.append((x[0], x[1] * ws, x[2]))
        n_found += len(found)
        for V, w, d in found:
            err = np.min(np.abs(r.airspeed - V) / (1 + V) + np.abs(r.omega - w) / w + np.abs(r.delta - d), initial=np.inf)
            assert err < 1e-6, (math.degrees(th), V, w, d, r.airspeed, r.omega, r.delta)
    assert n_found > 20


# --- Lemma VII.1 / Definition VII.3 ----------------------------------------------------------------

@pytest.mark.parametrize("p", [P0] + RANDOM_SETS[:10])
def test_det_m_prime_is_eq_107(p):
    th = np.linspace(-3.1, 3.1, 301)
    M, _ = linear_system(th, p)
    det = np.linalg.det(M[:, :, :3])
    ref = det_eq107(th, p)
    scale = np.abs(ref).max()
    np.testing.assert_allclose(det, ref, rtol=1e-9, atol=1e-12 * scale)


def test_det_m_prime_vanishes_exactly_at_the_delta_inefficient_angles():
    th = np.array([-math.pi, 0.0, math.pi])
    M, _ = linear_system(th, P0)
    assert np.all(normalised_det(M[:, :, :3]) < 1e-15)
    r = trim(th)
    assert np.all(r.status == Status.DELTA_INEFFICIENT) and len(r) == 0
    # and nowhere else (thin airfoil, Corollary VII.1): bounded away from 0 once |sin th| >= 1e-3
    th = np.linspace(-math.pi, math.pi, 100001)
    th = th[np.abs(np.sin(th)) >= 1e-3]
    M, _ = linear_system(th, P0)
    assert normalised_det(M[:, :, :3]).min() > 1e-7
    assert not np.any(trim(th).status == Status.DELTA_INEFFICIENT)


@pytest.mark.parametrize("over", [{"xi_m": 0.33}, {"xi_f": 0.0}, {"xi_f": 0.0, "xi_m": 0.0}])
def test_elevon_degenerate_everywhere(over):
    r = trim(THETA_ALL, over)
    assert np.all(r.status == Status.ELEVON_DEGENERATE) and len(r) == 0 and np.all(r.n_points == 0)
    M, _ = linear_system(THETA_ALL, resolve_parameters(over))
    assert normalised_det(M[:, :, :3]).max() < 1e-12


@pytest.mark.parametrize("over", [{"ac_offset": 0.0}, {"dry_area": 0.0882}])
def test_phi_mv_zero_or_no_propwash_is_delta_inefficient_everywhere(over):
    # ac_offset = 0: Phi_mv = 0, I(Phi) = R.  dry wing: det M' carries S_wet (Eq. 107), delta T has no effect.
    r = trim(THETA_ALL, over)
    assert np.all(r.status == Status.DELTA_INEFFICIENT) and len(r) == 0


# --- Corollary VII.2, branches, statuses -----------------------------------------------------------

def test_never_more_than_two_points_and_they_are_distinct():
    for p in RANDOM_SETS:
        r = trim(THETA_ALL, p)
        assert r.n_points.max() <= 2
        np.testing.assert_array_equal(np.bincount(r.index, minlength=r.theta.size), r.n_points)
        two = np.flatnonzero(r.n_points == 2)
        for i in two:
            j = np.flatnonzero(r.index == i)
            assert list(r.branch[j]) == [0, 1] and r.thrust[j[0]] < r.thrust[j[1]]
        assert np.all((r.status == Status.OK) == (r.n_points > 0))


def test_statuses_default_vehicle():
    r = trim(np.array([0.0, 45.0, 90.0, 120.0]) * DEG)
    assert list(r.status) == [Status.DELTA_INEFFICIENT, Status.OK, Status.OK, Status.NO_VALID_ROOT]
    assert r.status_counts() == {"ok": 2, "no-valid-root": 1, "delta-inefficient": 1}


def test_quadratic_edge_cases():
    one = np.ones((1, 3))
    # linear: nu2 = nu1 nu3 -> leading coefficient 0: (b2 - b1 v3 - b3 v1) e = b1 b3
    beta, nu = np.array([[1.0, 2.0, 3.0]]), np.array([[1.0, 2.0, 2.0]])
    eps, has, no_real, undet = _roots(beta, nu, 1.0)
    assert list(has[0]) == [True, False] and eps[0, 0] == pytest.approx(3.0 / (2 - 2 - 3))
    # double root: (v2 - v1 v3) = 1, B = -2, C = 1 -> (e - 1)^2
    beta, nu = np.array([[1.0, 0.0, -1.0]]), np.array([[0.0, 1.0, 2.0]])
    # A = 1 - 0 = 1, B = 0 - 2 - 0 = -2, C = -(1)(-1) = 1
    eps, has, no_real, undet = _roots(beta, nu, 1.0)
    assert list(has[0]) == [True, False] and eps[0, 0] == pytest.approx(1.0)
    # no real root: e^2 + 1
    beta, nu = np.array([[1.0, 0.0, -1.0]]), np.array([[0.0, 1.0, 0.0]])
    eps, has, no_real, undet = _roots(beta, nu, 1.0)
    assert no_real[0] and not has.any()
    # identically zero polynomial
    eps, has, no_real, undet = _roots(0 * one, 0 * one, 1.0)
    assert undet[0] and not has.any() and not no_real[0]
    # two roots, stable formula on a badly scaled pair: e^2 - (1e8 + 1e-8) e + 1 = 0
    beta, nu = np.array([[1.0, -(1e8 + 1e-8), -1.0]]), np.array([[0.0, 1.0, 0.0]])
    eps, has, no_real, undet = _roots(beta, nu, 1.0)
    assert has[0].all()
    assert eps[0, 0] == pytest.approx(1e-8, rel=1e-12) and eps[0, 1] == pytest.approx(1e8, rel=1e-12)


def test_tiny_negative_xi1_near_hover_is_v_zero_not_nan():
    th = math.pi / 2 + np.array([-1e-14, 0.0, 1e-14, 1e-9])
    r = trim(th)
    assert np.all(np.isfinite(r.airspeed))
    assert r.n_points[1] == 1 and r.airspeed[r.index == 1][0] < 1e-6
    assert r.n_points[3] == 0 and r.status[3] == Status.NO_VALID_ROOT  # past vertical: xi_1 < 0 beyond tolerance


# --- vectorised == scalar, size ----------------------------------------------------------------------

def test_vectorised_equals_scalar():
    p = RANDOM_SETS[3]
    th = np.linspace(-170, 170, 41) * DEG
    r = trim(th, p)
    rows = []
    for t in th:
        rs = trim(float(t), p)
        rows.extend((float(t), rs.airspeed[j], rs.omega[j], rs.delta[j], rs.branch[j]) for j in range(len(rs)))
    assert len(rows) == len(r)
    for (t, V, w, d, b), j in zip(rows, range(len(r))):
        assert r.point_theta[j] == t and r.branch[j] == b
        assert r.airspeed[j] == pytest.approx(V, rel=1e-12, abs=1e-12)
        assert r.omega[j] == pytest.approx(w, rel=1e-12) and r.delta[j] == pytest.approx(d, rel=1e-12, abs=1e-14)


def test_ten_thousand_thetas_in_one_pass():
    """Vectorised over the angles (its speed is bench/'s to measure, never a pass mark here)."""
    th = np.linspace(0.1, 179.9, 10_000) * DEG
    r = trim(th)
    assert r.theta.size == 10_000 and r.status.shape == (10_000,)
    assert len(r) == int(r.n_points.sum()) > 4000


# --- the paper's figures (Sec. VII.B, Fig. 11) -----------------------------------------------------

def test_paper_figures():
    r = envelope(0.5, 90, 896)
    assert np.all(r.status == Status.OK)
    j = int(np.argmax(np.abs(r.delta)))
    assert 25 <= abs(math.degrees(r.delta[j])) <= 31
    assert 30 <= math.degrees(r.point_theta[j]) <= 45
    assert r.delta[j] < 0  # trailing edge up in our sign convention
    hov = r.index == r.theta.size - 1
    assert r.point_theta[hov][0] == pytest.approx(math.pi / 2) and r.airspeed[hov][0] < 1e-6
    w = r.within_limits
    assert r.airspeed[w].max() >= 20.0
    assert r.airspeed[w].max() == pytest.approx(33.1, abs=0.3)
    assert np.all(r.omega[w] <= P0["omega_max"]) and not w.all()  # the smallest angles exceed omega_max


# --- bad inputs ------------------------------------------------------------------------------------

@pytest.mark.parametrize("theta", [math.nan, [0.1, math.inf], np.array([]), "abc"])
def test_bad_theta(theta):
    with pytest.raises(TrimInputError):
        trim(theta)


@pytest.mark.parametrize("args,match", [((10, 5, 10), "reversed"), ((10, 10, 5), "empty range"),
                                        ((0, 90, 0), "at least 1"), ((math.nan, 90, 10), "not a finite"),
                                        ((0, 90, 2.5), "integer")])
def test_bad_range(args, match):
    with pytest.raises(TrimInputError, match=match):
        envelope(*args)


def test_single_point_range():
    assert theta_grid(45, 45, 1).tolist() == [math.radians(45)]


@pytest.mark.parametrize("over,match", [({"Cd0": -1.0}, "positive definite"), ({"mass": 0.0}, "mass"),
                                        ({"nope": 1.0}, "unknown parameter"), ({"kf": math.nan}, "not finite")])
def test_bad_params(over, match):
    with pytest.raises(ParameterError, match=match):
        trim(1.0, over)


def test_rtol_is_small_against_the_residual_tolerance():
    assert RTOL <= 1e-10
