"""The SITL bridge's files: the mixer (servo outputs to model inputs), waypoint files, the settings file
(wind, turbulence, parameters), the shipped MAVion files; each bad input refused naming the problem."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.flight.settings import ScenarioError
from tailsitter_fmu.flight.turbulence import intensities
from tailsitter_fmu.sitl import mission
from tailsitter_fmu.sitl.environment import load_environment, parse_environment, wind_table, with_wind
from tailsitter_fmu.sitl.flight import data_file, standing_heading
from tailsitter_fmu.sitl.mixer import MixerError, default_mixer_text, load_mixer, parse_mixer

MAVION = tomllib.loads(default_mixer_text())


def test_the_mavion_mixer_is_linear_in_pwm_and_clamped_at_its_ends() -> None:
    m = load_mixer()
    pwm = np.array([[1000, 2000, 900, 2100], [1500, 1500, 1500, 1500], [1250, 1750, 1400, 1600]], dtype=float)
    out = m.inputs(pwm)
    # omega1 omega2 delta1 delta2 from SERVO3, SERVO4, SERVO1, SERVO2
    np.testing.assert_allclose(out[0], [0.0, 850.0, 0.5, -0.5])   # SERVO3 below 1000: stopped; the others at the ends
    np.testing.assert_allclose(out[1], [-425.0, 425.0, 0.0, 0.0])
    np.testing.assert_allclose(out[2], [-340.0, 510.0, 0.25, -0.25])
    assert [c.servo for c in m.channels] == [3, 4, 1, 2]


def test_the_mixer_matches_the_parameter_file_s_servo_functions() -> None:
    """mavion.parm's SERVOn_FUNCTION: 73/74 throttle left/right, 77/78 elevon left/right, as the mixer reads them."""
    funcs = {}
    for line in data_file("mavion.parm").read_text().splitlines():
        f = line.split()
        if f and f[0].startswith("SERVO") and f[0].endswith("_FUNCTION"):
            funcs[int(f[0][5:-9])] = int(float(f[1]))
    m = load_mixer()
    want = {"omega1": 73, "omega2": 74, "delta1": 77, "delta2": 78}
    assert {c.name: funcs[c.servo] for c in m.channels} == want


@pytest.mark.parametrize("change, words", [
    (lambda d: d.update(omega3={"servo": 5}), ["unknown output 'omega3'"]),
    (lambda d: d.pop("delta2"), ["no [delta2] table"]),
    (lambda d: d["omega1"].update(servo=33), ["[omega1] servo = 33"]),
    (lambda d: d["omega1"].update(servo=4), ["omega1 and omega2 both read SERVO4"]),
    (lambda d: d["omega1"].update(direction=2), ["[omega1] direction = 2 must be 1 or -1"]),
    (lambda d: d["omega1"].update(pwm_max=900), ["pwm_max = 900 must be above pwm_min = 1000"]),
    (lambda d: d["delta1"].update(sign=0), ["[delta1] sign = 0"]),
    (lambda d: d["delta1"].update(deflection=float("nan")), ["deflection = nan is not a finite number"]),
    (lambda d: d["delta1"].pop("pwm_trim"), ["[delta1] lacks 'pwm_trim'"]),
    (lambda d: d["delta1"].update(trim=1500), ["[delta1] has unknown key 'trim'"]),
    (lambda d: d.update(accept=[2000, 1000]), ["accept = [2000, 1000]"]),
    (lambda d: d["delta1"].update(deflection=1e9), ["[delta1] deflection = 1e+09 rad must be > 0 and at most pi/2"]),
    (lambda d: d["omega2"].update(omega_at_max=1e30), ["[omega2] omega_at_max = 1e+30 rad/s must be > 0 and at most "
                                                      "10000 rad/s"]),
])
def test_bad_mixer_files_are_refused_naming_the_problem(change, words) -> None:
    import copy

    d = copy.deepcopy(MAVION)
    change(d)
    with pytest.raises(MixerError) as e:
        parse_mixer(d, "m.toml")
    for w in words:
        assert w in str(e.value)


