"""The compiled SITL bridge (fmu_src/sitl_bridge.c through tailsitter_fmu/sitl/bridge.py) against
ArduPilot's side of the JSON protocol (tests/sitl_support.py, written from SIM_JSON.cpp and AP_Math):

* the frames and signs against analytic cases: standing on its tail it reads a specific force of
  +g along x and ArduPilot's AHRS pitch is 90 deg; a known body rate is the gyro and turns
  ArduPilot's attitude the right way; a known thrust is the accelerometer's specific force and
  accelerates the NED velocity the right way; the wind table reaches the FMU;
* the mixer's PWM to inputs, repeated frames answered again without a step, a frame count going
  back restarts the FMU, 32-channel packets;
* refusals: wrong magic, wrong size, frame rate 0, PWM out of range, a port in use, no packet (timeout).
"""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_support import Peer, ap_rotation_matrix, ap_to_euler, build_loop, instance, parse_like_ardupilot, servo_packet
from tailsitter_fmu.parameters import default_parameters, standing_pos_d
from tailsitter_fmu.sitl.ardupilot import ports
from tailsitter_fmu.sitl.bridge import RECORDED, Bridge, BridgeError, Served, Wind
from tailsitter_fmu.sitl.mixer import load_mixer

DT = 1.0 / 1200.0
COL = {n: i + 1 for i, n in enumerate(RECORDED)}   # bridge rows: time, then RECORDED
STOPPED = (1500, 1500, 1000, 1000)                  # elevons at trim, motors stopped (the MAVion's mixer)


