"""What the flight fit does to a log before fitting it (tailsitter_fmu/identify/resample.py, log_model.py):

* the resampling onto a uniform grid is exact for what linear interpolation is exact for (a linear
  signal, delayed or not), never extrapolates, renormalises the quaternion (aligning its signs), holds
  the discrete columns, recomputes the Euler angles;
* the delay it takes for the autopilot's low-pass filter is that filter's group delay at low frequency
  (ArduPilot's digital second-order Butterworth, measured on its transfer function);
* the actuator model on a log's commands is the FMU's lag, exact for a ramp, and with the elevons' rate
  limit within 1e-5 rad of a fine integration;
* bad input is refused, naming it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tailsitter_fmu.identify.catalog import IdentificationError
from tailsitter_fmu.identify.log_model import acting
from tailsitter_fmu.identify.resample import evenly_spaced, lowpass_delay, resample
from tailsitter_fmu.parameters import with_overrides


def _jittered(n: int = 400, seed: int = 1) -> np.ndarray:
    """Times as an IMU logs them in ArduPilot SITL: 3.332 ms steps, now and then 4.165 ms."""
    rng = np.random.default_rng(seed)
    return 42.0 + np.cumsum(np.where(rng.random(n) < 0.05, 0.004165, 0.003332))


def _axis_rotation(t: np.ndarray, rate: float) -> np.ndarray:
    """Unit quaternions (n, 4) of a rotation about a fixed axis at a constant rate."""
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    half = 0.5 * rate * t
    return np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])


def test_resampling_is_exact_where_linear_interpolation_is() -> None:
    t = _jittered()
    assert not evenly_spaced(t)
    cols = {"time": t, "vel_n": 3.0 - 2.0 * t, "p": 0.5 + 4.0 * t, "accel_z": -9.0 + 0.1 * t,
            "phase": np.where(t < 42.6, 7.0, 0.0), "label": np.array(["x"] * t.size)}
    out = resample(cols, 250.0, {"p": 0.0113, "accel_z": 0.0113})
    g = out["time"]
    assert evenly_spaced(g) and g[0] == t[0]
    np.testing.assert_allclose(np.diff(g), 1.0 / 250.0, rtol=1e-9)
    # no extrapolation: every column, delayed, still has samples at the grid's end
    assert g[-1] + 0.0113 <= t[-1] and g[-1] + 0.0113 + 1.0 / 250.0 > t[-1]
    np.testing.assert_allclose(out["vel_n"], 3.0 - 2.0 * g, atol=1e-12)
    np.testing.assert_allclose(out["p"], 0.5 + 4.0 * (g + 0.0113), atol=1e-11)       # read 11.3 ms later
    np.testing.assert_allclose(out["accel_z"], -9.0 + 0.1 * (g + 0.0113), atol=1e-12)
    # discrete: held from the last sample at or before each grid time
    last = np.searchsorted(t, g, side="right") - 1
    np.testing.assert_array_equal(out["phase"], cols["phase"][last])
    assert "label" not in out                                # not a column of numbers: left out
    assert any("resampled from 400 samples (steps 3.332 to 4.165 ms)" in n and "phase held" in n for n in out.notes)
    assert any("p, accel_z read 11.3 ms later" in n for n in out.notes)


def test_resampled_quaternions_are_unit_attitudes_whatever_their_signs() -> None:
    """q and -q are one attitude: a log may flip the sign between samples; the resampled quaternion is
    the rotation's, renormalised (nlerp: to 1e-6 rad for 25 Hz samples of a 1 rad/s rotation), and the
    Euler angles are recomputed from it."""
    t = np.arange(0.0, 4.0, 0.04) + 0.003 * np.sin(np.arange(100))      # 25 Hz, uneven
    q = _axis_rotation(t, 1.0)
    flip = np.where(np.arange(t.size) % 3 == 0, -1.0, 1.0)
    cols = {"time": t, **{f"quat_{c}": flip * q[:, i] for i, c in enumerate("wxyz")},
            "roll": np.zeros(t.size), "pitch": np.zeros(t.size), "yaw": np.zeros(t.size)}
    out = resample(cols, 100.0)
    got = np.column_stack([out[f"quat_{c}"] for c in "wxyz"])
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-14)
    true = _axis_rotation(out["time"], 1.0)
    angle = 2.0 * np.arccos(np.clip(np.abs(np.sum(got * true, axis=1)), 0.0, 1.0))
    assert angle.max() < 1e-4
    w, x, y, z = got.T
    np.testing.assert_allclose(out["pitch"], np.arcsin(2.0 * (w * y - z * x)), atol=1e-12)
    assert np.abs(out["roll"]).max() > 0.1           # recomputed, not interpolated zeros


def test_the_delay_is_the_low_pass_filter_s_group_delay() -> None:
    """ArduPilot's LowPassFilter2p is a second-order Butterworth made by the bilinear transform with
    pre-warping at the sensor's rate (PX4's is the same); its group delay is the continuous filter's
    sqrt(2) / (2 pi fc) (11.25 ms at 20 Hz) to 1 % up to fc / 10, and grows to +6 % at fc / 4 and +18 %
    at fc / 2 (measured on the digital transfer function at 1 kHz): a delay is what the filter does to
    a flight's motions, well below fc."""
    from scipy.signal import butter, group_delay

    fs = 1000.0
    for fc in (10.0, 20.0, 40.0):
        b, a = butter(2, fc, fs=fs)
        _, gd = group_delay((b, a), w=[fc / 20.0, fc / 10.0, fc / 4.0, fc / 2.0], fs=fs)
        rel = gd / fs / lowpass_delay(fc) - 1.0
        assert np.all(np.abs(rel[:2]) < 0.01) and 0.04 < rel[2] < 0.06 and 0.16 < rel[3] < 0.19, (fc, rel)
    assert lowpass_delay(20.0) == pytest.approx(0.011254, rel=1e-4)


