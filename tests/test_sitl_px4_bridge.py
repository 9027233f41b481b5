"""The compiled PX4 SITL bridge (fmu_src/sitl_px4.c through tailsitter_fmu/sitl/px4_bridge.py) against PX4's
side of simulator_mavlink (tests/px4_support.py: a TCP client answering in lockstep, and PX4's own
conventions rewritten from its v1.16.0 source):

* the frames and signs: standing on its tail PX4's attitude is level and its accelerometer reads -g along
  z; the attitude PX4's fixed-wing controller makes of the quaternion is the FMU's; a known body rate is
  PX4's gyro in its frame and the fixed-wing rates it derives are the FMU's p q r; a known thrust is the
  specific force of Eq. 79 along -z and lifts the vehicle as PX4's velocity says; the pitot's pressure
  is what PX4 turns into the FMU's airspeed; the magnetometer is the field of the home in PX4's frame;
  the GPS position is what PX4's projection turns back into the FMU's position;
* the lockstep: no wait before PX4's first answer, then one step per answer of the same time_usec; the
  mixer's outputs; the noise's size; MAVLink frames pymavlink accepts, and a parser that takes v1, v2,
  truncated and signed frames and garbage;
* refusals: an output out of range or not a number, an answer from the future, no connection, no answer,
  the connection closed, a port in use.
"""

from __future__ import annotations

import math
import socket
import threading
from pathlib import Path

import numpy as np
import pytest

from px4_support import (FakePx4, px4_dcm, px4_euler, px4_fw_rates, px4_ias, px4_instance,
                         px4_longest_equal_run, px4_project, px4_tailsitter_fw)
from sitl_support import build_loop
from tailsitter_fmu.parameters import default_parameters, standing_pos_d
from tailsitter_fmu.sitl.core import RECORDED, BridgeError, Served, Wind
from tailsitter_fmu.sitl.geomagnetic import field
from tailsitter_fmu.sitl.mixer import load_px4_mixer
from tailsitter_fmu.sitl.px4 import SIM_PORT
from tailsitter_fmu.sitl.px4_bridge import Home, Px4Bridge
from tailsitter_fmu.sitl.sensors import Sensors

DT = 1.0 / 250.0
COL = {n: i + 1 for i, n in enumerate(RECORDED)}
HOME = Home()
MAG = field(HOME.lat, HOME.lon, HOME.alt, 2026.0).ned
QUIET = Sensors(noise=False)