@pytest.fixture(scope="module")
def loop_lib(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_loop(tmp_path_factory.mktemp("sitl-loop") / "tsloop.so")


def port(k: int = 0) -> int:
    return ports(instance(k))[1]


def standing(**extra: float) -> dict[str, float]:
    p = default_parameters()
    s = {"actuator_dynamics": 1, "ground_contact": 1, "pitch0": math.pi / 2, "pos_d0": standing_pos_d(p) - 0.001}
    s.update(extra)
    return s


def make(unpacked, loop_lib: Path, start: dict[str, float], k: int = 0, wind: Wind | None = None,
         spin_us: int = 0) -> tuple[Bridge, Peer]:
    b = Bridge(unpacked, loop_lib, load_mixer(), start, wind or Wind.calm(), port=port(k), record_every=1,
               chunk_rows=256, spin_us=spin_us)
    return b, Peer(port(k))


def frames(b: Bridge, peer: Peer, pwm, n: int, first: int = 0, chunk: int = 50) -> tuple[list[str], np.ndarray]:
    """Sends n servo packets (frame counts first, first + 1, ...) in chunks, the bridge serves them;
    returns the JSON replies and the recorded rows."""
    replies, rows = [], []
    k = 0
    while k < n:
        m = min(chunk, n - k)
        for j in range(m):
            peer.send(servo_packet(first + k + j, pwm))
        rc, r = b.serve(b.status.t + m * DT - 1e-9, timeout=5.0)
        assert rc is Served.CHUNK_DONE, rc
        rows.append(r)
        replies += [peer.reply() for _ in range(m)]
        k += m
    return replies, np.concatenate(rows)


def test_standing_on_its_tail_it_reads_plus_g_along_x_and_ardupilot_s_pitch_is_90_deg(unpacked, loop_lib) -> None:
    p = default_parameters()
    b, peer = make(unpacked, loop_lib, standing())
    try:
        replies, rows = frames(b, peer, STOPPED, 600)   # 0.5 s: settled on its contact points
    finally:
        b.close(), peer.close()
    f = parse_like_ardupilot(replies[-1])
    assert set(f) >= {"timestamp", "gyro", "accel_body", "position", "quaternion", "velocity", "airspeed"}
    assert f["timestamp"] == pytest.approx(600 * DT, abs=1e-9)
    np.testing.assert_allclose(f["accel_body"], [p["g"], 0.0, 0.0], atol=2e-3)   # specific force: up = +x
    np.testing.assert_allclose(f["gyro"], 0.0, atol=1e-4)
    np.testing.assert_allclose(f["velocity"], 0.0, atol=1e-4)
    roll, pitch, yaw = ap_to_euler(ap_rotation_matrix(f["quaternion"]))
    assert math.degrees(pitch) == pytest.approx(90.0, abs=0.05)
    # ArduPilot reads the numbers the FMU computed (to float32 and the JSON's 9 digits)
    last = rows[-1]
    np.testing.assert_allclose(f["quaternion"], [last[COL[f"quat_{c}"]] for c in "wxyz"], rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(f["position"], [last[COL[f"pos_{c}"]] for c in "ned"], rtol=1e-7, atol=1e-8)
    assert last[COL["ground_force"]] == pytest.approx(p["mass"] * p["g"], rel=1e-3)


def test_a_known_body_rate_is_the_gyro_and_turns_ardupilot_s_attitude_the_right_way(unpacked, loop_lib) -> None:
    """Level, at rest, no ground, pitching up at q0: the gyro reads (p0, q0, r0) and ArduPilot's pitch
    from the quaternion grows as q0 t (for small angles)."""
    p0, q0, r0 = 0.05, 0.3, -0.1
    start = {"pitch0": 0.0, "p0": p0, "q0": q0, "r0": r0, "pos_d0": -100.0}
    b, peer = make(unpacked, loop_lib, start)
    try:
        replies, _ = frames(b, peer, STOPPED, 120)   # 0.1 s
    finally:
        b.close(), peer.close()
    f = [parse_like_ardupilot(r) for r in replies]
    np.testing.assert_allclose(f[0]["gyro"], [p0, q0, r0], rtol=2e-3)
    # the attitude ArduPilot reads is the attitude its gyro readings integrate to (q' = q (x) (0, w) / 2,
    # body rates: what its AHRS does); the aerodynamic damping slows the rates, the kinematics must agree
    gyro = np.array([[p0, q0, r0]] + [x["gyro"] for x in f])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(len(f)):
        w = 0.5 * (gyro[k] + gyro[k + 1])                 # the rate over step k
        a = np.linalg.norm(w) * DT
        e = w / np.linalg.norm(w)
        dq = np.array([math.cos(a / 2), *(math.sin(a / 2) * e)])
        q = np.array([q[0] * dq[0] - q[1:] @ dq[1:], *(q[0] * dq[1:] + dq[0] * q[1:] + np.cross(q[1:], dq[1:]))])
    np.testing.assert_allclose(f[-1]["quaternion"], q, atol=2e-7)
    assert gyro[-1, 1] < q0   # damped
    roll, pitch, yaw = ap_to_euler(ap_rotation_matrix(f[-1]["quaternion"]))
    assert pitch > 0.02 and yaw < -0.005 and roll > 0.003   # the signs: nose up, nose left, right wing down


def test_a_known_thrust_is_the_specific_force_and_accelerates_the_ned_velocity_the_right_way(unpacked, loop_lib) -> None:
    """Hover attitude, at rest in calm air, no ground, both motors at PWM 1800: omega = 850 x 0.8 rad/s
    at once (no actuator lag); the specific force along the nose is the thrust less the propwash drag
    of the wet wing (Eq. 79), (2 - S Cd0 / (2 Sp)) kf omega^2 / m, and the NED velocity gains
    (g - a_x) t downwards."""
    p = default_parameters()
    w = 850.0 * 0.8
    Sp = math.pi * p["prop_radius"] ** 2
    ax = (2.0 - p["wing_area"] * p["Cd0"] / (2.0 * Sp)) * p["kf"] * w * w / p["mass"]
    b, peer = make(unpacked, loop_lib, {"pitch0": math.pi / 2, "pos_d0": -100.0})
    try:
        replies, rows = frames(b, peer, (1500, 1500, 1800, 1800), 60)   # 0.05 s
    finally:
        b.close(), peer.close()
    assert rows[0, COL["omega1"]] == pytest.approx(-w) and rows[0, COL["omega2"]] == pytest.approx(w)
    f0 = parse_like_ardupilot(replies[0])
    np.testing.assert_allclose(f0["accel_body"], [ax, 0.0, 0.0], rtol=1e-4, atol=1e-5)
    f = parse_like_ardupilot(replies[-1])
    assert f["velocity"][2] == pytest.approx((p["g"] - ax) * 60 * DT, rel=0.02)
    assert abs(f["velocity"][0]) < 1e-6 and abs(f["velocity"][1]) < 1e-6


def test_the_mixer_maps_pwm_to_propeller_speeds_and_elevons_with_their_signs(unpacked, loop_lib) -> None:
    b, peer = make(unpacked, loop_lib, {"pos_d0": -100.0})
    try:
        _, rows = frames(b, peer, (1750, 1250, 1500, 2000), 2)
    finally:
        b.close(), peer.close()
    r = rows[-1]
    # elevons: PWM above trim is ArduPilot's nose-up elevon, trailing edge up: delta < 0
    assert r[COL["delta1"]] == pytest.approx(-0.25) and r[COL["delta2"]] == pytest.approx(0.25)
    # left propeller turns negative about b1, right positive; speed linear in PWM from 1000 to 2000 us
    assert r[COL["omega1"]] == pytest.approx(-425.0) and r[COL["omega2"]] == pytest.approx(850.0)
    assert b.status.inputs == pytest.approx((-425.0, 850.0, -0.25, 0.25))


def test_a_repeated_frame_is_answered_again_without_a_step(unpacked, loop_lib) -> None:
    b, peer = make(unpacked, loop_lib, standing())
    try:
        frames(b, peer, STOPPED, 10)
        steps = b.status.steps
        peer.send(servo_packet(9, STOPPED))          # ArduPilot missed the reply to frame 9
        rc, _ = b.serve(b.status.t + DT, timeout=0.3)
        assert rc is Served.TIMEOUT                  # no step: the FMU's time did not move
        again = peer.reply()
        assert b.status.steps == steps and b.status.repeats == 1
    finally:
        b.close(), peer.close()
    assert parse_like_ardupilot(again)["timestamp"] == pytest.approx(10 * DT, abs=1e-9)   # (9 decimals)


def test_a_frame_count_going_back_restarts_the_fmu(unpacked, loop_lib) -> None:
    b, peer = make(unpacked, loop_lib, {"pos_d0": -100.0, "pitch0": math.pi / 2})
    try:
        frames(b, peer, STOPPED, 100)                # falling for 0.083 s
        assert b.status.t == pytest.approx(100 * DT)
        peer.send(servo_packet(0, STOPPED))          # ArduPilot restarted
        rc, rows = b.serve(b.status.t + DT, timeout=2.0)
        assert rc is Served.RESTARTED and b.status.restarts == 1
        f = parse_like_ardupilot(peer.reply())
    finally:
        b.close(), peer.close()
    assert f["timestamp"] == pytest.approx(DT, abs=1e-9)      # one step from a fresh start
    assert f["position"][2] == pytest.approx(-100.0, abs=1e-5)
    assert rows[0, 0] == pytest.approx(DT)


def test_spinning_for_the_next_packet_serves_the_same_flight_and_counts_its_cost(unpacked, loop_lib) -> None:
    """The spin changes how the bridge waits, not what it answers: the replies and rows of 120 frames of a
    thrusting vehicle are those of the blocking bridge, bit for bit; every wait is a spin hit or miss, and
    a spin that runs out goes on waiting in poll until the timeout."""
    pwm = (1400, 1600, 1700, 1750)
    out = {}
    for spin in (0, 500):
        b, peer = make(unpacked, loop_lib, standing(), spin_us=spin)
        try:
            out[spin] = frames(b, peer, pwm, 120, chunk=20)
            st = b.status
            t0 = time.monotonic()
            rc, _ = b.serve(b.status.t + DT, timeout=0.3)
            waited = time.monotonic() - t0
        finally:
            b.close(), peer.close()
        assert rc is Served.TIMEOUT and waited >= 0.29
        if spin:
            assert st.spin_hits + st.spin_misses >= 120 and st.spin_hits >= 100   # (queued ahead: read at once)
            assert b.status.spin_misses == st.spin_misses + 1 and b.status.spin_s >= st.spin_s + 450e-6
        else:
            assert st.spin_hits == st.spin_misses == 0 and st.spin_s == 0.0
    assert out[0][0] == out[500][0]
    np.testing.assert_array_equal(out[0][1], out[500][1])


@pytest.mark.parametrize("spin", [-1, 100_001, 2.5, True])
def test_a_bad_spin_is_refused_by_name(unpacked, loop_lib, spin) -> None:
    with pytest.raises(BridgeError, match="spin_us"):
        make(unpacked, loop_lib, standing(), spin_us=spin)


def test_32_channel_packets_are_served(unpacked, loop_lib) -> None:
    b, peer = make(unpacked, loop_lib, {"pos_d0": -100.0})
    try:
        peer.send(servo_packet(0, STOPPED, n=32))
        rc, _ = b.serve(DT - 1e-9, timeout=2.0)
        assert rc is Served.CHUNK_DONE and len(b.status.pwm) == 32
        assert "timestamp" in parse_like_ardupilot(peer.reply())
    finally:
        b.close(), peer.close()


def test_the_wind_table_reaches_the_fmu(unpacked, loop_lib) -> None:
    wind = Wind(np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]), 0.01)   # 0 -> 5 m/s from north in 10 ms
    b, peer = make(unpacked, loop_lib, {"pos_d0": -100.0}, wind=wind)
    try:
        replies, rows = frames(b, peer, STOPPED, 24)
    finally:
        b.close(), peer.close()
    t = rows[:, 0] - DT        # the wind of a row is the one applied over the step that ended there
    np.testing.assert_allclose(rows[:, COL["wind_n"]], np.clip(t / 0.01, 0, 1) * 5.0, atol=1e-12)
    f = parse_like_ardupilot(replies[-1])
    air = f["velocity"] - rows[-1, [COL["wind_n"], COL["wind_e"], COL["wind_d"]]]
    assert f["airspeed"] == pytest.approx(np.linalg.norm(air), rel=1e-7)
    assert 4.0 < f["airspeed"] < 5.0   # blown downwind from rest, falling


