"""The servo outputs at the loop rate from 25 Hz RCOU samples and loop-rate controller outputs
(tailsitter_fmu/logs/servo_rate.py), on synthetic signals with known answers:

* outputs that are an affine function of the controller outputs (gains drifting slowly, as the speed
  scaling does) come back at every loop to round-off, where linear interpolation is off by the
  signal's motion between the samples;
* a controller output logged no faster than RCOU, or none, gives the linear interpolation exactly;
* where the relation breaks (a mode change: the outputs follow another set), the interval stays linear;
* the samples themselves are always kept, and check() says how well each sample is predicted from its
  neighbours.
"""

from __future__ import annotations

import numpy as np

from tailsitter_fmu.logs.servo_rate import ControllerSet, check, reconstruct

LOOP = 1.0 / 300.0


def _flight(seconds: float = 20.0, seed: int = 0):
    """Loop times; controller outputs c (n, 2) changing every loop (a roll loop at 5-12 Hz and noise);
    servo outputs pwm = trim + gain(t) c (gains drifting by 10 % over the flight), held over each loop."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, LOOP)
    c = np.stack([0.3 * np.sin(2 * np.pi * 7.0 * t) + 0.05 * rng.standard_normal(t.size),
                  0.2 * np.sin(2 * np.pi * 1.3 * t + 1.0) + 0.05 * np.sin(2 * np.pi * 11.0 * t)], axis=1)
    g = 1.0 + 0.1 * np.sin(2 * np.pi * t / seconds)
    pwm = np.stack([1500 + g * (400 * c[:, 0] + 300 * c[:, 1]), 1500 + g * (-400 * c[:, 0] + 300 * c[:, 1])], axis=1)
    return t, c, pwm


def test_affine_outputs_come_back_at_every_loop() -> None:
    t, c, pwm = _flight()
    k = np.arange(0, t.size, 12)                   # RCOU: every 12th loop, 25 Hz
    rec = reconstruct(t[k], pwm[k], [ControllerSet("RATE", t, c)], t, LOOP)
    inside = (t > t[k[0]]) & (t < t[k[-1]])
    got = np.stack([np.interp(t[inside], rec.t, rec.pwm[:, j]) for j in range(2)], axis=1)
    err = np.abs(got - pwm[inside])
    lin = np.stack([np.interp(t[inside], t[k], pwm[k, j]) for j in range(2)], axis=1)
    # the gains drift by 2 % over the fit's window of 17 samples: within 1 us where linear is 34 us rms off
    assert err.max() < 1.0 and np.sqrt(np.mean((lin - pwm[inside]) ** 2)) > 20.0, err.max()
    assert rec.share == 1.0 and rec.used == {"RATE": k.size - 1}
    np.testing.assert_allclose(np.interp(t[k], rec.t, rec.pwm[:, 0]), pwm[k, 0], atol=1e-9)   # the samples kept
    assert np.sqrt(np.mean(err ** 2)) < 0.2
    rec_us, lin_us = check(t[k], pwm[k], [ControllerSet("RATE", t, c)], LOOP)
    assert rec_us < 1.0 and lin_us > 100.0, (rec_us, lin_us)


def test_without_loop_rate_outputs_it_is_the_linear_interpolation() -> None:
    t, c, pwm = _flight()
    k = np.arange(0, t.size, 12)
    lin = np.stack([np.interp(t, t[k], pwm[k, j]) for j in range(2)], axis=1)
    for sets in ([], [ControllerSet("RATE", t[k], c[k])]):        # none, or logged at the RCOU rate only
        rec = reconstruct(t[k], pwm[k], sets, t, LOOP)
        expect = np.stack([np.interp(rec.t, t, lin[:, j]) for j in range(2)], axis=1)
        np.testing.assert_allclose(rec.pwm, expect, atol=1e-9)
        assert rec.share == 0.0


def test_where_the_outputs_follow_something_else_the_interval_stays_linear() -> None:
    """From 10 s on the outputs no longer follow c (another controller drives them; this log does not
    hold it at the loop rate): the intervals there are linear, the others reconstructed."""
    t, c, pwm = _flight()
    late = t >= 10.0
    other = np.stack([1500 + 200 * np.sin(2 * np.pi * 3.0 * t), 1500 - 150 * np.sin(2 * np.pi * 2.0 * t)], axis=1)
    pwm = np.where(late[:, None], other, pwm)
    k = np.arange(0, t.size, 12)
    rec = reconstruct(t[k], pwm[k], [ControllerSet("RATE", t, c)], t, LOOP)
    tl = t[k]
    lin = np.stack([np.interp(rec.t, tl, pwm[k, j]) for j in range(2)], axis=1)
    after = rec.t > 10.5
    np.testing.assert_allclose(rec.pwm[after], lin[after], atol=1e-9)
    before = (rec.t > tl[1]) & (rec.t < 9.0)
    truth = np.stack([np.interp(rec.t[before], t, pwm[:, j]) for j in range(2)], axis=1)
    assert np.max(np.abs(rec.pwm[before] - truth)) < 0.5
    assert 0.3 < rec.share < 0.6
