"""Real flight logs read as result columns (tailsitter_fmu/logs, docs/logs.md).

ArduPilot: the DataFlash log ArduPlane 4.5.7 SITL wrote while flying this project's FMU through the
SITL bridge, against the bridge's own CSV of the FMU's true state.  The two clocks differ (ArduPilot
counts whole microseconds per 1200 Hz physics frame: 833 us for 833.33 us), so the test first maps
ArduPilot's clock onto the physics clock with the simulator's own record (SIM2: the true position
ArduPilot received), independently of the reader, and then compares the reader's EKF estimates and
sensors with the truth.

PX4: no ULog file is installable from PyPI (pyulog's sdist and wheel carry none of its test logs), so
tests/ulog_writer.py writes one with the ULog format's rules from a flight of the FMU (the transition
scenario), as a PX4 tail sitter logs it (multicopter attitude frame, normalised actuator commands),
pyulog parses it, and the reader must give back the flight.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tailsitter_fmu.flight.phases import CODES
from tailsitter_fmu.logs import COLUMNS, LogError, read_log
from tailsitter_fmu.logs.dataflash import DataFlash

sys.path.insert(0, str(Path(__file__).parent))
from ulog_writer import TOPICS, tailsitter_samples, write_ulog  # noqa: E402




def _csv(path: Path) -> dict[str, np.ndarray]:
    d = np.genfromtxt(path, delimiter=",", names=True)
    return {k: np.asarray(d[k], dtype=float) for k in d.dtype.names}


def _clock_map(binf: Path, truth: dict[str, np.ndarray]) -> tuple[float, float, float]:
    """(a, b, rms): physics time = a * ArduPilot time + b, least squares over a grid, from SIM2 (the true
    position ArduPilot received from the bridge) against the bridge's CSV."""
    with DataFlash(binf) as log:
        s2 = log.table("SIM2")
    ts = s2["TimeUS"] * 1e-6
    best = (math.inf, 1.0, 0.0)
    for a in 1.0 + np.arange(0.0, 8e-4, 2e-5):
        for b in np.arange(-0.05, 0.05, 0.001):
            tp = a * ts + b
            e = np.mean([(np.interp(tp, truth["time"], truth[k]) - s2[c]) ** 2
                         for k, c in (("pos_n", "PN"), ("pos_e", "PE"), ("pos_d", "PD"))])
            if e < best[0]:
                best = (float(e), float(a), float(b))
    return best[1], best[2], math.sqrt(best[0])


@pytest.fixture(scope="module")
def ardupilot(ardupilot_flight):
    log = read_log(ardupilot_flight.bin)
    truth = _csv(ardupilot_flight.csv)
    a, b, rms = _clock_map(ardupilot_flight.bin, truth)
    tp = a * log["time"] + b
    at = {k: np.interp(tp, truth["time"], v) for k, v in truth.items()}
    i = np.clip(np.searchsorted(truth["time"], tp, side="right") - 1, 0, truth["time"].size - 1)
    at["phase"] = truth["phase"][i]
    return SimpleNamespace(log=log, truth=at, clock=(a, b, rms))


def _angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    q2 = q2 / np.linalg.norm(q2, axis=1, keepdims=True)
    return 2.0 * np.degrees(np.arccos(np.clip(np.abs(np.sum(q1 * q2, axis=1)), 0.0, 1.0)))


def _q(c: dict[str, np.ndarray]) -> np.ndarray:
    return np.stack([c[f"quat_{k}"] for k in "wxyz"], axis=-1)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2)))


# --- ArduPilot ------------------------------------------------------------------------------------

def test_bin_columns_and_time_base(ardupilot) -> None:
    """Every column of a result, one time base: IMU 0's samples (300 Hz) inside the span every source
    covers, on ArduPilot's clock (s since boot: logging starts at arming, inside the bridge's record)."""
    c = ardupilot.log
    assert list(c)[:len(COLUMNS)] == list(COLUMNS) and set(c) - set(COLUMNS) <= {"log_gap", "omega1_alt", "omega2_alt", "delta1_alt", "delta2_alt"}
    t = c["time"]
    assert np.all(np.diff(t) > 0)
    assert 295.0 < 1.0 / np.median(np.diff(t)) < 305.0
    assert ardupilot.truth["time"][0] >= 0.0 and t[-1] - t[0] > 30.0
    assert all(v.shape == t.shape and np.all(np.isfinite(v)) for v in c.values())
    np.testing.assert_allclose(np.linalg.norm(_q(c), axis=1), 1.0, atol=1e-12)