@pytest.mark.parametrize("packet, words", [
    (servo_packet(0, STOPPED, magic=12345), ["40 bytes with magic 12345", "not an ArduPilot JSON servo packet"]),
    (servo_packet(0, STOPPED)[:-1], ["39 bytes", "not an ArduPilot JSON servo packet"]),
    (b"hello", ["5 bytes"]),
    (servo_packet(0, STOPPED, rate=0), ["frame rate 0"]),
    (servo_packet(0, (1500, 1500, 2500, 1000)), ["SERVO3", "2500 us", "outside the mixer's accepted range 800..2200"]),
    (servo_packet(0, (1500, 0, 1000, 1000)), ["SERVO2", "0 us"]),
])
def test_bad_packets_stop_the_bridge_with_a_message_naming_the_problem(unpacked, loop_lib, packet, words) -> None:
    b, peer = make(unpacked, loop_lib, {"pos_d0": -100.0})
    try:
        peer.send(packet)
        with pytest.raises(BridgeError) as e:
            b.serve(1.0, timeout=2.0)
        for w in words:
            assert w in str(e.value)
        assert b.status.steps == 0
    finally:
        b.close(), peer.close()


def test_no_packet_is_a_timeout_not_a_hang(unpacked, loop_lib) -> None:
    b = Bridge(unpacked, loop_lib, load_mixer(), {"pos_d0": -100.0}, Wind.calm(), port=port())
    try:
        t0 = time.monotonic()
        rc, rows = b.serve(1.0, timeout=0.3)
        assert rc is Served.TIMEOUT and rows.size == 0 and time.monotonic() - t0 < 30.0   # a timeout, not a hang
        rc, _ = b.serve(1.0, timeout=5.0, wall=0.2)
        assert rc is Served.WALL
    finally:
        b.close()


def test_a_port_in_use_is_refused_by_name(unpacked, loop_lib) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port(1)))
    try:
        with pytest.raises(BridgeError, match=f"cannot listen on UDP 127.0.0.1:{port(1)}"):
            Bridge(unpacked, loop_lib, load_mixer(), {}, Wind.calm(), port=port(1))
    finally:
        s.close()


def test_start_values_the_fmu_refuses_are_refused_at_open(unpacked, loop_lib) -> None:
    with pytest.raises(BridgeError, match="mass"):
        Bridge(unpacked, loop_lib, load_mixer(), {"mass": -1.0}, Wind.calm(), port=port(2))
