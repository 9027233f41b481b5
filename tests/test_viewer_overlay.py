"""Unit tests of the viewer's data side: signal units, overlay payload, commands, phases, cameras,
vehicle meshes, run sets, live feed (no browser; the browser tests look at what is drawn)."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.flight.phases import CODES
from viewer import cameras, meshes
from viewer.frames import attitude_to_view, quat_from_euler_zyx
from viewer.loading import LoadError, load_trajectory, parse_envelope, trajectory_from_array
from viewer.overlay import (OverlayConfig, append_source, clock_position, library_source, load_source, parse_command,
                            payload, phase_segments)
from viewer.plots import default_charts
from viewer.runs import MAX_RUNS, RunSet, RunsError
from viewer.signals import catalog, signal_for, unit_of
from viewer.synthetic import envelope_rows, hover_to_cruise, write_csv, write_envelope_csv

DEG = 180.0 / math.pi
RPM = 60.0 / (2.0 * math.pi)


@pytest.fixture
def flight(tmp_path: Path):  # type: ignore[no-untyped-def]
    p = tmp_path / "flight.csv"
    write_csv(str(p), hover_to_cruise(duration=6.0, rate=50.0))
    return load_trajectory(p)


# --- signals and units ---------------------------------------------------------------------------

def test_units_come_from_the_variable_table_in_the_readouts_choice() -> None:
    assert unit_of("pitch") == ("deg", pytest.approx(DEG))
    assert unit_of("alpha")[0] == "deg" and unit_of("delta1")[0] == "deg"
    assert unit_of("omega1") == ("rpm", pytest.approx(RPM))
    assert unit_of("p") == ("deg/s", pytest.approx(DEG))  # body rates: deg/s
    assert unit_of("airspeed") == ("m/s", 1.0) and unit_of("F_x") == ("N", 1.0) and unit_of("M_y") == ("N.m", 1.0)
    assert unit_of("quat_w") == ("", 1.0)  # dimensionless
    assert unit_of("height") == ("m", 1.0)  # derived by the viewer
    assert unit_of("not_a_variable") == ("", 1.0)


def test_setpoints_take_the_unit_of_their_variable_and_unknown_columns_none() -> None:
    s = signal_for("ref_pitch")
    assert (s.unit, s.ref_of, s.group) == ("deg", "pitch", "References (setpoints)") and s.factor == pytest.approx(DEG)
    assert signal_for("ref_airspeed").unit == "m/s"
    act = signal_for("omega1_act")  # an FMU output (the actuator lag's state): rad/s shown in rpm
    assert act.unit == "rpm" and act.factor == pytest.approx(RPM) and act.group == "Propellers"
    raw = signal_for("my_sensor")  # not a variable: shown raw
    assert raw.unit == "" and raw.factor == 1.0 and raw.label == "my_sensor" and raw.group == "Other"
    assert signal_for("ref_").ref_of is None  # a bare prefix is not a reference
    assert signal_for("phase").group == "Phase"
    names = [s.name for s in catalog(["time", "ref_pitch", "pitch", "my_sensor", "pos_n", "u"])]
    assert "time" not in names and names.index("pos_n") < names.index("pitch") < names.index("ref_pitch") < names.index("my_sensor")
    assert signal_for("u").group == "Velocity (body)" and signal_for("pos_e").group == "Position"


def test_height_above_the_ground_is_derived_from_ground_d(flight) -> None:  # type: ignore[no-untyped-def]
    runs = RunSet([flight], ground_d=3.0)
    r = runs.primary
    assert np.allclose(r.columns["height"], 3.0 - flight["pos_d"])
    assert np.allclose(r.columns["ref_height"], 3.0 - flight["ref_pos_d"])
    assert r.columns["height"][0] == pytest.approx(53.0)  # the synthetic flight starts 50 m above d = 0


# --- overlay payload ---------------------------------------------------------------------------------

def _f32(b64: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype="<f4")


def test_payload_carries_every_column_of_every_run_with_units(tmp_path: Path, flight) -> None:  # type: ignore[no-untyped-def]
    write_envelope_csv(str(tmp_path / "e.csv"), envelope_rows(9))
    env = parse_envelope((tmp_path / "e.csv").read_bytes(), "e.csv")
    other = trajectory_from_array(hover_to_cruise(duration=4.0, rate=25.0, scenario_columns=False), "plain")
    runs = RunSet([flight, other])
    params = {"omega_max": 850.0, "delta_max": 0.5, "mass": 0.438, "g": 9.81}
    p = payload(runs, env, params, OverlayConfig(bridge="abc"), "id1")
    assert p["bridge"] == "abc" and p["t0"] == 0.0 and p["t1"] == pytest.approx(6.0)
    r0, r1 = p["runs"]
    assert set(r0["cols"]) == set(runs[0].columns) - {"time"}  # every column, the derived ones too
    assert np.allclose(_f32(r0["cols"]["pitch"]), flight["pitch"], atol=1e-6)
    assert np.allclose(np.frombuffer(base64.b64decode(r0["t"]), dtype="<f8"), flight.time)
    assert "phase" not in r1["cols"] and r1["phases"] == []  # a plain FMPy result
    assert [ph[3] for ph in r0["phases"]] == ["hover", "transition", "cruise", "turn", "cruise"]
    sig = p["signals"]
    assert sig["omega1"]["unit"] == "rpm" and sig["ref_pitch"]["unit"] == "deg" and sig["omega1_act"]["unit"] == "rpm"
    assert ["height", "ref_height"] in p["charts"] and all(all(s in sig for s in c) for c in p["charts"])
    e = p["envelope"]
    assert e["omega_max_rpm"] == pytest.approx(850 * RPM) and e["delta_max_deg"] == pytest.approx(28.6479, abs=1e-3)
    assert np.allclose(e["omega_rpm"], np.abs(env["omega"]) * RPM)
    src = load_source(p)
    assert src.startswith(library_source()) and '"id":"id1"' in src
    json.loads(src[len(library_source()) + len("window.__tsv.load("):-3])  # valid JSON payload


def test_library_source_holds_every_module_once() -> None:
    src = library_source()
    for part in ("class Chart", "class Dock", "class Hud", "onBeforeRender", "class EnvelopeView", "tsv-dock"):
        assert src.count(part) >= 1, part
    assert library_source() is src  # built once


def test_default_charts_keep_only_present_signals(tmp_path: Path) -> None:
    plain = trajectory_from_array(hover_to_cruise(duration=2.0, rate=20.0, scenario_columns=False), "plain")
    charts = default_charts(RunSet([plain]))
    flat = [s for c in charts for s in c]
    assert "height" in flat and "ref_height" not in flat and all(c for c in charts)


def test_append_source_sends_only_the_new_rows(flight) -> None:  # type: ignore[no-untyped-def]
    runs = RunSet([flight])
    src = append_source("L", runs.primary, 100, 150)
    msg = json.loads(src[src.index("(") + 1:src.rindex(")")])
    assert msg["id"] == "L" and msg["run"] == 0
    assert np.allclose(_f32(msg["cols"]["airspeed"]), flight["airspeed"][100:150], atol=1e-5)


def test_phase_segments() -> None:
    t = np.arange(10) * 0.5
    ph = np.array([0, 0, 0, 1, 1, 2, 2, 2, 99, 99], dtype=float)
    seg = phase_segments(t, ph)
    assert seg == [[0.0, 1.5, 0, "hover"], [1.5, 2.5, 1, "transition"], [2.5, 4.0, 2, "cruise"],
                   [4.0, 4.5, -1, "unknown"]]
    assert phase_segments(t, np.full(10, float(CODES["back-transition"])))[0][3] == "back-transition"
    assert phase_segments(np.zeros(0), np.zeros(0)) == []


def test_clock_encodes_time_trim_point_and_flags() -> None:
    assert clock_position(12.5, 7, True, False, 3) == (12.5, 7.0, float(1 | (3 << 2)))
    assert clock_position(0.0, -1, False, True, 0) == (0.0, -1.0, 2.0)


@pytest.mark.parametrize("text, expect", [
    ("3|seek 12.5", ("seek", ("12.5",))), ("1|toggle", ("toggle", ())), ("2|step -1", ("step", ("-1",))),
    ("9|speed 1", ("speed", ("1",))), ("4|trim 17", ("trim", ("17",))), ("5|camera next", ("camera", ("next",))),
    ("seek 1", None), ("1|seek", None), ("1|seek nan", None), ("1|seek inf", None), ("1|seek abc", None),
    ("1|step 1.5", None), ("1|rm -rf /", None), ("1|", None), ("1|toggle now", None),
])
def test_commands_from_the_page_are_parsed_strictly(text: str, expect) -> None:  # type: ignore[no-untyped-def]
    cmd = parse_command(text)
    assert (None if cmd is None else (cmd.name, cmd.args)) == expect


# --- cameras ---------------------------------------------------------------------------------------

def _heading_deg(roll: float, pitch: float, yaw: float) -> float:
    a = cameras.heading_angle_of(attitude_to_view(quat_from_euler_zyx(roll, pitch, yaw)))
    assert math.degrees(cameras.heading_angle(cameras.heading_vector(attitude_to_view(
        quat_from_euler_zyx(roll, pitch, yaw))))) % 360 == pytest.approx(math.degrees(a) % 360, abs=1e-9)
    return round(math.degrees(a) % 360.0, 9) % 360.0


def test_heading_is_continuous_through_the_transition_and_defined_in_hover() -> None:
    for yaw in (0.0, 40.0, 135.0, 270.0):
        for pitch in (0.0, 30.0, 60.0, 89.0, 90.0):
            assert _heading_deg(0.0, math.radians(pitch), math.radians(yaw)) == pytest.approx(yaw % 360, abs=1e-6)
    # in hover a rotation about the (vertical) thrust axis is a heading change, not a roll
    assert _heading_deg(math.radians(30.0), math.radians(90.0), 0.0) == pytest.approx(330.0, abs=1e-6)
    # banked in cruise: the nose's azimuth (the Euler yaw)
    assert _heading_deg(math.radians(40.0), math.radians(5.0), math.radians(60.0)) == pytest.approx(60.0, abs=1e-9)
    # nose down (a dive): still towards where it flies
    assert _heading_deg(0.0, math.radians(-85.0), math.radians(20.0)) == pytest.approx(20.0, abs=1e-6)
    # continuous: a fine sweep of the pitch at a bank never jumps by more than a few degrees
    hs = [_heading_deg(math.radians(20.0), math.radians(p), math.radians(45.0)) for p in np.linspace(0, 90, 181)]
    assert max(abs((b - a + 180) % 360 - 180) for a, b in zip(hs, hs[1:])) < 2.0


def test_camera_modes() -> None:
    p = np.array([10.0, 20.0, 50.0])
    h = math.radians(90.0)  # flying east
    cam, look = cameras.pose("Chase", p, h, 4.0)
    assert np.allclose(look, p) and np.linalg.norm(cam - p) == pytest.approx(4.0)
    assert cam[0] < p[0] and cam[2] > p[2] and cam[1] > p[1]  # behind (west), above, a little to the left (north)
    cam, _ = cameras.pose("Side", p, h, 4.0)
    assert cam[1] > p[1] + 3.5  # from the vehicle's left wing (north when flying east)
    cam, _ = cameras.pose("Top", p, h, 30.0)
    assert cam[2] == pytest.approx(80.0) and cam[1] < p[1]  # above, a hair south: north up
    assert cameras.pose("Free", p, h, 4.0) is None and cameras.pose("Follow", p, h, 4.0) is None
    c, look = cameras.follow(np.array([0.0, 0.0, 5.0]), np.array([1.0, 1.0, 1.0]), p)
    assert np.allclose(look, p) and np.allclose(c - look, [-1.0, -1.0, 4.0])
    a = cameras.smooth_angle(math.radians(179.0), math.radians(-179.0), 0.1)
    assert abs(math.atan2(math.sin(a), math.cos(a))) > math.radians(179.0)  # through +-180, not through 0


# --- meshes -----------------------------------------------------------------------------------------

def test_airfoil_has_the_mh45_thickness_and_a_closed_trailing_edge() -> None:
    x, zu, zl = meshes.airfoil(200)
    assert x[0] == 0.0 and x[-1] == pytest.approx(1.0)
    assert float(np.max(zu - zl)) == pytest.approx(meshes.THICKNESS, rel=0.01)
    assert abs(zu[-1] - zl[-1]) < 1e-3 and np.all(zu >= zl - 1e-12)


def test_wing_panel_spans_the_chord_and_span_given() -> None:
    c, xle = 0.21, 0.0315
    (uv, uf), (lv, lf) = meshes.wing_panel(c, xle, -0.21, 0.21, 0.0, 0.67)
    for v, f in ((uv, uf), (lv, lf)):
        assert f.min() >= 0 and f.max() < len(v)
        assert v[:, 0].max() == pytest.approx(xle) and v[:, 0].min() == pytest.approx(xle - 0.67 * c)
        assert v[:, 1].min() == pytest.approx(-0.21) and v[:, 1].max() == pytest.approx(0.21)
    assert uv[:, 2].min() < 0 < lv[:, 2].max()  # upper skin towards -b3, belly towards +b3
    pv, pf = meshes.propeller(0.105)
    assert np.max(np.abs(pv[:, 1])) == pytest.approx(0.105) and pf.max() < len(pv)
    nv, nf = meshes.nacelle(-0.1, 0.0, 0.01)
    assert nv[:, 0].min() == pytest.approx(-0.1) and nv[:, 0].max() == pytest.approx(0.0) and nf.max() < len(nv)


# --- runs --------------------------------------------------------------------------------------------

def test_run_set_timeline_and_editing(flight) -> None:  # type: ignore[no-untyped-def]
    late = trajectory_from_array(hover_to_cruise(duration=3.0, rate=10.0), "late")
    late.columns["time"] = late.columns["time"] + 5.0
    runs = RunSet([flight]).with_added(late)
    assert (runs.t0, runs.t1) == (0.0, pytest.approx(8.0)) and len(runs) == 2 and runs[1].index == 1
    assert runs[1].color != runs[0].color
    assert runs.without(1).t1 == pytest.approx(6.0)
    with pytest.raises(RunsError, match="only run"):
        RunSet([flight]).without(0)
    with pytest.raises(RunsError, match=f"at most {MAX_RUNS}"):
        RunSet([flight] * (MAX_RUNS + 1))
    assert runs[0].value_at("pitch", 0.0) == pytest.approx(math.pi / 2)


def test_trajectory_from_array_checks_like_a_file() -> None:
    r = hover_to_cruise(duration=1.0, rate=10.0)
    assert trajectory_from_array(r, "rows").n == 11
    bad = r.copy()
    bad["pos_n"][3] = np.nan
    with pytest.raises(LoadError, match="non-finite"):
        trajectory_from_array(bad, "rows")
    with pytest.raises(LoadError, match="structured"):
        trajectory_from_array(np.zeros(3), "rows")


def _normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def test_meshes_face_outwards_so_back_faces_can_be_culled() -> None:
    """The vehicle is drawn front faces only (half the triangles rasterised): every face of a closed
    part must be counter-clockwise seen from outside."""
    (uv, uf), (lv, lf) = meshes.wing_panel(0.21, 0.0315, -0.21, 0.21, 0.0, 0.67)
    n_up = _normals(uv, uf[: 2 * 15])  # the upper skin's strip (the caps follow)
    assert np.all(n_up[:, 2] < 0)  # towards -b3: up in cruise
    assert np.all(_normals(lv, lf)[:, 2] > 0)  # the belly faces +b3
    caps = _normals(uv, uf[2 * 15:])
    ends = caps[np.abs(caps[:, 1]) > 1e-12]
    centre_y = uv[uf[2 * 15:][np.abs(caps[:, 1]) > 1e-12]].mean(axis=1)[:, 1]
    assert np.all(np.sign(ends[:, 1]) == np.sign(centre_y))  # span-end caps face outwards
    nv, nf = meshes.nacelle(-0.1, 0.0, 0.01)
    c = nv[nf].mean(axis=1)
    n = _normals(nv, nf)
    radial = c.copy()
    radial[:, 0] = 0.0
    cap = np.abs(n[:, 0]) > 0.99 * np.linalg.norm(n, axis=1)
    assert np.all(np.einsum("ij,ij->i", n[~cap], radial[~cap]) > 0)  # sides: outwards
    assert np.all(np.sign(n[cap, 0]) == np.sign(c[cap, 0] + 0.05))  # rear cap backwards, front cap forwards
    from viewer.cli import load_geometry
    from viewer.vehicle import nose_mesh

    ov, of = nose_mesh(load_geometry(None))
    assert np.all(np.einsum("ij,ij->i", _normals(ov, of), ov[of].mean(axis=1) - ov.mean(axis=0)) > 0)
    sv, sf = meshes.spinner(0.01, 0.02)
    cs = sv[sf].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", _normals(sv, sf), cs - np.array([0.007, 0.0, 0.0])) > 0)


# --- the attitude and air data the plots show (viewer/attitude.py) --------------------------------

def _zxy_quat(yaw, roll, pitch):  # type: ignore[no-untyped-def]
    from viewer.frames import quat_from_axis_angle, quat_mul

    return quat_mul(quat_mul(quat_from_axis_angle((0, 0, 1), yaw), quat_from_axis_angle((1, 0, 0), roll)),
                    quat_from_axis_angle((0, 1, 0), pitch))


def test_zxy_angles_recover_the_rotation_and_the_familiar_ones() -> None:
    from viewer.attitude import zxy_angles

    rng = np.random.default_rng(21)
    yaw, roll, pitch = rng.uniform(-3.1, 3.1, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(-3.1, 3.1, 200)
    q = _zxy_quat(yaw, roll, pitch)
    a = zxy_angles(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    assert np.allclose(a["roll_zxy"], roll, atol=1e-12) and np.allclose(a["pitch_zxy"], pitch, atol=1e-12)
    # yaw is unwrapped over the sequence: equal modulo whole turns
    assert np.allclose(np.angle(np.exp(1j * (a["yaw_zxy"] - yaw))), 0.0, atol=1e-12)
    # wings level with |pitch| < 90 deg: the FMU's ZYX angles; hover (ZYX pitch 90): pitch 90, yaw = the belly's azimuth
    for r, p, y in ((0.0, 0.3, 1.0), (0.0, -1.2, -2.5), (0.0, math.pi / 2, 0.7)):
        q = quat_from_euler_zyx(np.array([r]), np.array([p]), np.array([y]))
        a = zxy_angles(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
        assert (a["roll_zxy"][0], a["pitch_zxy"][0], a["yaw_zxy"][0]) == pytest.approx((r, p, y), abs=1e-12)


def test_hover_attitude_is_continuous_where_the_zyx_angles_jump() -> None:
    """A hover wobbling through pitch 90 deg by 1 deg while yawing: the ZYX roll and yaw jump by
    ~180-360 deg between samples, the Z-X-Y angles change by what the vehicle turned."""
    from viewer.attitude import zxy_angles

    t = np.linspace(0.0, 10.0, 1001)
    yaw, roll, pitch = 0.4 * t, np.radians(2.0) * np.sin(1.3 * t), np.radians(90.0 + 1.0 * np.sin(2.1 * t))
    q = _zxy_quat(yaw, roll, pitch)
    w, x, y, z = q.T
    zyx_roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    zyx_yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert np.abs(np.diff(zyx_roll)).max() > math.radians(170) and np.abs(np.diff(zyx_yaw)).max() > math.radians(170)
    a = zxy_angles(w, x, y, z)
    for k, truth in (("roll_zxy", roll), ("pitch_zxy", pitch), ("yaw_zxy", yaw)):
        assert np.allclose(a[k], truth, atol=1e-12), k   # yaw unwrapped: 0 to 4 rad, not folded
        assert np.abs(np.diff(a[k])).max() < math.radians(0.5), k


def test_air_data_is_shown_above_one_metre_per_second_only() -> None:
    from viewer.attitude import AIR_DATA_MIN_SPEED, air_data_columns

    speed = np.array([0.0, 0.5, 0.99, 1.01, 5.0, 5.0, 5.0, 0.2, 3.0, 3.0])
    beta = np.array([0.0, 0.1, 0.0, 0.0, 1.4, 0.2, 0.2, 0.0, 0.1, 0.1])   # 5 cos(1.4) = 0.85 m/s in the plane
    alpha = np.array([0.1, 3.0, -3.0, 0.2, 0.3, 3.1, -3.1, 1.0, -3.1, 3.1])
    out = air_data_columns({"airspeed": speed, "alpha": alpha, "beta": beta})
    assert AIR_DATA_MIN_SPEED == 1.0
    assert np.isnan(out["beta"]).tolist() == [True, True, True, False, False, False, False, True, False, False]
    assert np.isnan(out["alpha"]).tolist() == [True, True, True, False, True, False, False, True, False, False]
    # tail first (alpha near +-180 deg): unwrapped within a stretch, each stretch from the principal value
    assert out["alpha"][5:7] == pytest.approx([3.1, 2 * math.pi - 3.1]) and out["alpha"][8:10] == pytest.approx([-3.1, -2 * math.pi + 3.1])


def test_derived_attitude_of_a_growing_flight_is_that_of_the_whole(flight) -> None:  # type: ignore[no-untyped-def]
    """Live mode recomputes the derived columns as rows arrive and sends only the new rows: what was
    sent of a prefix must be what the whole flight has (unwrapping looks back, never ahead)."""
    from viewer.signals import derived_columns

    arr = hover_to_cruise(duration=20.0, rate=50.0)
    arr["airspeed"][100:180] = 0.3   # a hover stretch: alpha hidden
    full = derived_columns({n: arr[n] for n in arr.dtype.names}, 0.0)
    assert {"roll_zxy", "pitch_zxy", "yaw_zxy", "ref_roll_zxy", "ref_pitch_zxy", "ref_yaw_zxy", "alpha", "beta"} <= set(full)
    for n in (37, 150, 420, 777):
        part = derived_columns({k: arr[k][:n] for k in arr.dtype.names}, 0.0)
        for k, v in part.items():
            assert np.array_equal(v, full[k][:n], equal_nan=True), (k, n)
    assert np.abs(full["ref_yaw_zxy"] - full["yaw_zxy"]).max() < math.pi   # the setpoint on the flight's branch


def test_attitude_signals_have_units_groups_and_descriptions() -> None:
    for n in ("roll_zxy", "pitch_zxy", "yaw_zxy"):
        s = signal_for(n)
        assert (s.unit, s.group) == ("deg", "Attitude") and s.factor == pytest.approx(DEG) and "Z-X-Y" in s.description
        r = signal_for("ref_" + n)
        assert (r.unit, r.ref_of, r.group) == ("deg", n, "References (setpoints)")
    assert "shown where the airspeed exceeds 1 m/s" in signal_for("alpha").description
