"""The ``mission`` scenario: from the ground and back, with the FMU's actuator dynamics and ground
contact on.  The built-in flight (light turbulence) is flown once per session, end to end through the
command line (conftest.mission_flight); a steady 5 m/s wind from 8 directions flies the direction-
dependent part of the mission (standing, take-off, climb, the start of the transition into the wind):
the rest, flown along the runway into the wind, is the same whatever the direction (a whole mission in
that wind: docs/control.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tailsitter_fmu.flight import scenarios
from tailsitter_fmu.flight.metrics import tilt_deg
from tailsitter_fmu.flight.mission import mission_times, standing_offsets
from tailsitter_fmu.flight.phases import CODES, PHASE_COLUMN, phase_name
from tailsitter_fmu.studies.kinds import SCENARIO_METRICS

ORDER = ("ground", "takeoff", "climb", "transition", "cruise", "back-transition", "descent", "landing", "ground")


def test_the_mission_takes_off_flies_the_circuit_and_lands_on_its_tail(mission_flight) -> None:
    res, csv, text = mission_flight
    m, r, pl = res.metrics, res.result, res.plan
    assert csv.is_file() and "touchdown at" in text and "wrote" in text
    # the FMU's features were on: the lags (the actual propeller speed trails its command at lift-off) and
    # the ground (the vehicle stood on it before and after)
    assert res.params["actuator_dynamics"] == 1 and res.params["ground_contact"] == 1
    k0 = int(np.argmax(r["omega2"] > 0))
    assert r["omega2_act"][k0] == 0.0 and r["omega2_act"][k0 + 1] < r["omega2"][k0]
    assert r["ground_force"][0] == pytest.approx(res.params["mass"] * res.params["g"], rel=1e-6)
    assert res.scenario.turbulence.on
    # every phase, in the order of the issue
    codes = r[PHASE_COLUMN]
    seq = [phase_name(c) for i, c in enumerate(codes) if i == 0 or c != codes[i - 1]]
    assert tuple(seq) == ORDER
    # lift-off once the motors spun up; the reference was followed (turbulence included)
    assert 2.0 < m["liftoff_time"] < 2.5
    assert m["max_tracking_error"] < 1.0 and m["cruise_max_position_error"] < 0.5
    # the circuit went somewhere: two 180 deg turns, 2 R = 2 x 12 / (15 deg/s) = 92 m apart
    assert np.ptp(r["pos_e"]) > 80.0 and np.ptp(r["pos_n"]) > 80.0
    # touchdown on the tail, slowly, where planned
    assert 0.05 < m["touchdown_vertical_speed"] < 0.6            # landing_rate = 0.4 m/s asked
    assert m["touchdown_horizontal_speed"] < 0.3
    assert m["touchdown_tilt_deg"] < 10.0
    assert m["touchdown_position_error"] < 0.3
    assert abs(m["touchdown_time"] - pl.phases["touchdown"]) < 1.0
    assert m["max_penetration"] < 0.01                              # the ground holds: < 1 cm
    assert m["final_tilt_deg"] < 5.0                                 # and it still stands at the end
    assert m["longest_saturation"] < 1.5
    assert set(SCENARIO_METRICS["mission"]) <= set(m)


def test_the_mission_plan_stands_in_equilibrium_and_closes_the_circuit() -> None:
    sc = scenarios.load("mission")
    p, table = scenarios.validate(sc)
    pl = scenarios.plan(sc, table, p)
    T = pl.phases
    h_cg, sink = standing_offsets(p)
    assert h_cg == pytest.approx(0.1785) and sink == pytest.approx(p["mass"] * p["g"] / 4000.0)
    assert pl.pos[0, 2] == pytest.approx(p["ground_d"] - h_cg + sink)      # the standing equilibrium
    assert np.all(pl.cut[pl.t < T["takeoff"] - 1e-9]) and np.all(pl.cut[pl.t >= T["ground_after"] - 1e-9])
    assert not np.any(pl.cut[(pl.t >= T["takeoff"]) & (pl.t < T["ground_after"] - 1e-6)])
    k = int(np.searchsorted(pl.t, T["hover_after"]))
    assert np.hypot(pl.pos[k, 0], pl.pos[k, 1]) < 1e-6                     # back over the take-off point
    assert pl.pos[-1, 2] == pl.pos[0, 2]                                    # and down on the ground
    assert np.max(-pl.pos[:, 2] + p["ground_d"] - h_cg) == pytest.approx(
        sc.spec.cruise_height + 2 * sc.spec.back_climb_rate * sc.spec.decel_time / math.pi, rel=1e-3)
    # the wing tip into the wind near the ground (take-off, descent, landing), the belly elsewhere
    near = (pl.phase == CODES["takeoff"]) | (pl.phase == CODES["descent"]) | (pl.phase == CODES["landing"])
    assert np.all(pl.vane_offset[near] == math.radians(90.0)) and np.all(pl.vane_offset[~near & ~pl.cut] == 0.0)
    assert sc.duration == pytest.approx(mission_times(sc.spec)["end"])


class _Enough(Exception):
    pass


def _first_part(frm: float, unpacked, until: float) -> np.ndarray:
    """The mission in a steady 5 m/s wind from ``frm`` deg (no turbulence), flown until ``until`` s."""
    sc = scenarios.with_settings(scenarios.load("mission"), {"turbulence.intensity": "none", "wind.speed": 5.0,
                                                             "wind.from_deg": frm})
    rows: list[np.ndarray] = []

    def keep(chunk: np.ndarray) -> None:
        rows.append(chunk.copy())
        if chunk["time"][-1] >= until:
            raise _Enough

    with pytest.raises(_Enough):
        scenarios.run(sc, fmu=unpacked, on_rows=keep)
    return np.concatenate(rows)


FROM = [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]


@pytest.mark.parametrize("frm", FROM)
def test_a_5_m_s_wind_from_any_direction_take_off_climb_and_turn_into_it(frm, unpacked) -> None:
    """The vehicle stands facing north and lifts off; the heading law turns a wing tip into the rising
    wind for the take-off, the belly into it for the climb, and the transition starts into the wind
    (the runway): the part of the mission that depends on where the wind comes from.  Validation
    accepts every direction (the wind rises over 8 s: the law turns faster than it builds up)."""
    T = mission_times(scenarios.load("mission").spec)
    r = _first_part(frm, unpacked, T["transition"] + 2.5)
    t = r["time"]
    ctl = ~np.isnan(r["ref_pos_n"])
    err = np.linalg.norm(np.stack([r[f"pos_{a}"] - r[f"ref_pos_{a}"] for a in "ned"], axis=1), axis=1)
    assert err[ctl].max() < 0.5, frm
    assert tilt_deg(r)[t < T["takeoff"]].max() < 0.5    # stood on its tail until the take-off (the springs give a little)
    # belly into the wind at the end of the climb: the air comes from the belly side (b3)
    k = int(np.searchsorted(t, T["transition"] - 0.5))
    psi = math.radians(frm)
    source = np.array([math.cos(psi), math.sin(psi)])                    # where the wind comes from
    q = np.array([r["quat_w"][k], r["quat_x"][k], r["quat_y"][k], r["quat_z"][k]])
    w, x, y, z = q / np.linalg.norm(q)
    b3 = np.array([2 * (x * z + w * y), 2 * (y * z - w * x)])            # horizontal part of b3 in NED
    assert float(b3 @ source) / np.linalg.norm(b3) > math.cos(math.radians(15.0)), frm
    # and the transition accelerates into the wind (the runway heading)
    k = int(np.searchsorted(t, T["transition"] + 2.5)) - 1
    v = np.array([r["vel_n"][k], r["vel_e"][k]])
    assert float(v @ source) > 0.9 * np.linalg.norm(v) > 1.0, frm


@pytest.mark.parametrize("settings,extra,what", [
    ({}, {"ground_contact": 0}, "needs ground_contact = 1"),
    ({"mission.landing_rate": -0.4}, {}, "landing_rate"),
    ({"mission.cruise_height": 4.0}, {}, "cruise_height"),
    ({"mission.approach_height": 40.0}, {}, "approach_height"),
    ({"mission.back_climb_end": 0.0}, {}, "back_climb_end"),
    ({"mission.vane_offset_deg": 200.0}, {}, "vane_offset_deg"),
    ({"mission.turn_ramp": 20.0}, {}, "turn_ramp"),
    ({"scenario.altitude": 30.0}, {}, "altitude does not apply"),
    ({"mission.into_wind": 1}, {}, "true or false"),
])
def test_bad_mission_settings_are_refused_before_flying(settings, extra, what) -> None:
    with pytest.raises(scenarios.ScenarioError, match=what):
        sc = scenarios.with_settings(scenarios.load("mission"), settings)
        scenarios.validate(sc, extra)
