"""The four closed-loop scenarios fly through the FMU with figures that mean flight, and the
transition is robust to +-20 % on mass, inertia, kf and Cd0 (controller designed on the nominal
vehicle, the FMU flying the perturbed one)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tailsitter_fmu.flight import scenarios
from tailsitter_fmu.flight.control import TrimTable
from tailsitter_fmu.flight.phases import CODES, PHASE_COLUMN, phase_name, reference_of
from tailsitter_fmu.parameters import default_parameters
from tailsitter_fmu.simulation import read_result
from tailsitter_fmu.variables import INPUTS, OUTPUTS

P = default_parameters()
# "No actuator pinned at a limit for long": a controller that rides a limit for more than half a
# second has lost the authority it was designed with (deadstick excepted: the cut is the point).
MAX_SATURATION = 0.5


_RESULTS: dict[str, scenarios.ScenarioResult] = {}


@pytest.fixture
def flown(unpacked, request):
    """flown(name): the built-in scenario's result, flown once per session (the mission through the
    command line: the session's mission_flight)."""
    def get(name: str) -> scenarios.ScenarioResult:
        if name == "mission":
            return request.getfixturevalue("mission_flight")[0]
        if name not in _RESULTS:
            _RESULTS[name] = scenarios.run(scenarios.load(name), fmu=unpacked)
        return _RESULTS[name]
    return get


@pytest.mark.parametrize("name", scenarios.KINDS)
def test_every_scenario_records_every_output_and_input(name, flown) -> None:
    """FMPy's layout (time, every output, every input), then the phase and the setpoint columns."""
    r = flown(name).result
    assert r.dtype.names == ("time", *OUTPUTS, *INPUTS, PHASE_COLUMN, *scenarios.REF_COLUMNS)
    assert r.dtype == scenarios.RESULT_DTYPE
    assert np.all(np.isfinite(r.view((float, len(r.dtype.names)))[:, :1 + len(OUTPUTS) + len(INPUTS) + 1]))
    assert np.allclose(np.diff(r["time"]), 0.01)
    assert all(reference_of(c) in r.dtype.names for c in scenarios.REF_COLUMNS)  # the viewer's convention


PHASE_AT = {  # scenario: [(time, phase name)] from the built-in files' timings
    "hover": [(0.0, "hover"), (10.0, "hover"), (20.0, "hover")],
    "transition": [(0.0, "hover"), (2.99, "hover"), (3.0, "transition"), (10.99, "transition"), (11.0, "cruise"),
                   (20.99, "cruise"), (21.0, "back-transition"), (26.99, "back-transition"), (27.0, "hover"),
                   (35.0, "hover")],
    "turn": [(0.0, "cruise"), (2.99, "cruise"), (3.0, "turn"), (15.0, "turn"), (16.49, "turn"), (16.5, "cruise"),
             (21.5, "cruise")],
    "deadstick": [(0.0, "cruise"), (1.99, "cruise"), (2.0, "deadstick"), (42.0, "deadstick")],
    "mission": [(0.0, "ground"), (1.99, "ground"), (2.0, "takeoff"), (6.24, "takeoff"), (6.25, "climb"),
                (18.44, "climb"), (18.45, "transition"), (26.44, "transition"), (26.45, "cruise"), (74.44, "cruise"),
                (74.45, "back-transition"), (87.44, "back-transition"), (87.45, "descent"), (117.14, "descent"),
                (117.15, "landing"), (125.64, "landing"), (125.65, "ground"), (127.64, "ground")],
}