def test_bin_clock_is_the_physics_clock_in_whole_microseconds(ardupilot) -> None:
    """ArduPilot's SITL clock is the physics clock counted in whole microseconds per frame: 833 us per
    1/1200 s, so physics time = TimeUS * 833.33/833 (+ a few ms), which makes SIM2 match the truth."""
    a, b, rms = ardupilot.clock
    assert abs(a - (1e6 / 1200.0) / 833.0) < 3e-5
    assert abs(b) < 0.01
    assert rms < 0.002   # m: SIM2 is the truth ArduPilot received (float32)


def test_bin_attitude_position_velocity_match_the_truth(ardupilot) -> None:
    """The EKF3 estimates against the FMU's true state: attitude to a degree, velocity to a few cm/s,
    horizontal position to decimetres (GPS), height within the barometer's wander (~1 m in SITL): 0.4 m rms
    before the back-transition, up to 2.6 m in the hover at the top of its climb to 48 m at up to 10 m/s
    (mavion.parm's Q_PILOT_SPD_UP; measured on a calm circuit's .bin: 0.9 m rms over the flight)."""
    c, tr = ardupilot.log, ardupilot.truth
    ang = _angle(_q(c), _q(tr))
    assert np.median(ang) < 0.6 and np.percentile(ang, 99) < 1.5, (np.median(ang), ang.max())
    for k in ("vel_n", "vel_e", "vel_d"):
        assert _rms(c[k] - tr[k]) < 0.08, k
    for k in ("pos_n", "pos_e"):
        assert abs(np.mean(c[k] - tr[k])) < 0.1 and _rms(c[k] - tr[k]) < 0.3, k
    dz = c["pos_d"] - tr["pos_d"]
    assert np.max(np.abs(dz)) < 3.5 and _rms(dz - dz.mean()) < 1.2, (np.max(np.abs(dz)), _rms(dz - dz.mean()))
    # Euler angles are the FMU's formula of the same quaternion
    fly = c["phase"] == CODES["cruise"]
    np.testing.assert_allclose(np.degrees(c["pitch"][fly]), np.degrees(tr["pitch"][fly]), atol=2.0)


def test_bin_rates_accelerations_airspeed_match_the_truth(ardupilot) -> None:
    """IMU 0 is the FMU's gyro and accelerometer (body axes, specific force) plus SITL's noise; the
    airspeed sensor reads the FMU's airspeed in flight."""
    c, tr = ardupilot.log, ardupilot.truth
    air = (c["phase"] != CODES["ground"]) & (tr["ground_force"] == 0.0)   # touchdowns: 100 Hz truth vs 300 Hz IMU
    for k in ("p", "q", "r"):
        assert _rms((c[k] - tr[k])[air]) < 0.05, k
    for k, tol in (("accel_x", 0.1), ("accel_y", 0.01), ("accel_z", 0.3)):
        assert _rms((c[k] - tr[k])[air]) < tol, k
    assert abs(np.median(c["accel_x"][_as_vtol(c["phase"]) == CODES["hover"]]) - 9.81) < 0.05  # VTOL: thrust = weight
    cruise = c["phase"] == CODES["cruise"]
    assert _rms((c["airspeed"] - tr["airspeed"])[cruise]) < 1.0


