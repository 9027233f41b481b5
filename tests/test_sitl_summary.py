"""The SITL flight's figures from synthetic rows with known answers: take-off and touchdown times, the
drift in the VTOL phases, the circuit's airspeed, the touchdown, upright or not; the crash criteria; the
phase of ArduPilot's MAVLink state; the session's wait for late telemetry."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from tailsitter_fmu.flight.phases import CODES
from tailsitter_fmu.sitl.mavlink import VehicleState, mavlink
from tailsitter_fmu.sitl.session import RECORD_COLUMNS, find_crash, phase_of, tilt_deg
from tailsitter_fmu.sitl.summary import summarise

IX = {n: i for i, n in enumerate(RECORD_COLUMNS)}
DT = 0.01


def quat_of_pitch(theta: float) -> tuple[float, float, float, float]:
    return (math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0)


def flight(final_pitch_deg: float = 90.0) -> np.ndarray:
    """0-10 s standing; climbs at 1 m/s until 20 s (phase takeoff), cruises at 12-14 m/s in fixed wing 25-60 s
    (the landing item from 55 s), descends, touches down at 1.2 m/s down at t = 80 s 0.5 m from the take-off
    point, then stands (at final_pitch_deg)."""
    t = np.arange(0, 90 + DT / 2, DT)
    r = np.zeros((t.size, len(RECORD_COLUMNS)))
    r[:, 0] = t
    h = np.clip(t - 10.0, 0.0, 10.0) - np.clip(t - 70.0, 0.0, 10.0)
    r[:, IX["ground_clearance"]] = h
    r[:, IX["pos_d"]] = -h - 0.18
    r[:, IX["ground_force"]] = np.where(h <= 0.0, 4.3, 0.0)
    r[:, IX["vel_d"]] = np.where((t > 70) & (t < 80), 1.2, 0.0)
    r[:, IX["pos_n"]] = np.where(t >= 80, 0.5, 0.0) + 100.0 * np.sin(np.pi * np.clip((t - 25) / 40, 0, 1))
    q = np.array(quat_of_pitch(math.radians(90.0)))
    r[:, [IX[f"quat_{c}"] for c in "wxyz"]] = q
    r[(t >= 22) & (t < 60), IX["quat_w"]:IX["quat_z"] + 1] = quat_of_pitch(math.radians(5.0))   # on the wing
    r[t >= 85, IX["quat_w"]:IX["quat_z"] + 1] = quat_of_pitch(math.radians(final_pitch_deg))
    ph = np.full(t.size, CODES["ground"], dtype=float)
    ph[(t >= 10) & (t < 20)] = CODES["takeoff"]
    ph[(t >= 20) & (t < 25)] = CODES["transition"]
    ph[(t >= 25) & (t < 60)] = CODES["cruise"]
    ph[(t >= 60) & (t < 62)] = CODES["back-transition"]
    ph[(t >= 62) & (t < 80)] = CODES["landing"]
    r[:, IX["phase"]] = ph
    r[:, IX["airspeed"]] = np.where(ph == CODES["cruise"], 12.0 + 2.0 * np.sin(t), 0.0)
    r[:, IX["ap_mission_seq"]] = np.where(t < 55, 2, 5)
    return r


TEXTS = [(22.5, "Transition FW done"), (61.5, "Transition VTOL done"), (74.0, "Land final started")]


def test_the_figures_of_a_flight_with_known_answers() -> None:
    s = summarise(flight(), TEXTS, 9.0)
    assert s.takeoff_time == pytest.approx(10.01)      # the first sample off the ground
    assert s.landing_time == pytest.approx(80.0)       # the first contact after 0.3 m clearance
    assert s.flight_time == pytest.approx(69.99)
    assert s.transition_start == pytest.approx(20.0) and s.transition_time == pytest.approx(2.5)
    assert s.back_transition_time == pytest.approx(1.5)
    assert s.touchdown_speed == pytest.approx(1.2) and s.touchdown_tilt_deg == pytest.approx(0.0, abs=1e-6)
    assert s.landing_distance == pytest.approx(0.5) and s.rest_distance == pytest.approx(0.5)
    # drift: the take-off (0) and the final descent from 74 s (the circuit is back home by 65 s)
    assert s.max_hover_drift == pytest.approx(0.5)
    # the circuit: fixed wing from 30 s (5 s after it begins) until the landing item at 55 s
    t = np.arange(30.0, 55.0 - DT / 2, DT)
    assert s.cruise_airspeed == pytest.approx(np.mean(12.0 + 2.0 * np.sin(t)), abs=0.01)
    assert s.min_cruise_airspeed == pytest.approx(10.0, abs=1e-3)
    assert s.max_altitude == pytest.approx(10.0)
    assert s.real_time_factor == pytest.approx(10.0)
    assert s.landed_upright


def test_a_late_label_does_not_put_the_back_transition_into_the_circuit() -> None:
    """The autopilot's state reaches the bridge late (UDP, a loaded machine): rows still labelled cruise
    and the circuit's mission item while the nose is already pitched up and the airspeed falls are not the
    circuit's (seen: a PX4 flight's lowest circuit airspeed 2.5 m/s)."""
    r = flight()
    late = (r[:, 0] >= 54.0) & (r[:, 0] < 55.0)
    r[late, IX["quat_w"]:IX["quat_z"] + 1] = quat_of_pitch(math.radians(70.0))
    r[late, IX["airspeed"]] = 2.5
    s = summarise(r, TEXTS, 9.0)
    assert s.min_cruise_airspeed == pytest.approx(10.0, abs=1e-3)
    r[late, IX["quat_w"]:IX["quat_z"] + 1] = quat_of_pitch(math.radians(30.0))   # still on the wing: counted
    assert summarise(r, TEXTS, 9.0).min_cruise_airspeed == pytest.approx(2.5)


def test_a_late_take_off_label_does_not_put_the_transition_into_the_vtol_drift() -> None:
    """The take-off label still on rows after the nose has pitched over (seen in CI: a PX4 campaign flight's
    drift 38 m in calm air, 0.8 m flown again): the VTOL take-off ends when the nose is more than HOVER_TILT
    from the vertical."""
    r = flight()
    late = (r[:, 0] >= 20.0) & (r[:, 0] < 30.0)
    r[late, IX["phase"]] = CODES["takeoff"]
    assert 30.0 < r[r[:, 0] < 30.0, IX["pos_n"]].max() < 40.0      # where it is when the label ends
    assert summarise(r, TEXTS, 9.0).max_hover_drift == pytest.approx(0.5)
    # a lean within HOVER_TILT is still the take-off: the drift while leaning 40 deg counts
    lean = (r[:, 0] >= 15.0) & (r[:, 0] < 16.0)
    r[lean, IX["quat_w"]:IX["quat_z"] + 1] = quat_of_pitch(math.radians(50.0))
    r[lean, IX["pos_n"]] = 3.0
    assert summarise(r, TEXTS, 9.0).max_hover_drift == pytest.approx(3.0)


def test_lying_down_at_the_end_is_not_landed_upright() -> None:
    s = summarise(flight(final_pitch_deg=10.0), TEXTS, 9.0)
    assert s.final_tilt_deg == pytest.approx(80.0) and not s.landed_upright


def test_crashes_are_found_where_they_happen() -> None:
    r = flight()
    assert find_crash(r, IX) is None
    r[r[:, 0] >= 85, IX["quat_w"]:IX["quat_z"] + 1] = quat_of_pitch(0.0)      # lies flat on the ground
    c = find_crash(r, IX)
    assert c.time == pytest.approx(85.0) and "90 deg from upright" in c.reason
    r = flight()
    k = np.flatnonzero(r[:, 0] >= 80)[0]
    r[k, IX["vel_d"]] = 5.0                                                  # hits the ground at 5 m/s
    c = find_crash(r, IX)
    assert c.time == pytest.approx(80.0) and "5.0 m/s" in c.reason


def test_the_tilt_is_the_nose_from_the_vertical() -> None:
    rows = np.zeros((3, len(RECORD_COLUMNS)))
    for k, pitch in enumerate((90.0, 45.0, -90.0)):
        rows[k, IX["quat_w"]:IX["quat_z"] + 1] = quat_of_pitch(math.radians(pitch))
    np.testing.assert_allclose(tilt_deg(rows, IX), [0.0, 45.0, 180.0], atol=1e-9)


def test_the_phase_of_ardupilot_s_state() -> None:
    cmds = [16, mavlink.MAV_CMD_NAV_VTOL_TAKEOFF, 16, mavlink.MAV_CMD_NAV_VTOL_LAND]
    s = VehicleState(armed=False)
    assert phase_of(s, cmds) == CODES["ground"]
    s = VehicleState(armed=True, landed_state=mavlink.MAV_LANDED_STATE_IN_AIR, vtol_state=mavlink.MAV_VTOL_STATE_MC)
    assert phase_of(s, cmds) == CODES["hover"]
    s.mission_seq = 1
    assert phase_of(s, cmds) == CODES["takeoff"]
    s.mission_seq = 3
    assert phase_of(s, cmds) == CODES["landing"]
    for vtol, name in ((mavlink.MAV_VTOL_STATE_TRANSITION_TO_FW, "transition"), (mavlink.MAV_VTOL_STATE_FW, "cruise"),
                       (mavlink.MAV_VTOL_STATE_TRANSITION_TO_MC, "back-transition")):
        s.vtol_state = vtol
        assert phase_of(s, cmds) == CODES[name]
    s.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
    assert phase_of(s, cmds) == CODES["ground"]


def test_the_live_view_gets_no_row_after_the_flight_s_end() -> None:
    """What the bridge steps while the autopilot shuts down (after the flight's end) is neither in the CSV
    (flight.py) nor handed to the live view."""
    from tailsitter_fmu.sitl.core import RECORDED
    from tailsitter_fmu.sitl.session import Session

    class Bridge:   # (the bridge's clock: its status.t)
        status = SimpleNamespace(t=1.2)

    got: list[np.ndarray] = []
    s = Session(Bridge(), lambda: None, got.append)
    rows = np.zeros((20, len(RECORDED) + 1))
    rows[:, 0] = np.arange(20) * 0.1          # t = 0 ... 1.9 s
    s._keep(rows[:10])
    assert s.end_feed() == 1.2
    s._keep(rows[10:])
    fed = np.concatenate(got)[:, 0]
    assert fed[-1] == pytest.approx(1.2) and len(fed) == 13 and len(s.rows()) == 20


def test_the_bridge_waits_for_the_autopilot_s_late_telemetry(monkeypatch: pytest.MonkeyPatch) -> None:
    """Session.keep_up: no chunk is served while the autopilot's clock (its SYSTEM_TIME) is more than the lag
    behind the bridge's; a telemetry that does not come is waited for LAG_WAIT at most per chunk (counted
    late); keep_up(None) ends the waits."""
    import time

    from tailsitter_fmu.sitl import session as session_mod
    from tailsitter_fmu.sitl.core import RECORDED, Served
    from tailsitter_fmu.sitl.session import Session

    state = VehicleState()
    state.clock = 1.0

    class Bridge:   # one 0.1 s chunk per call, as fast as asked
        status = SimpleNamespace(t=0.0, packets=0)

        def serve(self, t_until: float, timeout: float, wall: float) -> tuple[Served, np.ndarray]:
            self.status.t = round(t_until, 6)
            self.status.packets += 1
            row = np.zeros((1, len(RECORDED) + 1))
            row[0, 0] = self.status.t
            return Served.CHUNK_DONE, row

    def until(cond, what: str) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + 20.0
        while not cond():
            assert time.monotonic() < deadline, what
            time.sleep(0.002)

    b = Bridge()
    monkeypatch.setattr(session_mod, "LAG_WAIT", 60.0)
    s = Session(b, lambda: state)
    s.keep_up(0.3)
    s.start()
    try:
        for clock in (1.0, 2.0, 2.55):
            state.clock = clock
            until(lambda: b.status.t >= clock + 0.3 - 1e-9, "the bridge reaches the lag")
            time.sleep(0.2)
            assert clock + 0.3 <= b.status.t <= clock + 0.4 + 1e-9     # (the check is between 0.1 s chunks)
        assert s.lag_waits >= 3 and s.late_chunks == 0
        monkeypatch.setattr(session_mod, "LAG_WAIT", 0.02)           # the telemetry stops coming
        until(lambda: b.status.t > 4.0, "the bridge goes on after LAG_WAIT")
        assert s.late_chunks >= 10
        s.keep_up(None)
        until(lambda: b.status.t > 200.0, "no more waits")
    finally:
        s.stop()