def test_pwm_outside_the_accepted_range_is_refused_naming_the_servo() -> None:
    with pytest.raises(MixerError, match=r"SERVO3 \(omega1\) = 2300 us in sample 1"):
        load_mixer().inputs(np.array([[1500, 1500, 1000, 1000], [1500, 1500, 2300, 1000]]))


def test_an_unreadable_mixer_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(MixerError, match="cannot read mixer file"):
        load_mixer(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("[omega1\n")
    with pytest.raises(MixerError, match="is malformed"):
        load_mixer(tmp_path / "bad.toml")
    (tmp_path / "binary.toml").write_bytes(b"[omega1]\n\x87\xff")
    with pytest.raises(MixerError, match=r"binary.toml' is not a text \(UTF-8\) file: byte 9 is 0x87"):
        load_mixer(tmp_path / "binary.toml")


def test_the_shipped_circuit_takes_off_flies_a_few_hundred_metres_and_lands_at_home() -> None:
    items = mission.load()
    cmds = [it.command for it in items]
    assert cmds[1] == mission.mavlink.MAV_CMD_NAV_VTOL_TAKEOFF and 10 <= items[1].alt <= 20
    assert cmds[-1] == mission.mavlink.MAV_CMD_NAV_VTOL_LAND
    home = items[0]
    assert (items[-1].lat, items[-1].lon) == (home.lat, home.lon)
    R = 6378137.0

    def xy(it):
        return (math.radians(it.lat - home.lat) * R, math.radians(it.lon - home.lon) * R * math.cos(math.radians(home.lat)))

    pts = [xy(it) for it in items[2:]]
    length = sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))
    assert 300 < length < 800


