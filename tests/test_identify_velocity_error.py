"""The errors of a logged velocity in the flight fit's intervals (identify/velocity_error.py, Problem.input_errors
in identify/lsq.py; docs/identification.md, "The EKF's velocity"), on known answers:

* the Gauss-Markov draws have their standard deviation and correlation time, on uneven times too;
* the sideslip scaling changes the body-lateral air velocity by its factor and nothing else;
* errors in the variables: a regression on a regressor measured with a Gauss-Markov error (its slope
  attenuated, Fuller's errors-in-variables bias, several standard errors) gives intervals that hold the
  truth at least as often as the binomial 99 % region of a 95 % interval allows when the error is drawn
  again inside the fit (Problem.input_errors), where the intervals without it hold it about half the time
  (the draws add the error once more: their change is 85 % of the bias at this size, docs/identification.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from tailsitter_fmu.identify import velocity_error
from tailsitter_fmu.identify.coverage import acceptance
from tailsitter_fmu.identify.flight_data import rotation
from tailsitter_fmu.identify.lsq import Problem, fit


def test_gauss_markov_draws_have_their_deviation_and_correlation_time() -> None:
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.005, 0.015, 400_000))          # uneven, 4000 s: 3300 correlation times
    e = velocity_error.gauss_markov(t, 0.05, 1.2, rng)
    assert abs(e.std() / 0.05 - 1.0) < 0.05
    # the correlation at lag tau: exp(-1) (on a grid of 0.1 s, interpolated)
    g = np.arange(t[0], t[-1], 0.1)
    x = np.interp(g, t, e)
    k = 12
    rho = np.mean(x[:-k] * x[k:]) / np.mean(x * x)
    assert abs(rho - np.exp(-1.0)) < 0.05, rho
    for sd, tau in ((-0.05, 1.2), (0.05, 0.0), (float("nan"), 1.2)):
        with pytest.raises(ValueError, match="Gauss-Markov"):
            velocity_error.gauss_markov(t, sd, tau, rng)


def test_noise_draws_change_only_the_velocity_and_repeat_with_their_seed() -> None:
    n = 500
    cols = {"time": np.arange(n) * 0.01, "vel_n": np.ones(n), "vel_e": np.zeros(n), "vel_d": np.zeros(n),
            "p": np.full(n, 0.3)}
    a = velocity_error.noise_draws(cols, 0.05, 1.2, 3, seed=7)
    b = velocity_error.noise_draws(cols, 0.05, 1.2, 3, seed=7)
    assert len(a) == 3 and all(np.array_equal(x["vel_e"], y["vel_e"]) for x, y in zip(a, b))
    assert not np.array_equal(a[0]["vel_n"], a[1]["vel_n"])
    assert all(np.array_equal(x["p"], cols["p"]) for x in a) and np.array_equal(cols["vel_n"], np.ones(n))


def _quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_the_sideslip_scaling_changes_the_lateral_air_velocity_by_its_factor_only() -> None:
    rng = np.random.default_rng(2)
    n = 200
    q = _quats(rng, n)
    cols = {"time": np.arange(n) * 0.01, **{k: q[:, i] for i, k in enumerate(("quat_w", "quat_x", "quat_y", "quat_z"))},
            **{k: rng.normal(0, 8, n) for k in ("vel_n", "vel_e", "vel_d")},
            **{k: rng.normal(0, 2, n) for k in ("wind_n", "wind_e", "wind_d")}}
    before = {k: v.copy() for k, v in cols.items()}
    out = velocity_error.sideslip_scaled(cols, -0.015)
    R = rotation(q)

    def body_air(c: dict) -> np.ndarray:
        v = np.stack([c[k] - c[w] for k, w in zip(velocity_error.AXES, ("wind_n", "wind_e", "wind_d"))], -1)
        return np.einsum("nji,nj->ni", R, v)

    b0, b1 = body_air(cols), body_air(dict(out))
    np.testing.assert_allclose(b1[:, 1], 0.985 * b0[:, 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b1[:, [0, 2]], b0[:, [0, 2]], rtol=1e-12, atol=1e-12)
    assert all(np.array_equal(cols[k], before[k]) for k in cols)                     # the input unchanged
    assert all(np.array_equal(out[k], cols[k]) for k in cols if not k.startswith("vel_"))


REPS = 100
N = 3000
SD, TAU = 0.3, 0.5      # the regressor's error: 0.3 of its unit spread, correlated over 0.5 s at 100 Hz


def _eiv(seed: int, with_term: bool) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(N) * 0.01
    x_true = np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t + 1.0)                             # a slow, known input
    x_true = (x_true - x_true.mean()) / x_true.std()
    y = (0.5 + 2.0 * x_true + 0.01 * rng.standard_normal(N))[:, None]
    x = x_true + velocity_error.gauss_markov(t, SD, TAU, rng)                          # what was logged

    def model_on(xs: np.ndarray):  # type: ignore[no-untyped-def]
        return lambda p: (p["b0"] + p["b1"] * xs)[:, None]

    draws = tuple(model_on(x + velocity_error.gauss_markov(t, SD, TAU, rng)) for _ in range(4)) if with_term else ()
    f = fit(Problem(("b0", "b1"), {"b0": 0.1, "b1": 1.0}, model_on(x), y, ("y",), colored=5, jackknife=10,
                    input_errors=(("x", draws),) if draws else ()))
    return f.estimate, f.ci


@pytest.mark.parametrize("with_term", [True, False])
def test_the_redrawn_input_error_keeps_the_intervals_right(with_term: bool) -> None:
    hits = 0
    for seed in range(REPS):
        est, ci = _eiv(500 + seed, with_term)
        hits += int(ci[1, 0] <= 2.0 <= ci[1, 1])
    lo, _ = acceptance(REPS)
    if with_term:
        assert hits >= lo, (hits, lo)
    else:    # the slope 8 % low (the attenuation 1 / (1 + SD^2)), intervals of 4-5 %: held about half the time
        assert hits < 0.6 * REPS, hits
