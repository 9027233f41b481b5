"""Unit tests of the viewer: frame conversion, decimation, loading (good and bad files), CLI errors."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from viewer.decimate import decimate, decimate_indices, uniform_indices
from viewer.frames import attitude_to_view, ned_to_view, quat_from_euler_zyx, quat_to_matrix
from viewer.loading import LoadError, load_envelope, load_trajectory, parse_envelope, parse_trajectory
from viewer.playback import TrajectorySampler
from viewer.synthetic import envelope_rows, hover_to_cruise, write_csv, write_envelope_csv
from viewer.vehicle import VehicleGeometry

ROOT = Path(__file__).resolve().parent.parent
DEG = math.pi / 180


def nose_in_view(roll: float, pitch: float, yaw: float) -> np.ndarray:
    R = quat_to_matrix(attitude_to_view(quat_from_euler_zyx(roll, pitch, yaw)))
    return R @ np.array([1.0, 0.0, 0.0])


def body_axis_in_view(axis: int, roll: float, pitch: float, yaw: float) -> np.ndarray:
    R = quat_to_matrix(attitude_to_view(quat_from_euler_zyx(roll, pitch, yaw)))
    return R[:, axis]


# --- frames -------------------------------------------------------------------------------------

def test_ned_to_view_is_enu() -> None:
    assert np.allclose(ned_to_view([1, 0, 0]), [0, 1, 0])  # north -> +y
    assert np.allclose(ned_to_view([0, 1, 0]), [1, 0, 0])  # east -> +x
    assert np.allclose(ned_to_view([0, 0, 1]), [0, 0, -1])  # down -> -z (z up)
    assert np.allclose(ned_to_view(np.eye(3)), ned_to_view(np.eye(3)))  # vectorised


def test_hover_nose_points_up() -> None:
    assert np.allclose(nose_in_view(0, 90 * DEG, 0), [0, 0, 1], atol=1e-12)
    # belly (b3) faces north in hover with yaw 0 (it faced down before pitching up)
    assert np.allclose(body_axis_in_view(2, 0, 90 * DEG, 0), ned_to_view([1, 0, 0]), atol=1e-12)


def test_level_and_yaw() -> None:
    assert np.allclose(nose_in_view(0, 0, 0), ned_to_view([1, 0, 0]))  # north
    assert np.allclose(nose_in_view(0, 0, 90 * DEG), ned_to_view([0, 1, 0]), atol=1e-12)  # yaw 90: east
    assert np.allclose(body_axis_in_view(1, 0, 0, 0), ned_to_view([0, 1, 0]))  # right wing east
    assert np.allclose(body_axis_in_view(2, 0, 0, 0), [0, 0, -1])  # belly down
    # right roll lowers the right wing
    assert body_axis_in_view(1, 30 * DEG, 0, 0)[2] < -0.4


def test_quaternion_sign_and_norm_do_not_matter() -> None:
    q = quat_from_euler_zyx(0.1, 0.7, -1.2)
    R1 = quat_to_matrix(attitude_to_view(q))
    R2 = quat_to_matrix(attitude_to_view(-3.0 * q))
    assert np.allclose(R1, R2)
    assert np.isclose(np.linalg.det(R1), 1.0)


# --- decimation ------------------------------------------------------------------------------------

def test_decimation_bounds_and_endpoints() -> None:
    t = np.linspace(0, 60, 6001)
    p = np.stack([np.cos(t / 5) * 50, np.sin(t / 5) * 50, t], axis=-1)
    idx = decimate_indices(p, 500)
    assert len(idx) <= 500
    assert idx[0] == 0 and idx[-1] == len(p) - 1
    assert np.all(np.diff(idx) > 0)
    # shape: every original point is close to the decimated polyline (sampled check)
    q = p[idx]
    dens = np.concatenate([np.linspace(q[i], q[i + 1], 20) for i in range(len(q) - 1)])
    for x in p[::97]:
        assert np.min(np.linalg.norm(dens - x, axis=1)) < 0.2


def test_decimation_keeps_corners_and_small_inputs() -> None:
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]], dtype=float)
    assert len(decimate(line, 10)) == 5  # fewer than max: unchanged
    d = decimate(np.repeat(line, 50, axis=0) + 0.0, 3)
    assert any(np.allclose(r, [2, 0, 0]) for r in d)  # the corner survives
    straight = np.stack([np.linspace(0, 1, 1000)] * 3, axis=-1)
    assert len(decimate_indices(straight, 100, tolerance=1e-9)) == 2
    assert list(uniform_indices(5, 10)) == [0, 1, 2, 3, 4]
    u = uniform_indices(10001, 600)
    assert u[0] == 0 and u[-1] == 10000 and len(u) <= 600


# --- loading ---------------------------------------------------------------------------------------

@pytest.fixture
def good_csv(tmp_path: Path) -> Path:
    p = tmp_path / "flight.csv"
    write_csv(str(p), hover_to_cruise(duration=5.0, rate=50.0))
    return p


def test_load_fmpy_csv_and_npy(tmp_path: Path) -> None:
    import fmpy.util

    r = hover_to_cruise(duration=4.0, rate=50.0)
    p = tmp_path / "fmpy.csv"
    fmpy.util.write_csv(str(p), r)
    t = load_trajectory(p)
    assert t.n == 201 and math.isclose(t.duration, 4.0)
    assert np.allclose(t["pos_n"], r["pos_n"])
    np.save(tmp_path / "r.npy", r)
    t2 = load_trajectory(tmp_path / "r.npy")
    assert t2.n == 201 and t2.has("omega1")


def test_optional_columns_may_be_missing(tmp_path: Path) -> None:
    r = hover_to_cruise(duration=2.0, rate=20.0, scenario_columns=False)
    keep = ("time", "pos_n", "pos_e", "pos_d", "quat_w", "quat_x", "quat_y", "quat_z")
    p = tmp_path / "min.csv"
    write_csv(str(p), r[list(keep)])
    t = load_trajectory(p)
    s = TrajectorySampler(t)
    assert not s.has_inputs
    st = s.state(1.0)
    assert st.omega1 == 0.0 and st.delta1 == 0.0 and np.all(np.isfinite(st.position))


@pytest.mark.parametrize("content, needle", [
    (b"", "empty"),
    (b"   \n\n", "empty"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)), "binary"),
    (bytes([0xff, 0xfe, 0x41, 0x80, 0x81]) * 40, "not a text file"),
    (b"hello world, this is not a csv\njust text", "missing required column"),
    (b"just one line of words", "not a CSV table"),
    (b'"time","pos_n"\n0,1\n', "missing required column(s) pos_e"),
    (b'"time","pos_n","pos_e","pos_d","quat_w","quat_x","quat_y","quat_z"\n', "no data rows"),
    (b"1,2,3\n4,5,6\n", "holds numbers, not column names"),
    (b'"time","pos_n","pos_e","pos_d","quat_w","quat_x","quat_y","quat_z"\n0,0,0,0,1,0,0,0\n0.1,0,0,0,1,0\n',
     "line 3 has 6 fields"),
    (b'"time","pos_n","pos_e","pos_d","quat_w","quat_x","quat_y","quat_z"\n0,0,0,0,1,0,0,0\n0.1,abc,0,0,1,0,0,0\n',
     "'abc' is not a number"),
    (b'"time","pos_n","pos_e","pos_d","quat_w","quat_x","quat_y","quat_z"\n0,0,0,0,1,0,0,0\n0.1,nan,0,0,1,0,0,0\n',
     "non-finite"),
    (b'"time","pos_n","pos_e","pos_d","quat_w","quat_x","quat_y","quat_z"\n1,0,0,0,1,0,0,0\n0.5,0,0,0,1,0,0,0\n',
     "time goes backwards"),
    (b'"time","pos_n","pos_e","pos_d","quat_w","quat_x","quat_y","quat_z"\n0,0,0,0,0,0,0,0\n', "quaternion is zero"),
    (b"theta_deg,airspeed,omega,delta_deg,thrust,branch\n90,0,560,0,1.4,1\n", "looks like a trim envelope"),
    (b"\x93NUMPY\x01\x00garbage", "corrupt .npy"),
])
def test_bad_trajectories_give_clear_errors(content: bytes, needle: str) -> None:
    with pytest.raises(LoadError) as e:
        parse_trajectory(content, "bad.csv")
    msg = str(e.value)
    assert needle in msg, msg
    assert msg.startswith("bad.csv")


def test_plain_npy_and_missing_file(tmp_path: Path) -> None:
    np.save(tmp_path / "plain.npy", np.zeros((10, 3)))
    with pytest.raises(LoadError, match="structured array"):
        load_trajectory(tmp_path / "plain.npy")
    with pytest.raises(LoadError, match="does not exist"):
        load_trajectory(tmp_path / "nope.csv")
    with pytest.raises(LoadError, match="directory"):
        load_trajectory(tmp_path)


def test_envelope_loading(tmp_path: Path) -> None:
    p = tmp_path / "env.csv"
    write_envelope_csv(str(p), envelope_rows(9))
    e = load_envelope(p)
    assert e.n == 9 and e.branches() == ["1"] and e.has("alpha_deg")
    with pytest.raises(LoadError, match="e.csv.*column.*airspeed"):
        parse_envelope(b"a,b\n1,2\n", "e.csv")
    with pytest.raises(LoadError, match="trajectory"):
        parse_envelope(b"time,pos_n\n0,1\n", "e.csv")
    for bad in (b"", b"\x00\x01binary", b"theta_deg,airspeed,omega,delta_deg,thrust,branch\n10,nan,1,1,1,0\n"):
        with pytest.raises(LoadError, match="e.csv"):
            parse_envelope(bad, "e.csv")
    e2 = parse_envelope(b"theta_deg,airspeed,omega,delta_deg,thrust,branch\n20,5,500,-3,1.1,0\n10,9,400,-6,.7,0\n", "e.csv")
    assert e2.n == 2 and e2.branch == ["0", "0"] and list(e2["theta_deg"]) == [10, 20]


# --- sampler and plots ------------------------------------------------------------------------------

def test_sampler_interpolates_and_clamps(good_csv: Path) -> None:
    t = load_trajectory(good_csv)
    s = TrajectorySampler(t)
    i = 100
    st = s.state(float(t.time[i]))
    assert np.allclose(st.position, ned_to_view([t["pos_n"][i], t["pos_e"][i], t["pos_d"][i]]))
    assert np.allclose(st.delta1, t["delta1"][i])
    mid = 0.5 * (t.time[i] + t.time[i + 1])
    assert np.allclose(s.state(mid).position, 0.5 * (s.pos_view[i] + s.pos_view[i + 1]))
    assert np.allclose(s.state(-5.0).position, s.pos_view[0])
    assert np.allclose(s.state(1e9).position, s.pos_view[-1])
    # the propeller angle integrates omega
    assert abs(s.angle2[-1] - np.trapezoid(t["omega2"], t.time)) < 1e-6 * abs(s.angle2[-1])


def test_geometry_from_parameters() -> None:
    from tailsitter_fmu.parameters import default_parameters

    g = VehicleGeometry.from_parameters(default_parameters())
    assert math.isclose(g.leading_edge_x - g.trailing_edge_x, g.chord)
    assert math.isclose(g.hinge_x, (0.15 - 0.67) * g.chord)
    assert g.p1[1] < 0 < g.p2[1]


# --- CLI ------------------------------------------------------------------------------------------

def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "viewer", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)


def test_cli_bad_file_exits_2_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"\x00\x01\x02garbage")
    r = run_cli(str(bad))
    assert r.returncode == 2
    assert "binary file" in r.stderr and "Traceback" not in r.stderr
    r = run_cli(str(tmp_path / "missing.csv"))
    assert r.returncode == 2 and "does not exist" in r.stderr and "Traceback" not in r.stderr


def test_cli_bad_params_exit_2(tmp_path: Path, good_csv: Path) -> None:
    pf = tmp_path / "p.toml"
    pf.write_text("chord = -1\n")
    r = run_cli(str(good_csv), "--params", str(pf))
    assert r.returncode == 2 and "chord" in r.stderr and "Traceback" not in r.stderr
    pf.write_text("not_a_param = 3\n")
    r = run_cli(str(good_csv), "--params", str(pf))
    assert r.returncode == 2 and "unknown parameter" in r.stderr


def test_cli_export_html(tmp_path: Path, good_csv: Path) -> None:
    out = tmp_path / "flight.html"
    r = run_cli(str(good_csv), "--export-html", str(out))
    assert r.returncode == 0, r.stderr
    data = out.read_bytes()
    assert data.lstrip().lower().startswith(b"<!doctype html") and b"__VISER_EMBED_DATA__" in data
    assert not list(tmp_path.glob(".flight.html.*"))  # no temporary left behind
    r = run_cli(str(good_csv), "--export-html", str(tmp_path / "no" / "dir.html"))
    assert r.returncode == 2 and "does not exist" in r.stderr


def test_ground_grid_is_a_few_lines_covering_the_track() -> None:
    from viewer.scene import grid_segments, ground_extent

    pos = np.array([[0.0, 0.0, 0.0], [215.0, 393.0, 40.0]])
    cx, cy, w, h = ground_extent(pos)  # default margin: 40 % of the track's size around it
    assert w >= 215.0 + 2 * 0.4 * 393.0 - 10 and h >= 393.0 * 1.8 - 10
    cx, cy, w, h = ground_extent(pos, margin=5.0)
    seg, col, sp = grid_segments(cx, cy, w, h)
    assert sp == 50.0 and seg.shape[1:] == (2, 3) and col.shape == (seg.shape[0], 2, 3)  # 410 m / 20 lines
    assert seg.shape[0] <= 2 * 21 and np.all(seg[:, :, 2] == 0.0)
    assert grid_segments(cx, cy, w, h, max_lines=25)[2] == 20.0
    seg_low, _, _ = grid_segments(cx, cy, w, h, z=-12.5)  # the grid sits at the ground height
    assert np.all(seg_low[:, :, 2] == -12.5)
    assert seg[:, :, 0].min() <= 0.0 <= 215.0 <= seg[:, :, 0].max()
    assert seg[:, :, 1].min() <= 0.0 <= 393.0 <= seg[:, :, 1].max()
    _, _, sp_small = grid_segments(0.0, 0.0, 20.0, 20.0)
    assert sp_small == 1.0


def test_path_keeps_the_shape_within_tolerance_with_few_points(tmp_path: Path) -> None:
    from viewer.scene import path_segments

    write_csv(str(tmp_path / "f.csv"), hover_to_cruise(duration=60.0, rate=100.0))
    tr = TrajectorySampler(load_trajectory(tmp_path / "f.csv"))
    seg, colors = path_segments(tr.pos_view)
    assert 2 <= seg.shape[0] <= 599 and colors.shape == (seg.shape[0], 2, 3)
    assert np.allclose(seg[0, 0], tr.pos_view[0], atol=1e-5) and np.allclose(seg[-1, 1], tr.pos_view[-1], atol=1e-3)


def test_vehicle_is_placed_in_scene_units_and_scaled_part_by_part() -> None:
    import viser

    from viewer.export import free_port
    from viewer.scene import SCENE_SCALE, from_scene
    from viewer.vehicle import VehicleModel, VehicleState

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        geom = VehicleGeometry(0.2, 0.4, 0.1, (0.03, -0.1, 0.0), (0.03, 0.1, 0.0), -0.02)
        v = VehicleModel(server.scene, "/world/v", geom)
        v.update(VehicleState(position=np.array([1.0, 2.0, 3.0]), wxyz=np.array([1.0, 0.0, 0.0, 0.0])))
        assert np.allclose(from_scene(v.frame.position), [1.0, 2.0, 3.0])
        handle, pos = next((h, p) for h, p in v._parts if np.linalg.norm(p) > 0)
        assert np.allclose(handle.position, pos * SCENE_SCALE)
        v.set_display_scale(5.0)
        assert np.allclose(handle.position, pos * SCENE_SCALE * 5.0) and np.isclose(handle.scale, SCENE_SCALE * 5.0)
    finally:
        server.stop()


def test_cli_compares_several_runs_and_refuses_too_many(tmp_path: Path, good_csv: Path) -> None:
    other = tmp_path / "other.csv"
    write_csv(str(other), hover_to_cruise(duration=3.0, rate=20.0, cruise_speed=9.0))
    out = tmp_path / "two.html"
    r = run_cli(str(good_csv), str(other), "--export-html", str(out))
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 100_000
    r = run_cli(*[str(good_csv)] * 9, "--export-html", str(tmp_path / "nine.html"))
    assert r.returncode == 2 and "at most 8" in r.stderr and not (tmp_path / "nine.html").exists()
    r = run_cli(str(good_csv), str(tmp_path / "missing.csv"))
    assert r.returncode == 2 and "missing.csv" in r.stderr and "does not exist" in r.stderr


def test_cli_says_when_its_port_was_taken(good_csv: Path) -> None:
    """viser serves on the next free port when the asked one is in use: the viewer says so, so that
    the user does not open someone else's server on the port they asked for."""
    import socket

    held = socket.socket()
    held.bind(("127.0.0.1", 0))
    held.listen(1)
    port = held.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "viewer", str(good_csv), "--port", str(port)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = ""
        for _ in range(20):
            line = proc.stdout.readline()
            if line.startswith("viewer: open") or not line:
                break
        got = int(line.split("http://localhost:")[1].split()[0])
        assert got != port and line.rstrip().endswith(f"(port {port} is in use)"), line
    finally:
        proc.kill()
        proc.wait(timeout=30)
        held.close()