@pytest.fixture(scope="module")
def loop_lib(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_loop(tmp_path_factory.mktemp("px4-loop") / "tsloop.so")


def port(k: int = 0) -> int:
    return SIM_PORT + px4_instance(k)


def standing(**extra: float) -> dict[str, float]:
    p = default_parameters()
    s = {"actuator_dynamics": 1, "ground_contact": 1, "pitch0": math.pi / 2, "pos_d0": standing_pos_d(p) - 0.001}
    s.update(extra)
    return s


def aloft(**extra: float) -> dict[str, float]:
    """High up, no ground, the actuators acting at once (analytic responses)."""
    s = {"actuator_dynamics": 0, "ground_contact": 0, "pitch0": math.pi / 2, "pos_d0": -500.0}
    s.update(extra)
    return s


class Flight:
    """A bridge and a fake PX4 answering every HIL_SENSOR with ``controls`` (from the ``lock``-th on)."""

    def __init__(self, unpacked, loop_lib: Path, start: dict[str, float], k: int = 0, sensors: Sensors = QUIET,
                 mixer=None, pace: float | None = None) -> None:  # type: ignore[no-untyped-def]
        self.b = Px4Bridge(unpacked, loop_lib, mixer or load_px4_mixer(), start, Wind.calm(), MAG, port=port(k),
                           home=HOME, sensors=sensors, record_every=1, chunk_rows=4096, pace=pace)
        self.px4: FakePx4 | None = None

    def connect(self) -> FakePx4:
        t = threading.Thread(target=lambda: setattr(self, "px4", FakePx4(self.b._cfg.port)))
        t.start()
        rc, _ = self.b.serve(self.b.status.t, 5.0)   # (accepts the connection: nothing to step)
        t.join()
        assert self.px4 is not None
        return self.px4

    def fly(self, n: int, controls=(), lock: int = 0) -> tuple[list, np.ndarray]:  # type: ignore[no-untyped-def]
        """n frames: returns the HIL_SENSORs PX4 read and the recorded rows."""
        px4 = self.px4 or self.connect()
        sensors, rows = [], []
        err: list[BaseException] = []

        def peer() -> None:
            try:
                for k in range(n):
                    m = px4.read()
                    sensors.append(m)
                    if k >= lock:
                        px4.answer(m.time_usec, controls)
            except BaseException as e:   # (surfaced by the main thread)
                err.append(e)

        th = threading.Thread(target=peer)
        th.start()
        t_end = self.b.status.t + n * DT - 1e-9
        while self.b.status.t < t_end:
            rc, r = self.b.serve(t_end, 5.0)
            rows.append(r)
            assert rc is Served.CHUNK_DONE, (rc, self.b.timeout_reason(5.0))
        th.join(10)
        assert not err, err
        return sensors, np.concatenate(rows)

    def close(self) -> None:
        if self.px4 is not None:
            self.px4.close()
        self.b.close()


def test_standing_on_its_tail_px4_reads_level_and_minus_g_along_z(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, standing(yaw0=math.radians(30.0)))
    try:
        sensors, rows = f.fly(250)   # 1 s: settled on its contact points
        state = f.px4.read(("HIL_STATE_QUATERNION",))
    finally:
        f.close()
    s = sensors[-1]
    np.testing.assert_allclose([s.xacc, s.yacc, s.zacc], [0.0, 0.0, -9.81], atol=2e-3)
    np.testing.assert_allclose([s.xgyro, s.ygyro, s.zgyro], 0.0, atol=1e-5)
    roll, pitch, yaw = px4_euler(px4_dcm(state.attitude_quaternion))
    assert abs(roll) < 1e-4 and abs(pitch) < 1e-4           # PX4's tail sitter: level in hover
    assert math.degrees(yaw) == pytest.approx(30.0, abs=0.01)  # its heading: where the belly faces
    # the attitude PX4's fixed-wing controller makes of it is the FMU's (nose up)
    q = rows[-1, [COL[f"quat_{c}"] for c in "wxyz"]]
    np.testing.assert_allclose(px4_tailsitter_fw(px4_dcm(state.attitude_quaternion)), px4_dcm(q), atol=1e-6)


@pytest.mark.parametrize("attitude", [(0.0, 0.3, 0.0), (0.4, -0.2, 1.0), (-1.2, 0.7, -2.5), (2.8, -1.3, 0.4)])
def test_the_attitude_px4_s_fixed_wing_controller_reads_is_the_fmu_s(unpacked, loop_lib, attitude) -> None:
    roll, pitch, yaw = attitude
    f = Flight(unpacked, loop_lib, aloft(roll0=roll, pitch0=pitch, yaw0=yaw))
    try:
        f.fly(1)
        state = f.px4.read(("HIL_STATE_QUATERNION",))
    finally:
        f.close()
    fw = px4_tailsitter_fw(px4_dcm(state.attitude_quaternion))
    np.testing.assert_allclose(px4_euler(fw), (roll, pitch, yaw), atol=1e-6)


def test_a_known_rate_is_px4_s_gyro_and_its_fixed_wing_rates_are_p_q_r(unpacked, loop_lib) -> None:
    p0, q0, r0 = 0.3, -0.5, 0.8
    f = Flight(unpacked, loop_lib, aloft(p0=p0, q0=q0, r0=r0))
    try:
        sensors, rows = f.fly(1)
    finally:
        f.close()
    s = sensors[0]   # at t = 0, before any step: the initial rates
    np.testing.assert_allclose([s.xgyro, s.ygyro, s.zgyro], [r0, q0, -p0], atol=1e-6)
    np.testing.assert_allclose(px4_fw_rates([s.xgyro, s.ygyro, s.zgyro]), [p0, q0, r0], atol=1e-6)


def test_the_gyro_integrated_as_px4_does_turns_the_attitude_as_the_fmu_turns(unpacked, loop_lib) -> None:
    """PX4's attitude propagation q <- q (x) exp(w dt / 2) of the gyro it reads ends where HIL_STATE's truth is."""
    f = Flight(unpacked, loop_lib, aloft(p0=0.5, q0=0.7, r0=-0.3))
    try:
        sensors, _ = f.fly(125)
        states = [m for m in f.px4.received if m.get_type() == "HIL_STATE_QUATERNION"]
    finally:
        f.close()
    q = np.array(states[0].attitude_quaternion, dtype=float)
    t0 = states[0].time_usec
    end = states[-1]
    for s in sensors:
        if t0 <= s.time_usec < end.time_usec:
            w = np.array([s.xgyro, s.ygyro, s.zgyro], dtype=float)
            a = np.linalg.norm(w) * DT
            dq = np.r_[math.cos(a / 2), math.sin(a / 2) * w / np.linalg.norm(w)]
            q = np.array([q[0] * dq[0] - q[1:] @ dq[1:], *(q[0] * dq[1:] + dq[0] * q[1:] + np.cross(q[1:], dq[1:]))])
    np.testing.assert_allclose(px4_dcm(q), px4_dcm(end.attitude_quaternion), atol=5e-3)


def test_a_known_thrust_is_the_specific_force_of_eq_79_and_lifts_the_vehicle(unpacked, loop_lib) -> None:
    p = default_parameters()
    u = 0.9                                     # both motors at 90 %: omega = 765 rad/s
    f = Flight(unpacked, loop_lib, aloft())
    try:
        sensors, rows = f.fly(100, controls=(u, u))
    finally:
        f.close()
    w = 850.0 * u
    sp = math.pi * p["prop_radius"] ** 2
    thrust = (2.0 - p["wing_area"] * p["Cd0"] / (2.0 * sp)) * p["kf"] * w ** 2   # Eq. 79, at rest in the air
    k = next(i for i, m in enumerate(sensors) if m.zacc < -1.0)   # the first frame after the first answer
    assert k <= 3
    s = sensors[k]                               # from rest: no drag yet
    assert -s.zacc == pytest.approx(thrust / p["mass"], rel=2e-3)
    assert abs(s.xacc) < 1e-3 and abs(s.yacc) < 1e-3
    # PX4's NED velocity (HIL_STATE, cm/s) goes up at (a - g)
    vz = [m.vz for m in f.px4.received if m.get_type() == "HIL_STATE_QUATERNION"]
    t = [m.time_usec for m in f.px4.received if m.get_type() == "HIL_STATE_QUATERNION"]
    slope = (vz[-1] - vz[1]) / ((t[-1] - t[1]) * 1e-6) / 100.0
    assert slope == pytest.approx(-(thrust / p["mass"] - p["g"]), rel=0.05)


def test_the_pitot_reads_what_px4_turns_into_the_fmu_s_airspeed(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, aloft(pitch0=0.0, u0=12.0))
    try:
        sensors, _ = f.fly(1)
    finally:
        f.close()
    assert px4_ias(sensors[0].diff_pressure) == pytest.approx(12.0, abs=1e-3)
    f = Flight(unpacked, loop_lib, aloft(pitch0=0.0, u0=-5.0), k=1)   # flying backwards: PX4 keeps the sign
    try:
        sensors, _ = f.fly(1)
    finally:
        f.close()
    assert px4_ias(sensors[0].diff_pressure) == pytest.approx(-5.0, abs=1e-3)


def test_the_barometer_is_the_standard_atmosphere_at_the_height(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, aloft(pos_d0=-850.0))
    try:
        sensors, _ = f.fly(1)
    finally:
        f.close()
    h = HOME.alt + 850.0
    T = 288.15 - 0.0065 * h
    assert sensors[0].abs_pressure == pytest.approx(1013.25 * (T / 288.15) ** 5.25588, rel=1e-6)
    assert sensors[0].temperature == pytest.approx(T - 273.15, abs=1e-4)
    assert sensors[0].pressure_alt == pytest.approx(h, abs=1e-3)
    assert sensors[0].fields_updated == 0x1FFF


def test_the_magnetometer_is_the_home_s_field_in_px4_s_frame(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, aloft(roll0=0.3, pitch0=0.9, yaw0=-2.0))
    try:
        sensors, _ = f.fly(1)
        state = f.px4.read(("HIL_STATE_QUATERNION",))
    finally:
        f.close()
    s = sensors[0]
    want = px4_dcm(state.attitude_quaternion).T @ np.array(MAG)
    np.testing.assert_allclose([s.xmag, s.ymag, s.zmag], want, atol=1e-5)
    assert field(HOME.lat, HOME.lon, HOME.alt, 2026.0).declination == pytest.approx(1.84, abs=0.05)


def test_px4_s_projection_of_the_gps_position_is_the_fmu_s(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, aloft(pos_n0=180.0, pos_e0=-240.0, pos_d0=-35.0, pitch0=0.0, u0=10.0,
                                          yaw0=math.radians(60)))
    try:
        f.fly(1)
        g = f.px4.read(("HIL_GPS",))
    finally:
        f.close()
    n, e = px4_project(HOME.lat, HOME.lon, g.lat * 1e-7, g.lon * 1e-7)
    assert n == pytest.approx(180.0, abs=0.02) and e == pytest.approx(-240.0, abs=0.02)
    assert g.alt * 1e-3 == pytest.approx(HOME.alt + 35.0, abs=0.002)
    assert (g.vn, g.ve) == (round(1000 * math.cos(math.radians(60))), round(1000 * math.sin(math.radians(60))))
    assert g.fix_type == 3 and g.satellites_visible >= 6 and g.cog == pytest.approx(6000, abs=1)


def test_before_px4_answers_the_bridge_does_not_wait_then_it_steps_once_per_answer(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, standing(), pace=0.01)
    try:
        sensors, rows = f.fly(60, controls=(0.3, 0.3), lock=20)   # PX4 answers from the 21st HIL_SENSOR on
        st = f.b.status
    finally:
        f.close()
    assert st.steps == 60 and st.frames == 60 and st.packets == 40 and st.locked
    t = [m.time_usec for m in sensors]
    assert t == [4000 * (k + 1) for k in range(60)]               # time_usec: PX4's clock, one frame apart
    # no answer: the controls were zero (motors stopped); then 30 % from the first answer on (it may reach the
    # bridge while it paces the next frame)
    assert np.all(rows[:20, COL["omega2"]] == 0.0) and np.all(rows[22:, COL["omega2"]] == pytest.approx(255.0))


def test_the_mixer_turns_px4_s_outputs_into_the_model_s_inputs(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, standing())
    try:
        _, rows = f.fly(3, controls=(0.5, 0.8, 0.0, 0.0, 0.4, -1.0))
    finally:
        f.close()
    np.testing.assert_allclose(rows[-1, [COL[n] for n in ("omega1", "omega2", "delta1", "delta2")]],
                               [-425.0, 680.0, -0.2, 0.5])


def test_the_noise_has_the_stated_size_and_no_noise_still_never_repeats_a_value(unpacked, loop_lib) -> None:
    s = Sensors(seed=4)
    f = Flight(unpacked, loop_lib, standing(), sensors=s)
    try:
        sensors, _ = f.fly(2500)    # 10 s standing
    finally:
        f.close()
    late = sensors[500:]
    acc = np.array([[m.xacc, m.yacc, m.zacc] for m in late])
    gyro = np.array([[m.xgyro, m.ygyro, m.zgyro] for m in late])
    n = len(late)
    tol = 3 * math.sqrt(2 / n)    # the sample deviation's relative error, 3 sigma
    np.testing.assert_allclose(acc.std(axis=0), s.accel, rtol=tol)
    np.testing.assert_allclose(gyro.std(axis=0), s.gyro, rtol=tol)
    assert np.std([m.diff_pressure for m in late]) * 100 == pytest.approx(s.dpres, rel=tol)
    f = Flight(unpacked, loop_lib, standing(), sensors=QUIET, k=1)
    try:
        sensors, _ = f.fly(500)
    finally:
        f.close()
    acc = np.array([[m.xacc, m.yacc, m.zacc] for m in sensors[250:]])
    assert np.all(np.abs(acc - [0.0, 0.0, -9.81]) < 1e-3)           # exact to the dither
    assert px4_longest_equal_run(acc) < 100                          # yet never "stale" to PX4


def test_out_of_range_and_nan_outputs_are_refused_naming_the_output(unpacked, loop_lib) -> None:
    for k, (controls, words) in enumerate((((1.5,), "PX4 output 1 (HIL_ACTUATOR_CONTROLS controls[0], omega1) = 1.5"),
                                           ((0.5, 0.5, 0, 0, math.nan), "PX4 output 5 (HIL_ACTUATOR_CONTROLS "
                                            "controls[4], delta1) = nan"))):
        f = Flight(unpacked, loop_lib, standing(), k=k)
        px4 = f.connect()
        try:
            rc, _ = f.b.serve(f.b.status.t, 5.0)
            th = threading.Thread(target=lambda: px4.answer(px4.read().time_usec, controls))
            th.start()
            with pytest.raises(BridgeError, match=words.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")
                               .replace("]", r"\]")):
                f.b.serve(f.b.status.t + 10 * DT, 5.0)
            th.join()
        finally:
            f.close()


def test_an_answer_from_the_future_is_refused(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, standing())
    try:
        f.fly(3, controls=(0.1, 0.1))
        px4 = f.px4
        th = threading.Thread(target=lambda: px4.answer(px4.read().time_usec + 4000, (0.1, 0.1)))
        th.start()
        with pytest.raises(BridgeError, match="before it was sent"):
            f.b.serve(f.b.status.t + 5 * DT, 5.0)
        th.join()
    finally:
        f.close()


def test_no_connection_no_answer_and_a_closed_connection_say_so(unpacked, loop_lib) -> None:
    f = Flight(unpacked, loop_lib, standing())
    try:
        rc, _ = f.b.serve(1.0, 0.3)
        assert rc is Served.TIMEOUT and f.b.timeout_reason(0.3) == "PX4 did not connect to the bridge within 0.3 s"
        f.fly(5, controls=(0.1, 0.1))
        rc, _ = f.b.serve(f.b.status.t + 1.0, 0.3)      # the fake PX4 stopped answering
        assert rc is Served.TIMEOUT
        assert "PX4 did not answer the HIL_SENSOR of t = 0.020 s within 0.3 s (5 answers to 6 frames" in \
            f.b.timeout_reason(0.3)
        f.px4.close()
        f.px4 = None
        rc, _ = f.b.serve(f.b.status.t + 1.0, 2.0)
        assert rc is Served.CLOSED
    finally:
        f.close()


def test_a_port_in_use_is_refused_naming_it(unpacked, loop_lib) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", port(3)))
        s.listen(1)
        with pytest.raises(BridgeError, match=f"cannot listen on TCP 127.0.0.1:{port(3)}"):
            Px4Bridge(unpacked, loop_lib, load_px4_mixer(), standing(), Wind.calm(), MAG, port=port(3))


def test_the_parser_takes_v1_v2_truncated_signed_frames_and_skips_garbage(unpacked, loop_lib) -> None:
    """PX4 sends MAVLink 2; the bridge's parser also takes MAVLink 1, a payload truncated by its sender,
    a signed frame, and resynchronises after bytes that are not MAVLink (counted)."""
    from pymavlink.dialects.v10 import common as mav1
    from pymavlink.dialects.v20 import common as mav2

    f = Flight(unpacked, loop_lib, standing())
    try:
        f.fly(2, controls=(0.2, 0.2))
        px4 = f.px4
        v1 = mav1.MAVLink(None, srcSystem=1, srcComponent=1)
        v2 = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        signed = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        signed.signing.secret_key = bytes(range(32))
        signed.signing.link_id = 0
        signed.signing.timestamp = 1
        signed.signing.sign_outgoing = True

        def peer() -> None:
            for k, enc in enumerate((v1, v2, signed, v2)):
                m = px4.read()
                ctl = [0.1 * (k + 1), 0.1 * (k + 1)] + [0.0] * 14
                data = enc.hil_actuator_controls_encode(m.time_usec, ctl, 129, 1).pack(enc)
                if k == 3:
                    data = b"\x00\xfd\x07garbage" + data    # bytes that are not a frame, then a frame
                px4.send(data[:7])                          # split across two TCP writes
                px4.send(data[7:])

        th = threading.Thread(target=peer)
        th.start()
        rc, rows = f.b.serve(f.b.status.t + 4 * DT - 1e-9, 5.0)
        th.join()
        st = f.b.status
    finally:
        f.close()
    assert rc is Served.CHUNK_DONE and st.packets == 6
    np.testing.assert_allclose(rows[-4:, COL["omega2"]], [85.0, 170.0, 255.0, 340.0])
    assert st.garbage > 0