@pytest.mark.parametrize("name", scenarios.KINDS)
def test_phase_and_reference_columns(name, flown) -> None:
    """Phase codes at the right times; ref_pos / ref_vel are the plan; the attitude and airspeed
    references are what the vehicle tracks (to within the tracking errors of the figures)."""
    res = flown(name)
    r, pl = res.result, res.plan
    for t, phase in PHASE_AT[name]:
        k = int(round(t / 0.01))
        assert r["time"][k] == pytest.approx(t) and phase_name(r[PHASE_COLUMN][k]) == phase, (t, phase)
    ctl = ~pl.cut
    for j, axis in enumerate("ned"):
        assert np.array_equal(r[f"ref_pos_{axis}"][ctl], pl.pos[ctl, j])
        assert np.array_equal(r[f"ref_vel_{axis}"][ctl], pl.vel[ctl, j])
    refs = np.stack([r[c] for c in scenarios.REF_COLUMNS], axis=1)
    assert np.all(np.isfinite(refs[ctl])) and np.all(np.isnan(refs[~ctl]))  # no setpoint after a cut
    pos = np.stack([r["pos_n"], r["pos_e"], r["pos_d"]], axis=1)
    ref = np.stack([r["ref_pos_n"], r["ref_pos_e"], r["ref_pos_d"]], axis=1)
    assert np.linalg.norm(pos - ref, axis=1)[ctl].max() == pytest.approx(res.metrics["max_position_error"])
    steady = ctl & (np.abs(np.degrees(r["ref_pitch"])) < 80.0)  # ZYX roll and yaw are undefined near hover
    if name == "mission":   # in turbulence: the attitude follows the gusts (tests/test_mission.py)
        steady = ctl & (r[PHASE_COLUMN] == CODES["cruise"])
        err = np.angle(np.exp(1j * (r["pitch"][steady] - r["ref_pitch"][steady])))
        assert np.degrees(np.abs(err)).max() < 10.0
    elif name == "hover":
        steady = ctl
        lean = math.degrees(TrimTable.build(P).at(5.0).theta)  # the feedforward leans to the trim at the gust's speed
        assert np.degrees(r["ref_pitch"]).min() == pytest.approx(lean, abs=0.5)
        assert np.degrees(r["pitch"]).min() < lean  # and the feedback leans further while the gust pushes
    else:
        for a in ("roll", "pitch", "yaw"):
            err = np.angle(np.exp(1j * (r[a][steady] - r[f"ref_{a}"][steady])))
            assert np.degrees(np.abs(err)).max() < 3.0, a
        assert np.abs(r["airspeed"][steady] - r["ref_airspeed"][steady]).max() < 0.5
    if name == "turn":
        assert np.degrees(np.abs(r["ref_roll"])).max() == pytest.approx(res.metrics["max_bank_deg"], abs=1.5)
    if name == "transition":
        cru = r[PHASE_COLUMN] == CODES["cruise"]
        assert np.degrees(r["ref_pitch"][cru]).mean() == pytest.approx(res.metrics["cruise_pitch_deg"], abs=0.2)
        assert r["ref_airspeed"][cru] == pytest.approx(12.0, abs=1e-6)


def test_hover_holds_position_through_a_5_m_s_gust(flown) -> None:
    res = flown("hover")
    m, r = res.metrics, res.result
    assert res.scenario.gust.speed == 5.0
    assert r["wind_n"].min() == pytest.approx(-5.0)  # the gust really blew, from ahead (north)
    assert r["airspeed"].max() > 4.5
    # 1 m peak: a metre of drift for a 5 m/s gust (as strong as 40 % of the cruise speed) on a 0.44 kg
    # vehicle is the bound a user would accept in hover; 0.1 m at the end: the integrator removed it.
    assert m["peak_position_error"] < 1.0
    assert m["final_position_error"] < 0.1
    assert m["max_altitude_error"] < 0.5
    assert m["min_pitch_deg"] < 60.0  # it leaned into the wind (phi-trim at 5 m/s: ~44.5 deg)
    assert m["longest_saturation"] < MAX_SATURATION


def test_transition_to_cruise_and_back(flown) -> None:
    res = flown("transition")
    m, r, sc = res.metrics, res.result, res.scenario
    # complete: within 0.5 m/s of the cruise speed within the 8 s ramp plus 2 s
    assert m["transition_time"] < sc.spec.accel_time + 2.0
    # cruise: holds speed and altitude (|V - 12| < 0.5 m/s, |altitude error| < 1 m)
    assert m["cruise_speed_error"] < 0.5
    assert m["cruise_altitude_error"] < 1.0
    assert m["cruise_pitch_deg"] == pytest.approx(9.8, abs=1.5)  # the phi-trim pitch at 12 m/s
    # back in hover at the end: on the reference point within 0.3 m, still, nose up
    assert m["final_position_error"] < 0.3
    assert m["final_speed"] < 0.1
    assert m["final_pitch_deg"] > 85.0
    assert m["back_transition_time"] < sc.spec.decel_time + 4.0
    # the reference was followed all along, not only at the end
    assert m["max_position_error"] < 1.0
    assert m["longest_saturation"] < MAX_SATURATION
    assert r["pitch"].min() < math.radians(15) and r["pitch"][0] == pytest.approx(math.pi / 2)


