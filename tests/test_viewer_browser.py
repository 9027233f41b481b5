"""The viewer in a real headless browser (Debian chromium via playwright).

These tests FAIL (not skip) when chromium is missing: CI installs it.  One viewer and one page are
shared by the module; each test puts the state it needs.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import viser

from viewer.app import ViewerApp
from viewer.browser import BrowserMissing, browser_page, canvas_has_pixels, chromium_path, wait_live
from viewer.cli import load_geometry
from viewer.envelope_view import trim_state
from viewer.export import free_port
from viewer.loading import load_envelope, load_trajectory
from viewer.scene import from_scene
from viewer.synthetic import envelope_rows, hover_to_cruise, write_csv, write_envelope_csv


def wait_for(cond: Callable[[], bool], timeout: float = 10.0, what: str = "condition") -> None:
    t0 = time.perf_counter()
    while not cond():
        if time.perf_counter() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ViewerApp, Any, Path]]:
    try:
        chromium_path()
    except BrowserMissing as e:
        pytest.fail(str(e))
    d = tmp_path_factory.mktemp("viewer")
    write_csv(str(d / "flight.csv"), hover_to_cruise(duration=20.0, rate=100.0))
    write_envelope_csv(str(d / "env.csv"), envelope_rows(21))
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = ViewerApp(server, load_trajectory(d / "flight.csv"), load_geometry(None), load_envelope(d / "env.csv"),
                    source=d / "flight.csv")
    try:
        with browser_page(1280, 900) as page:
            page.goto(f"http://127.0.0.1:{port}")
            wait_live(server, page, timeout=40.0)
            yield app, page, d
    finally:
        app.close()
        server.stop()


def pose_is(app: ViewerApp, t: float) -> bool:
    s = app.sampler.state(t)
    return bool(np.allclose(from_scene(app.vehicle.frame.position), s.position, atol=1e-6)
                and np.allclose(np.abs(np.dot(app.vehicle.frame.wxyz, s.wxyz)), 1.0, atol=1e-6))


def test_page_renders_the_scene(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    app, page, _ = live
    time.sleep(1.0)
    assert canvas_has_pixels(page), "the 3D canvas is blank"
    page.screenshot(path=str(artifacts_dir / "viewer_start.png"))


def test_time_slider_moves_the_aircraft(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    app, page, _ = live
    if app.playback.playing:
        app.toggle_play()
    root = page.locator(f'[id="{app.time_slider._impl.uuid}"]')
    thumb = root.get_by_role("slider")
    thumb.focus()
    thumb.press("End")
    wait_for(lambda: abs(app.playback.time - app.traj.t1) < 1e-9, what="the slider End key to reach the server")
    wait_for(lambda: pose_is(app, app.traj.t1), what="the pose at the last sample")
    assert np.allclose(from_scene(app.vehicle.frame.position), app.sampler.pos_view[-1])
    thumb.press("Home")
    wait_for(lambda: pose_is(app, app.traj.t0), what="the pose at the first sample")
    # type a time into the slider's number box: the pose is the sample at that time
    box = page.locator(f'[id="{app.time_slider._impl.uuid}"]').locator("xpath=../..").locator("input").last
    box.fill("11.5")
    box.press("Enter")
    i = int(np.argmin(np.abs(app.traj.time - 11.5)))
    wait_for(lambda: pose_is(app, float(app.traj.time[i])), what="the pose at t = 11.5 s")
    assert np.allclose(from_scene(app.vehicle.frame.position), app.sampler.pos_view[i])
    assert not np.allclose(app.sampler.pos_view[i], app.sampler.pos_view[0])
    time.sleep(0.8)
    page.screenshot(path=str(artifacts_dir / "viewer_cruise.png"))


def test_play_advances_time_at_real_speed(live: tuple[ViewerApp, Any, Path]) -> None:
    app, page, _ = live
    app.time_slider.value = 2.0
    wait_for(lambda: pose_is(app, 2.0), what="seek to 2 s")
    p0 = from_scene(app.vehicle.frame.position)
    page.get_by_role("button", name="Play").click()
    wait_for(lambda: app.playback.playing, what="play to start")
    t_a, w_a = app.playback.time, time.perf_counter()
    time.sleep(1.5)
    t_b, w_b = app.playback.time, time.perf_counter()
    rate = (t_b - t_a) / (w_b - w_a)
    assert 0.8 < rate < 1.2, f"x1 playback advanced {rate:.2f} s of data per s of wall time"
    assert not np.allclose(from_scene(app.vehicle.frame.position), p0)
    wait_for(lambda: abs(float(app.time_slider.value) - app.playback.time) < 0.5, what="slider follows playback")
    page.get_by_role("button", name="Pause").click()
    wait_for(lambda: not app.playback.playing, what="pause")
    t_c = app.playback.time
    time.sleep(0.3)
    assert app.playback.time == t_c


def test_envelope_view_shows_trim_point(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    app, page, _ = live
    ev = app.envelope
    assert ev.env is not None
    app.envelope.point.value = 6
    page.locator(f'[id="{ev.show._impl.uuid}"]').check()
    wait_for(lambda: ev.active and ev.vehicle.last is not None, what="the trim view to open")
    exp = trim_state(ev.env, 6, ev.position)
    wait_for(lambda: np.allclose(np.abs(np.dot(ev.vehicle.frame.wxyz, exp.wxyz)), 1.0, atol=1e-9),
             what="the trim attitude")
    assert ev.vehicle.frame.visible and not app.vehicle.frame.visible
    last = ev.vehicle.last
    assert last is not None and np.isclose(last.delta1, np.radians(ev.env["delta_deg"][6]))
    assert last.omega1 < 0 < last.omega2
    time.sleep(1.0)
    page.screenshot(path=str(artifacts_dir / "viewer_envelope.png"))
    page.locator(f'[id="{ev.show._impl.uuid}"]').uncheck()
    wait_for(lambda: not ev.active and app.vehicle.frame.visible, what="the trim view to close")


def test_bad_upload_is_reported_and_keeps_the_flight(live: tuple[ViewerApp, Any, Path]) -> None:
    app, page, d = live
    before = app.traj
    bad = d / "garbage.csv"
    bad.write_bytes(b"\x00\xff\x10 not a trajectory")
    page.locator(f'[id="file_upload_{app.upload._impl.uuid}"]').set_input_files(str(bad))
    page.get_by_text("Trajectory not loaded").first.wait_for(timeout=10000)
    wait_for(lambda: "binary file" in app.file_status.content, what="the error in the File folder")
    assert app.traj is before
    # a good upload replaces the flight
    good = d / "short.csv"
    write_csv(str(good), hover_to_cruise(duration=5.0, rate=50.0))
    page.locator(f'[id="file_upload_{app.upload._impl.uuid}"]').set_input_files(str(good))
    wait_for(lambda: "Loaded **short.csv**" in app.file_status.content, what="the uploaded trajectory")
    assert app.traj.n == 251 and float(app.time_slider.max) == pytest.approx(5.0)


def test_export_button_writes_html_that_renders_offline(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    app, page, d = live
    out = d / "export.html"
    app.export_path.value = str(out)
    button = page.get_by_role("button", name="Export offline HTML")
    if not button.is_visible():
        page.get_by_text("Export", exact=True).click()  # the folder starts collapsed
    button.click()
    wait_for(lambda: "Wrote" in app.export_status.content, timeout=60.0, what="the export to finish")
    data = out.read_bytes()
    assert b"__VISER_EMBED_DATA__" in data
    # the file plays without the server: open it from disk in a fresh page
    offline = page.context.new_page()
    try:
        offline.goto(out.as_uri())
        offline.wait_for_selector('canvas[data-engine^="three.js"]', state="attached", timeout=30000)
        time.sleep(2.0)
        assert canvas_has_pixels(offline), "the exported HTML does not render"
        offline.screenshot(path=str(artifacts_dir / "viewer_offline_export.png"))
    finally:
        offline.close()