def test_resampling_refuses_what_it_cannot_resample() -> None:
    t = _jittered(50)
    with pytest.raises(IdentificationError, match="rate -1 Hz must be a positive number"):
        resample({"time": t}, -1.0)
    with pytest.raises(IdentificationError, match="increase strictly"):
        resample({"time": np.concatenate([t[:10], t[9:]])}, 100.0)
    with pytest.raises(IdentificationError, match="delay 5 s of column p"):
        resample({"time": t, "p": t}, 100.0, {"p": 5.0})
    with pytest.raises(IdentificationError, match="no time column"):
        resample({"p": t}, 100.0)


def test_a_log_s_commands_through_the_actuator_model() -> None:
    """The FMU's actuator dynamics (fmu_src/model_eqs.h) on commands linear between the samples: a
    propeller's ramp is x = u + slope tau (1 - exp(-t / tau)) exactly; an elevon command jumping by
    0.4 rad (in one 3.3 ms step) moves at the 6 rad/s limit, then as the 20 ms lag, within 1e-5 rad of
    a 1 us Euler integration; commands beyond the limits are saturated first."""
    p = with_overrides(None, {})
    h = 1.0 / 300.0
    t = np.arange(0.0, 0.5, h)
    u = np.zeros((t.size, 4))
    u[:, 0] = -100.0 - 1000.0 * t
    u[:, 1] = 2000.0                                    # beyond omega_max: saturated
    u[t >= 0.1, 2] = 0.4
    u[:, 3] = 0.02 * np.sin(2.0 * math.pi * 3.0 * t)     # slow enough: never rate limited
    x = acting(u, h, p)
    tau, tau_d, rmax = p["tau_omega"], p["tau_delta"], p["delta_rate_max"]
    np.testing.assert_allclose(x[:, 0], u[:, 0] + 1000.0 * tau * (1.0 - np.exp(-t / tau)), atol=1e-9)
    np.testing.assert_allclose(x[:, 1], p["omega_max"], rtol=1e-12)
    dt = 1e-6
    tt = np.arange(0.0, 0.5, dt)
    uu = np.interp(tt, t, u[:, 2])
    ref, xx = np.empty(tt.size), 0.0
    for i in range(tt.size):        # the reference: explicit Euler, 1 us steps
        ref[i] = xx
        xx += dt * min(rmax, max(-rmax, (uu[i] - xx) / tau_d))
    assert np.max(np.abs(x[:, 2] - np.interp(t, tt, ref))) < 1e-5
    assert np.max(np.diff(x[:, 2])) / h == pytest.approx(rmax, rel=1e-3)      # it was rate limited
    # unlimited: the exact lag of a sine (amplitude 1 / sqrt(1 + (w tau)^2), after the transient)
    w = 2.0 * math.pi * 3.0
    late = t > 0.2
    assert np.max(np.abs(x[late, 3])) == pytest.approx(0.02 / math.hypot(1.0, w * tau_d), rel=2e-3)


def test_a_gap_in_the_samples_is_marked_not_interpolated_over() -> None:
    """Messages a log dropped (DSF.Dp): a step of 60 ms in 3.3 ms ones is a gap; the grid points inside it
    (and within the IMU's delay of its end) are log_gap 1, the others 0 (the SITL jitter of 4.165 ms is
    no gap); a reader's own log_gap column is kept too."""
    t = _jittered(600)
    t = np.concatenate([t[:300], t[300:] + 0.060])                 # 60 ms without a sample after t[299]
    cols = {"time": t, "p": np.sin(t), "log_gap": np.where(np.abs(t - t[100]) < 1e-9, 1.0, 0.0)}
    out = resample(cols, 300.0, {"p": 0.0113})
    g = out["time"]
    inside = (g > t[299] - 0.0113) & (g < t[300])
    np.testing.assert_array_equal(out["log_gap"] > 0.0, inside | (np.abs(g - t[100]) < 1.0 / 300.0))
    assert inside.sum() >= 20 and any("1 gaps in the samples" in n for n in out.notes), out.notes
    assert "log_gap" not in resample({"time": _jittered(600), "p": np.zeros(600)}, 300.0)
