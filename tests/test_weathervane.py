"""The controller's heading law (flight/heading.py): the law on its own (hysteresis, dead band, rate
and acceleration limits, blend into the planned heading, exact pass-through), then hover in a 5 m/s
steady wind from eight directions through the FMU, and the wind from behind that is lost without it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tailsitter_fmu.flight import scenarios, validation
from tailsitter_fmu.flight.heading import HeadingLaw, HeadingLawError, Weathervane, blend, wrap
from tailsitter_fmu.linearize import quat_to_dcm

DT = 0.01


def fly_law(law: HeadingLaw, wind, vel=(0.0, 0.0, 0.0), yaw=0.0, seconds=10.0) -> np.ndarray:
    """Heading of the law over time for a wind given as a function of t (NED) or a constant."""
    wv = Weathervane(law)
    out = []
    for k in range(int(round(seconds / DT))):
        w = wind(k * DT) if callable(wind) else wind
        out.append(wv(vel, yaw, 0.0, w, DT))
    return np.array(out)


def test_the_law_turns_the_belly_into_the_wind_within_its_limits() -> None:
    law = HeadingLaw()
    h = fly_law(law, (0.0, -4.0, 0.0))  # wind from the east (blowing west): belly east, +90 deg
    assert math.degrees(h[-1, 0]) == pytest.approx(90.0, abs=1e-6)
    rate = np.diff(h[:, 0]) / DT
    assert np.abs(rate).max() <= math.radians(law.max_rate_deg) * (1 + 1e-9)
    assert np.abs(np.diff(h[:, 1]) / DT).max() <= math.radians(law.max_accel_deg) * (1 + 1e-9)
    assert np.all(rate >= -1e-12)  # no overshoot: it never turns back
    assert np.allclose(h[:, 1][1:], rate, atol=1e-9) or np.allclose(h[:-1, 1], rate, atol=1e-9)


def test_calm_and_light_air_hold_the_heading_and_the_hysteresis_holds_it_in_between() -> None:
    law = HeadingLaw()
    assert np.all(fly_law(law, (0.0, -0.9, 0.0))[:, 0] == 0.0)  # below engage_speed: nothing moves, exactly
    # engaged by 1.5 m/s from the east; the wind falls to 0.3 m/s from the south (the filtered wind passes
    # below release_speed on its way), then rises to 0.8 m/s from the west (below engage_speed): released,
    # the law holds the heading it had, near east, through both
    wind = lambda t: (0.0, -1.5, 0.0) if t < 5 else ((0.3, 0.0, 0.0) if t < 10 else (0.0, 0.8, 0.0))  # noqa: E731
    h = fly_law(law, wind, seconds=20.0)
    k10 = int(round(10.0 / DT))
    assert abs(math.degrees(h[k10, 0]) - 90.0) < 30.0  # not south (180), not west (-90)
    assert np.ptp(h[k10:, 0]) < 1e-4 and abs(h[-1, 1]) < 1e-9  # settled, and nothing moves it any more


def test_the_dead_band_ignores_small_swings_of_the_wind() -> None:
    law = HeadingLaw()
    swing = math.radians(0.8 * law.dead_band_deg)
    wind = lambda t: (-4.0 * math.cos(swing * math.sin(t)), -4.0 * math.sin(swing * math.sin(t)), 0.0)  # noqa: E731
    h = fly_law(law, wind, seconds=20.0)
    assert np.all(h[:, 0] == 0.0)  # from ahead, swinging within the dead band: never a correction
    big = lambda t: (-4.0 * math.cos(2.5 * swing * math.sin(t)), -4.0 * math.sin(2.5 * swing * math.sin(t)), 0.0)  # noqa: E731
    assert np.abs(fly_law(law, big, seconds=20.0)[:, 0]).max() > math.radians(law.dead_band_deg)


def test_at_cruise_speed_the_planned_heading_passes_through_bit_for_bit() -> None:
    law = HeadingLaw()
    assert blend(law.blend_start, law) == 1.0 and blend(law.blend_end, law) == 0.0
    assert blend(0.5 * (law.blend_start + law.blend_end), law) == pytest.approx(0.5)
    wv = Weathervane(law)
    for k in range(500):  # 12 m/s north in a 4 m/s cross wind: the flight path heading, exactly
        yaw = 0.3 + 0.001 * k
        assert wv((12.0 * math.cos(yaw), 12.0 * math.sin(yaw), 0.0), yaw, 0.1, (0.0, -4.0, 0.0), DT) == (yaw, 0.1)
    off = Weathervane(HeadingLaw(weathervane=False))
    assert off((0.0, 0.0, 0.0), 0.7, 0.2, (5.0, 5.0, 0.0), DT) == (0.7, 0.2)


def test_the_law_is_deterministic_and_resets() -> None:
    wind = lambda t: (2.0 * math.sin(t), -3.0 * math.cos(0.7 * t), 0.0)  # noqa: E731
    a, b = fly_law(HeadingLaw(), wind), fly_law(HeadingLaw(), wind)
    assert np.array_equal(a, b)
    wv = Weathervane()
    first = [wv((0, 0, 0), 0.0, 0.0, wind(k * DT), DT) for k in range(300)]
    wv.reset()
    assert [wv((0, 0, 0), 0.0, 0.0, wind(k * DT), DT) for k in range(300)] == first
    assert wrap(math.pi) == -math.pi and wrap(3 * math.pi + 0.1) == pytest.approx(-math.pi + 0.1)


@pytest.mark.parametrize("bad,key", [
    ({"release_speed": 1.5}, "release_speed"), ({"max_rate_deg": 0.0}, "max_rate_deg"),
    ({"dead_band_deg": 95.0}, "dead_band_deg"), ({"blend_end": 1.0}, "blend_end"),
    ({"wind_filter": float("nan")}, "wind_filter"), ({"max_accel_deg": 10.0}, "max_accel_deg"),
    ({"weathervane": 1}, "weathervane"),
])
def test_bad_settings_name_the_key(bad, key) -> None:
    with pytest.raises(HeadingLawError) as e:
        HeadingLaw(**bad).check()
    assert e.value.key == key and key in str(e.value)


# --- through the FMU ---------------------------------------------------------------------------------

def steady_wind(from_deg: float, **controller) -> scenarios.Scenario:
    """20 s hover at heading 0 in a 5 m/s steady wind ([wind]: 1-cosine onset over its default 8 s)."""
    return scenarios.from_dict({"scenario": {"kind": "hover"}, "hover": {"duration": 20.0}, "gust": {"speed": 0.0},
                                "wind": {"speed": 5.0, "from_deg": from_deg}, "controller": controller})


def belly_azimuth(r: np.ndarray, k: int) -> float:
    q = np.array([r[c][k] for c in ("quat_w", "quat_x", "quat_y", "quat_z")])
    b3 = quat_to_dcm(q)[:, 2]
    return math.degrees(math.atan2(b3[1], b3[0]))


@pytest.mark.parametrize("from_deg", [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0])
def test_hover_holds_position_in_a_5_m_s_wind_from_every_direction(from_deg, unpacked) -> None:
    """Starting at heading 0, the vehicle turns its belly into the wind (up to 180 deg) as the wind
    builds up, and holds its position: peak error 0.06 m (from ahead) to 0.24 m (from behind), none at
    the end, no actuator at a limit."""
    res = scenarios.run(steady_wind(from_deg), fmu=unpacked)
    m, r = res.metrics, res.result
    assert r["wind_n"][-1] == pytest.approx(-5.0 * math.cos(math.radians(from_deg)), abs=1e-9)
    assert m["peak_position_error"] < 0.4
    assert m["final_position_error"] < 0.01
    assert m["max_altitude_error"] < 0.2
    assert m["longest_saturation"] < 0.5
    steady = r["time"] >= 10.0  # the wind has been steady for 2 s
    err = np.linalg.norm([r["pos_n"] - r["ref_pos_n"], r["pos_e"] - r["ref_pos_e"], r["pos_d"] - r["ref_pos_d"]],
                         axis=0)
    assert err[steady].max() < 0.05
    # belly into the wind (within the law's dead band), leaning as phi-trim does at 5 m/s
    off = (belly_azimuth(r, r.size - 1) - from_deg + 180.0) % 360.0 - 180.0
    assert abs(off) < res.scenario.controller.dead_band_deg
    assert np.degrees(r["pitch"][steady]).mean() == pytest.approx(44.5, abs=1.0)


def test_without_the_law_the_wind_from_behind_is_refused_and_would_be_lost(unpacked, monkeypatch) -> None:
    """The validation refuses what the controller cannot fly, and it is right: forced to fly, the vehicle
    holding its heading in a 5 m/s wind from behind is lost (tens of metres)."""
    sc = steady_wind(180.0, weathervane=False)
    with pytest.raises(scenarios.ScenarioError) as e:
        scenarios.validate(sc)
    assert "the air would come from behind at 5.00 m/s" in str(e.value) and "weathervane = true" in str(e.value)
    monkeypatch.setattr(validation, "MAX_TAILWIND", 1e9)
    res = scenarios.run(sc, fmu=unpacked)
    assert res.metrics["peak_position_error"] > 10.0


def test_the_sequence_form_is_the_per_sample_law_bit_for_bit() -> None:
    """Weathervane.run (the plan's headings in one loop) is __call__ sample by sample, bitwise: gusty
    wind through the hysteresis and the dead band, both vane offsets, planned speeds through the
    blend, and motors-off samples where the state waits."""
    rng = np.random.default_rng(7)
    n, dt = 3000, 0.01
    t = np.arange(n) * dt
    wind = np.column_stack([3.0 * np.sin(0.4 * t) + rng.normal(0, 0.8, n), 2.0 * np.cos(0.23 * t) + rng.normal(0, 0.8, n),
                            np.zeros(n)])
    vel = np.column_stack([np.clip(t - 10.0, 0.0, 6.0), 0.5 * np.sin(0.1 * t), np.zeros(n)])
    yaw = 0.3 * np.sin(0.05 * t)
    rate = np.gradient(yaw, dt)
    vane = np.where((t > 5.0) & (t < 15.0), math.pi / 2, 0.0)
    cut = (t > 20.0) & (t < 21.0)
    a, b = Weathervane(HeadingLaw()), Weathervane(HeadingLaw())
    seq = a.run(vel, yaw, rate, wind, dt, vane_offset=vane, cut=cut)
    one = [float(yaw[k]) if cut[k] else b(vel[k], float(yaw[k]), float(rate[k]), wind[k], dt, float(vane[k]))[0]
           for k in range(n)]
    assert seq == one
    assert max(abs(x - float(y)) for x, y in zip(seq, yaw)) > 0.5   # the law did turn the vehicle
    assert (a.wind_n, a.wind_e, a.target, a.engaged, a.offset, a.rate) == (b.wind_n, b.wind_e, b.target, b.engaged,
                                                                           b.offset, b.rate)