def test_bin_imu_columns_lag_the_truth_by_their_low_pass_filter(ardupilot, ardupilot_flight) -> None:
    """ArduPilot logs its IMU samples after its second-order low-pass filters (INS_GYRO_FILTER,
    INS_ACCEL_FILTER: 20 Hz for the MAVion): read_log_info names them, and the logged gyro and
    accelerometer are the truth delayed by that filter's low-frequency group delay, sqrt(2) / (2 pi fc)
    = 11.3 ms (measured: 11-13 ms; the attitude and the velocity, the EKF's, are not delayed so)."""
    from tailsitter_fmu.identify.resample import lowpass_delay
    from tailsitter_fmu.logs import read_log_info

    cols, info = read_log_info(ardupilot_flight.bin)
    assert info.kind == "bin" and info.parameters["INS_GYRO_FILTER"] == 20.0
    assert info.lowpass_hz == {k: 20.0 for k in ("p", "q", "r", "accel_x", "accel_y", "accel_z")}
    np.testing.assert_array_equal(cols["q"], ardupilot.log["q"])
    truth = _csv(ardupilot_flight.csv)
    a, b, _ = ardupilot.clock
    tp = a * cols["time"] + b
    air = (cols["phase"] != CODES["ground"]) & (tp > truth["time"][0] + 0.1)
    lags = np.arange(0.0, 0.0301, 0.0005)
    for k in ("q", "accel_z"):
        err = [_rms(cols[k][air] - np.interp(tp[air] - lag, truth["time"], truth[k])) for lag in lags]
        best = lags[int(np.argmin(err))]
        assert abs(best - lowpass_delay(20.0)) < 0.002, (k, best)
        assert min(err) < 0.3 * err[0], k    # the delay is most of what differs


def test_bin_actuators_through_the_mixer_are_the_bridge_inputs(ardupilot) -> None:
    """RCOU through the SITL mixer gives what the bridge fed the FMU (25 Hz samples of the same PWM)."""
    c, tr = ardupilot.log, ardupilot.truth
    for k, tol in (("omega1", 10.0), ("omega2", 10.0), ("delta1", 0.01), ("delta2", 0.01)):
        assert _rms(c[k] - tr[k]) < tol, k
    assert np.all(c["omega1"] <= 0.0) and np.all(c["omega2"] >= 0.0)


def _as_vtol(phase: np.ndarray) -> np.ndarray:
    """Take-off and landing as hover (the VTOL flight they are)."""
    return np.where(np.isin(phase, (CODES["takeoff"], CODES["landing"])), CODES["hover"], phase)


def test_bin_phases_follow_the_flight(ardupilot) -> None:
    """Flight modes and ArduPlane's state as phases agree with the bridge's (read over MAVLink) 98 % of
    the time, take-off and landing compared as the VTOL flight they are (the bridge's record of the
    circuit marks neither); every phase of the circuit is there, in order; mode and armed are
    ArduPilot's."""
    c, tr = ardupilot.log, ardupilot.truth
    agree = np.mean(_as_vtol(c["phase"]) == _as_vtol(tr["phase"]))
    assert agree > 0.98, agree
    seq = [int(p) for i, p in enumerate(c["phase"]) if i == 0 or p != c["phase"][i - 1]]
    circuit = iter(seq)   # the circuit's phases, in order (a phase may flicker at an edge in between)
    assert all(CODES[n] in circuit for n in ("ground", "takeoff", "transition", "cruise", "back-transition",
                                            "landing", "ground")), seq
    assert np.all(c["mode"] == 10)  # AUTO
    assert c["armed"][0] == 1 and c["armed"][-1] == 0


def test_bin_take_off_and_landing_from_the_mission_items(ardupilot_flight) -> None:
    """The SITL circuit (VTOL take-off, transition, circuit, VTOL landing, in AUTO), whose bridge record
    marks take-off and landing from the mission item: the phases agree 95 % of the time (the rest: the
    edges, where ArduPilot's CMD and isFlying lead the bridge's MAVLink view by 0.5-0.7 s)."""
    binf, csv = ardupilot_flight.bin, ardupilot_flight.csv
    c, truth = read_log(binf), _csv(csv)
    a, b, _ = _clock_map(binf, truth)
    i = np.clip(np.searchsorted(truth["time"], a * c["time"] + b, side="right") - 1, 0, truth["time"].size - 1)
    agree = np.mean(c["phase"] == truth["phase"][i])
    assert agree > 0.95, agree
    for name in ("takeoff", "transition", "cruise", "landing", "ground"):
        assert np.mean(c["phase"] == CODES[name]) > 0.01, name


def _without(src: Path, dst: Path, name: str) -> Path:
    """A copy of a DataFlash log without the messages of one type (the others byte for byte)."""
    data = src.read_bytes()
    with DataFlash(src) as log:
        tid = log._r.name_to_id[name]
        length = log._r.formats[tid].len
        drop = set(log._r.offsets[tid])
    out = bytearray()
    pos = 0
    for o in sorted(drop):
        out += data[pos:o]
        pos = o + length
    out += data[pos:]
    dst.write_bytes(bytes(out))
    return dst