def test_coordinated_climbing_turn(flown) -> None:
    res = flown("turn")
    m = res.metrics
    assert m["heading_change_deg"] == pytest.approx(m["heading_change_requested_deg"], abs=5.0)
    assert m["altitude_gained"] == pytest.approx(m["altitude_requested"], abs=1.0)
    assert m["altitude_requested"] > 5.0
    # coordinated: sideslip below 3 deg while banking ~20 deg
    assert m["max_sideslip_deg"] < 3.0
    assert m["max_bank_deg"] > 10.0
    assert m["max_speed_error"] < 1.0
    assert m["max_position_error"] < 1.0
    assert m["longest_saturation"] < MAX_SATURATION
    # lateral dynamics exercised: the vehicle really went around (east excursion ~ the turn diameter)
    r = res.result
    assert r["pos_e"].max() > 20.0


def test_deadstick_falls_to_the_terminal_state_of_lemma_III_1(flown) -> None:
    res = flown("deadstick")
    m, r = res.metrics, res.result
    vt = math.sqrt(2 * P["mass"] * P["g"] / (P["rho"] * P["wing_area"] * P["Cd0"]))
    assert vt == pytest.approx(28.2, abs=0.05)
    assert m["terminal_speed"] == pytest.approx(vt, rel=0.01)
    assert m["final_vel_d"] == pytest.approx(vt, rel=0.01)  # straight down
    assert m["final_pitch_deg"] < -85.0  # nose down
    cut = r["time"] >= res.scenario.spec.cut_time
    assert np.all(r["omega1"][cut] == 0) and np.all(r["delta1"][cut] == 0)
    assert m["longest_saturation"] < MAX_SATURATION  # before the cut


def test_cli_writes_the_csv_and_a_summary(unpacked, fmu_path, tmp_path, capsys) -> None:
    from tailsitter_fmu.cli import main

    out = tmp_path / "hover.csv"
    sc = tmp_path / "short.toml"
    sc.write_text('[scenario]\nkind = "hover"\n[hover]\nduration = 6.0\n[gust]\nspeed = 3.0\nhold = 1.0\n')
    assert main(["simulate", str(sc), "--out", str(out), "--fmu", str(fmu_path), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "peak position error" in text and "wrote" in text
    r = read_result(out)
    assert r.size == 601 and set(OUTPUTS + INPUTS) <= set(r.dtype.names)
    assert r["wind_n"].min() == pytest.approx(-3.0)


ROBUST = [(k, f) for k in ("mass", "inertia", "kf", "Cd0") for f in (0.8, 1.2)]


@pytest.mark.parametrize("what,factor", ROBUST, ids=[f"{k}x{f}" for k, f in ROBUST])
def test_transition_is_robust_to_20_percent_model_error(what, factor, unpacked) -> None:
    keys = ("Jxx", "Jyy", "Jzz") if what == "inertia" else (what,)
    sim = {k: P[k] * factor for k in keys}
    res = scenarios.run(scenarios.load("transition"), fmu=unpacked, params=sim, design_params={})
    assert res.params["mass"] == P["mass"] * (factor if what == "mass" else 1.0)  # the FMU flew the perturbed one
    m = res.metrics
    # same bounds as nominal: the integrators absorb the trim mismatch
    assert m["transition_time"] < 10.0
    assert m["cruise_speed_error"] < 0.5
    assert m["cruise_altitude_error"] < 1.0
    assert m["final_position_error"] < 0.3
    assert m["final_pitch_deg"] > 85.0
    assert m["max_position_error"] < 1.0
    assert m["longest_saturation"] < MAX_SATURATION