@pytest.mark.parametrize("text, words", [
    ("hello\n", ["not a waypoint file (QGC WPL 110"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n", ["no mission items"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n1\t0\t3\t84\t0\t0\t0\n", [":3:", "7 fields"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n1\t0\t3\t84\t0\t0\t0\t0\tx\t0\t15\t1\n", [":3:", "not a number"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n2\t0\t3\t84\t0\t0\t0\t0\t0\t0\t15\t1\n", ["item number 2, expected 1"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n1\t0\t3\t99999\t0\t0\t0\t0\t0\t0\t15\t1\n", ["unknown MAVLink command 99999"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n1\t0\t3\t16\t0\t0\t0\t0\t95\t0\t15\t1\n", ["latitude 95"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n1\t0\t3\t16\t0\t0\t0\t0\tnan\t0\t15\t1\n", ["not finite"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n1\t0\t3\t16\t1e40\t0\t0\t0\t43.5\t1.4\t15\t1\n",
     [":3:", "p1 = 1e+40 does not fit a MAVLink float"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t150\t1\n1\t0\t3\t16\t0\t0\t0\t0\t43.5\t1.4\t1e12\t1\n",
     [":3:", "altitude 1e+12 m is beyond the +-83000 m ArduPilot can hold"]),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t43.5\t1.4\t-1e6\t1\n1\t0\t3\t16\t0\t0\t0\t0\t43.5\t1.4\t15\t1\n",
     [":2:", "altitude -1e+06 m"]),
])
def test_bad_waypoint_files_are_refused_naming_the_line(tmp_path: Path, text: str, words: list[str]) -> None:
    p = tmp_path / "m.waypoints"
    p.write_text(text)
    with pytest.raises(mission.MissionError) as e:
        mission.load(p)
    for w in words:
        assert w in str(e.value)


def test_the_settings_file_has_the_scenario_files_tables_and_checks(tmp_path: Path) -> None:
    env = parse_environment({"wind": {"speed": 3.0, "from_deg": 270.0}, "turbulence": {"intensity": "light"},
                             "parameters": {"mass": 0.45}, "sitl": {"turbulence_height": 20.0}})
    assert env.wind.speed == 3.0 and env.parameters == {"mass": 0.45} and env.sitl.turbulence_height == 20.0
    for data, words in (({"gust": {}}, "unknown table [gust]"), ({"wind": {"speed": -1.0}}, "[wind] speed = -1"),
                        ({"wind": {"sped": 1.0}}, "unknown key 'sped' in [wind]"),
                        ({"turbulence": {"intensity": "stormy"}}, "unknown turbulence intensity"),
                        ({"parameters": {"pitch0": 1.0}}, "pitch0 is an initial state"),
                        ({"parameters": {"mass": "x"}}, "'mass': 'x' is not a number"),
                        ({"sitl": {"duration": 0.0}}, "[sitl] duration = 0")):
        with pytest.raises(ScenarioError, match=None) as e:
            parse_environment(data, "s.toml")
        assert words in str(e.value), str(e.value)
    with pytest.raises(ScenarioError, match="not valid TOML"):
        (tmp_path / "s.toml").write_text("[wind\n")
        load_environment(tmp_path / "s.toml")
    with pytest.raises(ScenarioError, match="beyond reason"):
        with_wind(env, 1e6, None)


def test_the_wind_table_is_the_steady_wind_plus_the_dryden_turbulence_of_its_settings() -> None:
    calm = wind_table(parse_environment({}))
    assert np.all(calm.table == 0.0)
    steady = wind_table(parse_environment({"wind": {"speed": 3.0, "from_deg": 270.0, "rise": 0.0}}))
    np.testing.assert_allclose(steady.table[10], [0.0, 3.0, 0.0], atol=1e-12)   # from the west: blows east
    env = parse_environment({"wind": {"speed": 3.0, "from_deg": 270.0}, "turbulence": {"intensity": "light",
                             "rise": 0.0}, "sitl": {"duration": 1200.0}})
    w = wind_table(env).table
    su, sv, sw = intensities(np.array([env.sitl.turbulence_height]), env.turbulence.dryden())
    gust = w[1000:] - [0.0, 3.0, 0.0]
    # along the mean wind (east) u, across it v, down w: the handbook's rms (a long record: within 15 %)
    assert np.std(gust[:, 1]) == pytest.approx(su[0], rel=0.15)
    assert np.std(gust[:, 0]) == pytest.approx(sv[0], rel=0.15)
    assert np.std(gust[:, 2]) == pytest.approx(sw[0], rel=0.15)
    again = wind_table(env).table
    assert np.array_equal(w, again)   # seeded


def test_the_vehicle_stands_edge_on_to_a_steady_wind() -> None:
    assert standing_heading(parse_environment({})) == 0.0
    assert standing_heading(parse_environment({"wind": {"speed": 3.0, "from_deg": 270.0}})) == 0.0
    assert standing_heading(parse_environment({"wind": {"speed": 3.0, "from_deg": 0.0}})) == 90.0


def test_the_wait_for_ardupilot_s_log_ends_with_the_drain_not_at_the_trickle(tmp_path: Path,
                                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """After a flight ArduPilot drains its log buffer at MB/s, then, disarmed, adds a few hundred bytes a
    second for as long as it runs: the wait ends once the drain is over (a wait for a size that never
    changes again ran to its 60 s limit after every flight), and never while it drains."""
    import threading
    import time

    from tailsitter_fmu.sitl import ardupilot_flight as af

    monkeypatch.setattr(af, "LOG_DRAIN_LIMIT", 40.0)
    (tmp_path / "logs").mkdir()
    log = tmp_path / "logs" / "00000001.BIN"
    log.write_bytes(b"")
    drained, stop = threading.Event(), threading.Event()

    def writer() -> None:
        with open(log, "ab") as f:
            for _ in range(15):                      # the drain: 15 x 200 kB, 0.1 s apart (2 MB/s)
                f.write(bytes(200_000))
                f.flush()
                time.sleep(0.1)
            drained.set()
            while not stop.is_set():                 # the trickle: 100 B every 0.2 s
                f.write(bytes(100))
                f.flush()
                time.sleep(0.2)

    class Alive:
        alive = staticmethod(lambda: True)

    ap = af.Ardupilot()
    ap.process = Alive()  # type: ignore[assignment]
    th = threading.Thread(target=writer)
    th.start()
    try:
        t0 = time.monotonic()
        ap.finish_log(tmp_path)
        waited = time.monotonic() - t0
        assert drained.is_set() and log.stat().st_size >= 3_000_000     # not before the drain's end
        assert waited < af.LOG_DRAIN_LIMIT - 10.0, waited                # and not at the limit
    finally:
        stop.set()
        th.join()