@pytest.mark.parametrize("name", ["XKQ", "IMU", "RCOU", "STAT", "MODE"])
def test_bin_without_a_source_is_refused_naming_it(ardupilot_flight, tmp_path: Path, name: str) -> None:
    f = _without(ardupilot_flight.bin, tmp_path / "cut.bin", name)
    with pytest.raises(LogError, match=rf"cut\.bin: no {name} messages"):
        read_log(f)


def test_bin_damaged_files_are_refused(ardupilot_flight, tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    """Refused naming the file and the damage; what pymavlink's compiled indexer prints about it (straight
    to file descriptor 2) goes into the message, not onto the user's terminal."""
    data = ardupilot_flight.bin.read_bytes()
    cases = {"empty.bin": b"", "text.bin": b"time,pos_n\n0,1\n", "zeros.bin": bytes(4096),
             "middle.bin": data[: len(data) // 2] + bytes(2000) + data[len(data) // 2:]}
    capfd.readouterr()
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(LogError, match=name.replace(".", r"\.")) as e:
            read_log(tmp_path / name)
        if name == "middle.bin":
            assert "a damaged DataFlash log: bad header" in str(e.value), e.value
    said = capfd.readouterr()
    assert said.err == "" and said.out == "", said
    with pytest.raises(LogError, match="no such file"):
        read_log(tmp_path / "absent.bin")


def test_bin_truncated_log_reads_what_it_has(ardupilot_flight, tmp_path: Path) -> None:
    """A log cut short (power lost in flight) gives the flight up to the cut: its last message, cut in
    the middle, is dropped."""
    data = ardupilot_flight.bin.read_bytes()
    f = tmp_path / "cut.bin"
    f.write_bytes(data[: len(data) * 2 // 3 + 17])
    c = read_log(f)
    full = read_log(ardupilot_flight.bin)
    n = c["time"].size
    assert 0.5 * full["time"].size < n < full["time"].size
    np.testing.assert_array_equal(c["quat_w"][: n // 2], full["quat_w"][: n // 2])


def test_bin_pwm_outside_the_mixer_range_is_refused(ardupilot_flight, tmp_path: Path) -> None:
    from tailsitter_fmu.sitl.mixer import default_mixer_text

    m = tmp_path / "narrow.toml"
    m.write_text(default_mixer_text().replace("accept = [800, 2200]", "accept = [1200, 1800]"))
    with pytest.raises(LogError, match=r"RCOU at t = [0-9.]+ s: SERVO3 \(omega1\) = 1[01][0-9][0-9] us"):
        read_log(ardupilot_flight.bin, mixer=m)


def test_bin_of_another_vehicle_is_refused(ardupilot_flight, tmp_path: Path) -> None:
    data = ardupilot_flight.bin.read_bytes().replace(b"ArduPlane V4.5.7", b"ArduCopter V4.57")  # same length
    (tmp_path / "copter.bin").write_bytes(data)
    with pytest.raises(LogError, match="ArduCopter.*tail sitters fly ArduPlane"):
        read_log(tmp_path / "copter.bin")


# --- PX4 ------------------------------------------------------------------------------------------

T0_US = 30_000_000   # PX4's clock at the flight's start (its boot 30 s earlier)


@pytest.fixture(scope="module")
def px4_flight(tmp_path_factory: pytest.TempPathFactory):
    """The transition scenario flown by the FMU and its controller, logged as PX4 logs a tail sitter."""
    from tailsitter_fmu.flight import closed_loop, scenarios

    r = closed_loop.run(scenarios.load("transition"), master="c").result
    fw = {k: np.asarray(r[k], dtype=float) for k in r.dtype.names}
    samples, q_mc = tailsitter_samples(fw, T0_US)
    d = tmp_path_factory.mktemp("ulog")
    path = write_ulog(d / "transition.ulg", TOPICS, samples, info={"sys_name": "PX4", "ver_hw": "SITL"},
                      params={"VT_TYPE": 0, "SYS_AUTOSTART": 13200}, start_us=T0_US - 1_000_000)
    return SimpleNamespace(path=path, truth=fw, samples=samples, q_mc=q_mc)


def test_ulog_is_a_ulog_for_pyulog(px4_flight) -> None:
    """PX4's parser reads the written file whole: every topic, every sample, no corruption."""
    from pyulog import ULog

    u = ULog(str(px4_flight.path))
    assert not u.file_corruption
    got = {d.name: d.data["timestamp"].size for d in u.data_list}
    assert got == {k: len(v) for k, v in px4_flight.samples.items()}
    assert u.msg_info_dict["sys_name"] == "PX4" and u.initial_parameters["VT_TYPE"] == 0


def test_ulog_gives_back_the_flight(px4_flight) -> None:
    """The reader recovers the FMU's flight from PX4's frames and units to float32 round-off: the
    multicopter attitude frame turned into the FMU's fixed-wing axes, the normalised actuator commands
    into propeller speeds and deflections, the VTOL state into the scenario's phases."""
    c, fw = read_log(px4_flight.path), px4_flight.truth
    assert list(c) == list(COLUMNS)
    np.testing.assert_allclose(c["time"], T0_US * 1e-6 + fw["time"], atol=1e-6)
    assert np.max(_angle(_q(c), np.stack([fw[f"quat_{k}"] for k in "wxyz"], -1))) < 1e-4   # deg
    for k, tol in (("pos_n", 1e-4), ("pos_e", 1e-4), ("pos_d", 1e-4), ("vel_n", 1e-5), ("vel_d", 1e-5),
                   ("p", 1e-6), ("q", 1e-6), ("r", 1e-6), ("accel_x", 1e-5), ("accel_z", 1e-5), ("omega1", 1e-3),
                   ("omega2", 1e-3), ("delta1", 1e-7), ("delta2", 1e-7)):
        np.testing.assert_allclose(c[k], fw[k], atol=tol * max(1.0, np.max(np.abs(fw[k]))), err_msg=k)
    for k in ("roll", "pitch", "yaw"):
        np.testing.assert_allclose(np.sin(c[k]), np.sin(fw[k]), atol=1e-5, err_msg=k)
    i = np.arange(0, fw["time"].size, 5)[: c["airspeed"].size // 5]
    np.testing.assert_allclose(c["airspeed"][i], fw["airspeed"][i], rtol=1e-6)
    np.testing.assert_array_equal(c["phase"], fw["phase"])
    assert set(np.unique(c["phase"]).astype(int)) == {CODES[n] for n in ("hover", "transition", "cruise",
                                                                          "back-transition")}
    assert np.all(c["mode"] == 3) and np.all(c["armed"] == 1)


def test_ulog_frame_is_px4_fixed_wing_recipe(px4_flight) -> None:
    """The tail sitter's fixed-wing attitude is what PX4's fixed-wing attitude controller makes of the
    multicopter rotation matrix R: its z column becomes x with the sign changed, its x column becomes z."""
    from viewer.frames import quat_to_matrix

    c = read_log(px4_flight.path)
    R = quat_to_matrix(px4_flight.q_mc)
    adapted = R.copy()
    adapted[:, :, 0], adapted[:, :, 2] = -R[:, :, 2], R[:, :, 0]
    np.testing.assert_allclose(quat_to_matrix(_q(c)), adapted, atol=1e-6)


def _ulog_without(px4_flight, tmp_path: Path, topic: str) -> Path:
    keep = [t for t in TOPICS if t.name != topic]
    return write_ulog(tmp_path / f"no-{topic}.ulg", keep, px4_flight.samples, params={"VT_TYPE": 0})


@pytest.mark.parametrize("topic", ["vehicle_status", "vehicle_attitude", "vehicle_local_position"])
def test_ulog_without_a_topic_is_refused_naming_it(px4_flight, tmp_path: Path, topic: str) -> None:
    with pytest.raises(LogError, match=rf"no {topic} messages"):
        read_log(_ulog_without(px4_flight, tmp_path, topic))


def test_ulog_without_actuator_commands_is_refused(px4_flight, tmp_path: Path) -> None:
    keep = [t for t in TOPICS if t.name not in ("actuator_motors", "actuator_servos")]
    f = write_ulog(tmp_path / "noact.ulg", keep, px4_flight.samples)
    with pytest.raises(LogError, match="actuator commands are not in the log"):
        read_log(f)


def test_ulog_command_out_of_range_is_refused(px4_flight, tmp_path: Path) -> None:
    s = dict(px4_flight.samples)
    servos = [dict(m) for m in s["actuator_servos"]]
    servos[100] = {**servos[100], "control": [1.5] + [0.0] * 7}
    s["actuator_servos"] = servos
    f = write_ulog(tmp_path / "wild.ulg", TOPICS, s)
    with pytest.raises(LogError, match=r"actuator_servos.control\[0\] \(delta1\) = 1.5 at t = 31.000 s"):
        read_log(f)


def test_ulog_damaged_files_are_refused(px4_flight, tmp_path: Path) -> None:
    data = px4_flight.path.read_bytes()
    cases = {"header.ulg": data[:12], "flip.ulg": data[:400] + bytes([data[400] ^ 0xFF]) + data[401:]}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(LogError, match=name.replace(".", r"\.")):
            read_log(tmp_path / name)


def test_ulog_actuator_map_file_errors_are_named(tmp_path: Path) -> None:
    from tailsitter_fmu.logs.px4_mixer import default_map_text, load_actuator_map

    m = load_actuator_map(None)
    assert m.motor == (1, 2) and m.omega_gain == (-850.0, 850.0) and m.delta_gain == (-0.5, -0.5)   # trailing edge up for a positive command
    for old, new, msg in (("motor = 2", "motor = 1", "read the same output"), ("servo = 1", "servo = 9", "1..8"),
                          ("direction = 1", "direction = 2", "must be 1 or -1"),
                          ("omega_at_max = 850.0  #", "omega_at_max = -850.0  #", "> 0")):
        f = tmp_path / "m.toml"
        f.write_text(default_map_text().replace(old, new, 1))
        with pytest.raises(LogError, match=msg):
            load_actuator_map(f)
    f = tmp_path / "binary.toml"
    f.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(LogError, match=r"binary.toml' is not a text \(UTF-8\) file: byte 0 is 0xff"):
        load_actuator_map(f)


# --- the viewer -----------------------------------------------------------------------------------

def test_viewer_loads_logs_like_a_result(ardupilot_flight, px4_flight, tmp_path: Path) -> None:
    """`python -m viewer flight.bin` / upload: a log is a trajectory with the result's columns, on the
    SITL bridge's timeline (ArduPilot's clock); a damaged upload is refused naming the uploaded file,
    never the private temp file."""
    from viewer.loading import LoadError as ViewerLoadError
    from viewer.loading import load_trajectory, parse_trajectory
    from viewer.runs import RunSet

    t = load_trajectory(ardupilot_flight.bin)
    assert t.name == ardupilot_flight.bin.name and t.has(*COLUMNS)
    up = parse_trajectory(ardupilot_flight.bin.read_bytes(), "upload.bin")
    np.testing.assert_array_equal(up["pos_n"], t["pos_n"])
    u = parse_trajectory(px4_flight.path.read_bytes(), "px4.ulg")
    assert u.has("omega1", "phase") and abs(u.t0 - T0_US * 1e-6) < 1e-6
    runs = RunSet([load_trajectory(ardupilot_flight.csv), t])
    assert runs.t0 < 1.0 and abs(runs.t1 - t.t1) < 1.0   # one timeline: the bridge's CSV starts at boot
    bad = ardupilot_flight.bin.read_bytes()[:3] + bytes(5000)
    with pytest.raises(ViewerLoadError, match=r"^mine\.bin: ") as e:
        parse_trajectory(bad, "mine.bin")
    assert "viewer-log-" not in str(e.value)


def test_viewer_in_a_browser_shows_the_log_flying(ardupilot_flight, artifacts_dir: Path) -> None:
    """`python -m viewer flight.bin` in headless chromium: the flight charts draw the log's curves in
    their series colours, the vehicle moves along the logged flight (hovering at the start, tens of
    metres away in cruise); the SITL truth added to compare is a second run on the same timeline."""
    import time

    import viser

    from viewer.app import ViewerApp
    from viewer.browser import CANVAS, BrowserMissing, browser_page, chromium_path, colour_pixels, element_image, \
        png_array, wait_live
    from viewer.cli import load_params
    from viewer.export import free_port
    from viewer.loading import load_trajectory
    from viewer.scene import from_scene
    from viewer.vehicle import VehicleGeometry

    try:
        chromium_path()
    except BrowserMissing as e:
        pytest.fail(str(e))
    log = load_trajectory(ardupilot_flight.bin)
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    params = load_params(None)
    app = ViewerApp(server, [log], VehicleGeometry.from_parameters(params), None, source=ardupilot_flight.bin,
                    params=params)

    def wait(cond, what: str, timeout: float = 20.0) -> None:
        t0 = time.perf_counter()
        while not cond():
            assert time.perf_counter() - t0 < timeout, f"timed out waiting for {what}"
            time.sleep(0.05)

    def at(t: float) -> None:
        s.seek(t)
        wait(lambda: (v := page.evaluate("() => window.__tsv && window.__tsv.last ? window.__tsv.last.t : null"))
             is not None and abs(v - t) < 1e-6, f"the overlay at {t}")
        page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        time.sleep(0.6)

    def chart(k: int) -> np.ndarray:
        return element_image(page.locator(".tsv-chart-flight").nth(k))

    try:
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            wait_live(server, page, timeout=40.0)
            s = app.session()
            page.wait_for_selector(".tsv-chart-flight canvas", timeout=20000)
            if s.playback.playing:
                s.toggle_play()
            at(45.0)   # hovering after take-off
            hover_pos = from_scene(s.views[0].vehicle.frame.position).copy()
            hover_img = png_array(page.locator(CANVAS).screenshot())
            at(70.0)   # cruise on the circuit
            page.screenshot(path=str(artifacts_dir / "viewer_ardupilot_log.png"))
            cruise_pos = from_scene(s.views[0].vehicle.frame.position).copy()
            i = int(np.argmin(np.abs(log.time - 70.0)))
            np.testing.assert_allclose(cruise_pos, s.app.runs.primary.sampler.pos_view[i], atol=0.05)
            assert np.linalg.norm(cruise_pos - hover_pos) > 30.0, (hover_pos, cruise_pos)

            def changed() -> int:   # (the page draws what it was sent in its own time: wait for it, not a time)
                cruise_img = png_array(page.locator(CANVAS).screenshot())
                return int(np.count_nonzero(np.abs(cruise_img.astype(int) - hover_img.astype(int)).max(axis=2) > 40))

            wait(lambda: changed() > 2000, "the cruise drawn unlike the hover (2000 pixels changed)", timeout=60.0)
            cols = page.evaluate("() => window.__tsv.dock.cards.map(c => c.signals.filter(n => n !== 'alpha')"
                                 ".map(n => window.__tsv.dock.colorOf(c, n)))")   # (a log has no alpha)
            assert len(cols) >= 4
            for k, colours in enumerate(cols):   # (a curve may run under another: delta1 under delta2)
                def drawn(k: int = k, colours: list = colours) -> bool:
                    counts = [colour_pixels(chart(k), c, 45) for c in dict.fromkeys(colours)]
                    return sum(counts) > 80 and min(counts) > 5

                wait(drawn, f"chart {k}: curve pixels in each of {colours} (more than 80 in all)", timeout=60.0)
            # the SITL bridge's truth, added to compare: one timeline, its curves in the lighter shade
            page.locator(f'[id="file_upload_{s.panels.add_upload._impl.uuid}"]').set_input_files(
                str(ardupilot_flight.csv))
            wait(lambda: len(app.runs) == 2 and page.evaluate("() => window.__tsv.data.runs.length") == 2,
                 "the second run", timeout=60.0)
            assert app.runs.t0 < 0.1 and abs(app.runs.t1 - log.t1) < 1.0
            at(70.0)
            page.screenshot(path=str(artifacts_dir / "viewer_ardupilot_log_vs_truth.png"))
            k = page.evaluate("() => window.__tsv.dock.cards.findIndex(c => c.signals.includes('airspeed'))")
            light = page.evaluate(f"() => window.__tsv.lighten(window.__tsv.dock.colorOf("
                                  f"window.__tsv.dock.cards[{k}], 'airspeed'), 0.45)")
            wait(lambda: colour_pixels(chart(k), light, 25) > 40, "the truth overlaid in the lighter shade", timeout=60.0)
    finally:
        app.close()
        server.stop()
