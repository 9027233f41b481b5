"""The viewer in a real headless browser (Debian chromium via playwright): what a person sees.

These tests FAIL (not skip) when chromium is missing: CI installs it.  One viewer and one page are
shared by the module; each test puts the state it needs.  Charts, the HUD and the 3D view are
checked on screenshots (pixels in the series' colours, text the HUD shows); screenshots are kept
in test-artifacts/.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import viser

from viewer.app import ViewerApp
from viewer.attitude import AIR_DATA_MIN_SPEED
from viewer.browser import (CANVAS, BrowserMissing, browser_page, canvas_has_pixels, chromium_path, colour_pixels,
                            element_image, png_array, wait_live)
from viewer.cameras import heading_angle_of
from viewer.cli import load_params
from viewer.envelope_view import trim_state
from viewer.export import free_port
from viewer.loading import load_envelope, load_trajectory
from viewer.runs import RUN_STYLES
from viewer.scene import from_scene
from viewer.session import Session
from viewer.synthetic import envelope_rows, hover_to_cruise, write_csv, write_envelope_csv
from viewer.vehicle import VehicleGeometry

DEG = 180.0 / math.pi
CHART = ".tsv-chart-flight"


def wait_for(cond: Callable[[], bool], timeout: float = 10.0, what: str = "condition") -> None:
    t0 = time.perf_counter()
    while not cond():
        if time.perf_counter() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def overlay_time(page: Any) -> float | None:
    return page.evaluate("() => window.__tsv && window.__tsv.last ? window.__tsv.last.t : null")


def wait_overlay_at(page: Any, t: float, what: str = "the overlay") -> None:
    """Wait until the page's overlay shows time t, then for two more animation frames (drawn)."""
    wait_for(lambda: (v := overlay_time(page)) is not None and abs(v - t) < 1e-6, what=f"{what} at t = {t}")
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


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
    params = load_params(None)
    app = ViewerApp(server, load_trajectory(d / "flight.csv"), VehicleGeometry.from_parameters(params),
                    load_envelope(d / "env.csv"), source=d / "flight.csv", params=params)
    try:
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            wait_live(server, page, timeout=40.0)
            app.session()
            page.wait_for_selector(f"{CHART} canvas", timeout=20000)
            yield app, page, d
    finally:
        app.close()
        server.stop()


def session(live: tuple[ViewerApp, Any, Path]) -> Session:
    return live[0].session()


def pause(s: Session) -> None:
    if s.playback.playing:
        s.toggle_play()


def pose_is(s: Session, t: float) -> bool:
    st = s.views[0].state(t)
    v = s.views[0].vehicle
    return bool(np.allclose(from_scene(v.frame.position), st.position, atol=1e-6)
                and np.allclose(np.abs(np.dot(v.frame.wxyz, st.wxyz)), 1.0, atol=1e-6))


def chart_colours(page: Any) -> list[list[str]]:
    """The colour of each signal of each flight chart, as the page's legend chips show them."""
    return page.evaluate("() => window.__tsv.dock.cards.map(c => c.signals.map(n => window.__tsv.dock.colorOf(c, n)))")


def chart_image(page: Any, i: int) -> np.ndarray:
    return element_image(page.locator(CHART).nth(i))


def test_page_shows_sky_ground_vehicle_hud_and_plots(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    _, page, _ = live
    s = session(live)
    pause(s)
    s.seek(8.0)
    wait_overlay_at(page, 8.0)
    time.sleep(0.5)
    shot = png_array(page.screenshot(path=str(artifacts_dir / "viewer_start.png")))
    box = page.locator(CANVAS).bounding_box()
    dock = page.locator("#tsv-dock").bounding_box()
    assert box and dock and dock["y"] > box["y"] + 0.5 * box["height"], "the plots dock covers the 3D view"
    x0, x1 = int(box["x"]) + 330, int(box["x"] + box["width"]) - 10  # right of the HUD
    sky = shot[int(box["y"]) + 5:int(box["y"]) + 25, x0:x1]
    ground = shot[int(dock["y"]) - 30:int(dock["y"]) - 5, x0:x1]
    assert np.mean(sky[..., 2]) > np.mean(sky[..., 0]) + 30, "no blue sky at the top of the 3D view"
    g = ground.reshape(-1, 3).mean(axis=0)
    assert g[0] > g[2] + 10 and 60 < g.mean() < 200, f"no ground colour under the horizon ({g})"
    # the vehicle: its light wing skin near the middle of the free part of the 3D view
    cy = int(box["y"] + (dock["y"] - box["y"]) / 2)
    cx = int(box["x"] + box["width"] / 2)
    mid = shot[cy - 120:cy + 120, cx - 160:cx + 160]
    assert colour_pixels(mid, (225, 225, 215), 25) > 300, "the vehicle is not in the middle of the free view"
    assert page.locator("#tsv-pfd").is_visible() and page.locator("#tsv-readouts").is_visible()


def test_charts_draw_curves_in_their_series_colours(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    _, page, _ = live
    cols = chart_colours(page)
    assert len(cols) >= 4
    for i, colours in enumerate(cols):
        img = chart_image(page, i)
        for c in dict.fromkeys(colours):
            assert colour_pixels(img, c, 45) > 40, f"chart {i}: no curve pixels in its series colour {c}"
    # a y axis with tick labels: dark text pixels left of the plot area
    img = chart_image(page, 0)
    assert colour_pixels(img[:, :40], (85, 85, 85), 60) > 20, "chart 0 has no y-axis labels"
    # negative control: an empty chart has no curve pixels in any of those colours (a blank chart fails)
    page.click("#tsv-add-chart")
    wait_for(lambda: page.locator(CHART).count() == len(cols) + 1, what="the new chart")
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    blank = chart_image(page, len(cols))
    assert all(colour_pixels(blank, c, 45) == 0 for cc in cols for c in cc)
    page.locator(".tsv-card").nth(len(cols)).locator(".tsv-close").click()
    wait_for(lambda: page.locator(CHART).count() == len(cols), what="the chart to close")


def cursor_column(img: np.ndarray) -> float:
    """Mean x of the dark vertical cursor line in a chart image (its darkest full-height column)."""
    dark = (img.max(axis=2) < 60).sum(axis=0)
    return float(np.argmax(dark))


def test_time_cursor_follows_playback_and_a_click_seeks(live: tuple[ViewerApp, Any, Path]) -> None:
    app, page, _ = live
    s = session(live)
    pause(s)
    s.seek(4.0)
    wait_overlay_at(page, 4.0)
    x_expected = page.evaluate("() => window.__tsv.dock.cards[0].chart.xpix(4.0)")
    assert abs(cursor_column(chart_image(page, 0)) - x_expected) <= 2.0
    s.toggle_play()
    wait_for(lambda: s.playback.time > 5.2, timeout=60.0, what="playback past 5.2 s")
    pause(s)
    t = s.playback.time
    wait_overlay_at(page, t)
    assert t > 5.0
    x2 = page.evaluate(f"() => window.__tsv.dock.cards[0].chart.xpix({t})")
    assert abs(cursor_column(chart_image(page, 0)) - x2) <= 2.0, "the cursor did not follow playback"
    # click on a chart: the flight goes there
    box = page.locator(f"{CHART} .tsv-chart-top").nth(1).bounding_box()
    assert box is not None
    px = 0.7 * box["width"]
    t_click = page.evaluate(f"() => window.__tsv.dock.cards[1].chart.xval({px})")
    page.mouse.click(box["x"] + px, box["y"] + 0.5 * box["height"])
    wait_for(lambda: abs(s.playback.time - t_click) < 0.02, what="the click to seek")
    wait_for(lambda: pose_is(s, s.playback.time), what="the pose at the clicked time")
    # drag on the timeline
    tl = page.locator("#tsv-timeline").bounding_box()
    assert tl is not None
    page.mouse.move(tl["x"] + 60, tl["y"] + 5)
    page.mouse.down()
    page.mouse.move(tl["x"] + 0.3 * tl["width"], tl["y"] + 5, steps=5)
    page.mouse.up()
    wait_for(lambda: s.playback.time < t_click - 1.0, what="the timeline drag to seek")


def test_signal_picker_plots_any_column_with_its_unit(live: tuple[ViewerApp, Any, Path]) -> None:
    _, page, _ = live
    card = page.locator(".tsv-card").nth(0)
    card.locator(".tsv-pick").click()
    picker = page.locator("#tsv-picker")
    picker.wait_for()
    # every column of the file is offered, units from the variable table
    units = page.evaluate("""() => Object.fromEntries([...document.querySelectorAll('#tsv-picker .tsv-item')]
        .map(e => [e.dataset.signal, e.querySelector('.tsv-unit').textContent]))""")
    assert units["pitch"] == "deg" and units["omega1"] == "rpm" and units["p"] == "deg/s" and units["ref_pitch"] == "deg"
    assert units["omega1_act"] == "rpm" and units["airspeed"] == "m/s" and units["phase"] == ""
    assert len(units) == len(session(live).app.runs.primary.columns) - 1  # all but time
    picker.locator(".tsv-search").fill("omega1_act")
    picker.locator('[data-signal="omega1_act"]').click()
    page.keyboard.press("Escape")
    wait_for(lambda: "omega1_act" in card.locator(".tsv-card-head").inner_text(), what="the new chip")
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    colour = page.evaluate("() => window.__tsv.dock.colorOf(window.__tsv.dock.cards[0], 'omega1_act')")
    assert colour_pixels(chart_image(page, 0), colour, 45) > 40, "the picked signal is not drawn"
    card.locator(".tsv-chip", has_text="omega1_act").locator(".tsv-x").click()
    wait_for(lambda: "omega1_act" not in card.locator(".tsv-card-head").inner_text(), what="the chip to go")


def test_setpoint_against_actual_is_one_click(live: tuple[ViewerApp, Any, Path]) -> None:
    _, page, _ = live
    i = next(k for k, c in enumerate(page.evaluate("() => window.__tsv.dock.cards.map(c => c.signals)")) if "roll_zxy" in c)
    card = page.locator(".tsv-card").nth(i)
    card.locator(".tsv-chip", has_text="roll_zxy").locator(".tsv-addref").click()
    wait_for(lambda: "ref_roll_zxy" in card.locator(".tsv-card-head").inner_text(), what="the setpoint chip")
    assert card.locator(".tsv-chip.ref", has_text="ref_roll_zxy").count() == 1  # drawn dashed in roll's colour
    sigs = page.evaluate(f"() => window.__tsv.dock.cards[{i}].signals")
    assert sigs.index("ref_roll_zxy") > sigs.index("roll_zxy")
    page.evaluate(f"() => {{ const d = window.__tsv.dock, c = d.cards[{i}];"
                  " c.signals = c.signals.filter(n => n !== 'ref_roll_zxy'); d.fillCard(c); d.save(); }")


def test_hud_shows_the_values_of_the_current_sample(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    app, page, _ = live
    s = session(live)
    pause(s)
    tr = app.runs.primary.traj
    for t_want, frame, name in ((14.3, "WING", "viewer_turn_hud.png"), (1.0, "HOVER", "viewer_hover_hud.png")):
        i = int(np.argmin(np.abs(tr.time - t_want)))
        t = float(tr.time[i])
        s.seek(t)
        wait_overlay_at(page, t)

        def hud(key: str) -> str:
            return page.locator(f'[data-hud="{key}"]').text_content() or ""

        wait_for(lambda: hud("airspeed") == f"{tr['airspeed'][i]:.1f}", what=f"the HUD airspeed at t = {t}")
        assert hud("height") == f"{app.ground_d - tr['pos_d'][i]:.1f}"
        assert hud("ref_airspeed") == f"ref {tr['ref_airspeed'][i]:.1f}"  # setpoints beside the values
        assert hud("ref_height") == f"ref {app.ground_d - tr['ref_pos_d'][i]:.1f}"
        assert float(hud("elev").split()[1].rstrip("\u00b0")) == pytest.approx(tr["pitch"][i] * DEG, abs=0.051)
        # alpha and beta are shown above 1 m/s of air (alpha: in the plane of symmetry), "n/a" below
        v = float(tr["airspeed"][i])
        for key, shown in (("alpha", v * math.cos(tr["beta"][i]) > AIR_DATA_MIN_SPEED), ("beta", v > AIR_DATA_MIN_SPEED)):
            got = hud(key).split()[1].rstrip("\u00b0")
            assert (got == "n/a") if not shown else float(got) == pytest.approx(tr[key][i] * DEG, abs=0.051), (key, got, v)
            if frame == "WING":
                assert shown, "the turn flies at 14 m/s: its air data is shown"
        heading = math.degrees(heading_angle_of(s.views[0].state(t).wxyz)) % 360
        assert int(hud("heading")) == round(heading) % 360
        assert hud("frame").startswith(frame)
        if frame == "WING":  # banked in the turn: the ball rolls
            assert abs(tr["roll"][i]) > math.radians(10)
            assert f"roll {tr['roll'][i] * DEG:.1f}" in hud("frame")
        else:  # hover: the attitude of the hover frame, level, 90 deg nose up
            assert "pitch 0.0" in hud("frame") and hud("elev").startswith("\u03b8n 90.0")
        page.locator("#tsv-hud").screenshot(path=str(artifacts_dir / name))


def test_keyboard_shortcuts(live: tuple[ViewerApp, Any, Path]) -> None:
    _, page, _ = live
    s = session(live)
    pause(s)
    s.seek(3.0)
    box = page.locator(CANVAS).bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + 0.6 * box["width"], box["y"] + 30)  # focus the 3D view
    page.keyboard.press("Space")
    wait_for(lambda: s.playback.playing, what="Space to play")
    page.keyboard.press("Space")
    wait_for(lambda: not s.playback.playing, what="Space to pause")
    s.seek(3.0)
    ts = s.app.runs.sample_times()
    page.keyboard.press("ArrowRight")
    wait_for(lambda: abs(s.playback.time - ts[301]) < 1e-9, what="ArrowRight to step one sample")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    wait_for(lambda: abs(s.playback.time - ts[299]) < 1e-9, what="ArrowLeft to step back")
    page.keyboard.press("Shift+ArrowRight")
    wait_for(lambda: abs(s.playback.time - (ts[299] + 1.0)) < 1e-9, what="Shift+ArrowRight to step 1 s")
    page.keyboard.press("+")
    wait_for(lambda: s.playback.speed == 2.0 and s.panels.speed.value == "x2", what="+ to speed up")
    page.keyboard.press("-")
    wait_for(lambda: s.playback.speed == 1.0, what="- to slow down")
    page.keyboard.press("End")
    wait_for(lambda: s.playback.time == s.app.runs.t1, what="End")
    cam = s.camera_mode
    page.keyboard.press("c")
    wait_for(lambda: s.camera_mode != cam, what="C to change the camera")
    s.panels.camera.value = "Chase"
    s.set_camera("Chase")


def test_each_tab_plays_on_its_own(live: tuple[ViewerApp, Any, Path]) -> None:
    app, page, _ = live
    s1 = session(live)
    pause(s1)
    s1.seek(2.0)
    other = page.context.new_page()
    try:
        other.goto(page.url)
        s2 = app.session(index=1)
        other.wait_for_selector(f"{CHART} canvas", timeout=30000)
        s2.seek(10.0)
        page.get_by_role("button", name="Play").click()
        wait_for(lambda: s1.playback.playing, what="tab 1 to play")
        wait_for(lambda: s1.playback.time > 2.5, timeout=60.0, what="tab 1 playing on")
        assert not s2.playback.playing and s2.playback.time == 10.0
        wait_overlay_at(other, 10.0, "tab 2's overlay")
        pause(s1)
    finally:
        other.close()
    wait_for(lambda: len(app.all_sessions()) == 1, what="the closed tab's session to end")


def test_second_run_shows_a_second_vehicle_and_overlaid_plots(live: tuple[ViewerApp, Any, Path],
                                                             artifacts_dir: Path) -> None:
    app, page, d = live
    s = session(live)
    pause(s)
    second = d / "faster.csv"
    write_csv(str(second), hover_to_cruise(duration=18.0, rate=50.0, cruise_speed=17.0, lag=0.8, wind_e=2.0))
    page.locator(f'[id="file_upload_{s.panels.add_upload._impl.uuid}"]').set_input_files(str(second))
    wait_for(lambda: len(app.runs) == 2 and len(s.views) == 2, what="the second run")
    wait_for(lambda: page.evaluate("() => window.__tsv.data.runs.length") == 2, what="the overlay's second run")
    try:
        s.set_camera("Free")
        s.set_option("display_scale", 10.0)  # the runs are tens of metres apart: enlarge both vehicles
        s.seek(12.0)
        p0, p1 = (v.state(12.0).position for v in s.views)
        mid = 0.5 * (p0 + p1)
        span = float(np.linalg.norm(p1 - p0))
        c = s.client.camera
        c.position = (mid + np.array([0.9 * span, -0.2 * span, 0.35 * span])) * 10.0
        c.look_at = mid * 10.0
        wait_overlay_at(page, 12.0)
        time.sleep(0.8)
        with_ghost = png_array(page.locator(CANVAS).screenshot())
        page.screenshot(path=str(artifacts_dir / "viewer_two_runs.png"))
        s.views[1].vehicle.set_visible(False)

        def changed() -> int:   # pixels that change once the page has drawn the second vehicle hidden
            without = png_array(page.locator(CANVAS).screenshot())
            return int(np.count_nonzero(np.abs(with_ghost.astype(int) - without.astype(int)).max(axis=2) > 40))

        wait_for(lambda: changed() > 150, timeout=60.0,
                 what="the second vehicle to be drawn (more than 150 pixels change when it is hidden)")
        s.views[1].vehicle.set_visible(True)
        # plots: the second run's curves in the lighter shade of each series colour
        light = page.evaluate("() => window.__tsv.lighten(window.__tsv.dock.colorOf(window.__tsv.dock.cards[1], 'airspeed'), 0.45)")
        i_air = page.evaluate("() => window.__tsv.dock.cards.findIndex(c => c.signals.includes('airspeed'))")
        assert colour_pixels(chart_image(page, i_air), light, 25) > 40, "the second run is not overlaid"
        assert page.locator("#tsv-readouts th").count() == 3  # time + one column per run
        assert RUN_STYLES[1][1] in page.locator("#tsv-readouts").inner_html()
    finally:
        app.remove_last_run(None)
        s.set_option("display_scale", 1.0)
        s.set_camera("Chase")
    wait_for(lambda: len(s.views) == 1 and page.evaluate("() => window.__tsv.data.runs.length") == 1,
             what="the run to be removed")


def test_envelope_curves_stay_drawn_after_changing_the_trim_point(live: tuple[ViewerApp, Any, Path],
                                                                 artifacts_dir: Path) -> None:
    app, page, _ = live
    s = session(live)
    page.click("#tsv-tab-envelope")
    charts = page.locator(".tsv-chart-envelope")
    wait_for(lambda: charts.count() == 3, what="the envelope charts")

    def check(i_point: int) -> None:
        wait_for(lambda: page.evaluate("() => window.__tsv.last.trim") == i_point, what=f"trim point {i_point}")
        page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        for k in range(3):
            img = element_image(charts.nth(k))
            assert colour_pixels(img, (34, 34, 34), 30) > 60, f"envelope chart {k}: no trim curve at point {i_point}"
            assert colour_pixels(img, RUN_STYLES[0][1], 40) > 8, f"envelope chart {k}: no flight trace/point"
        omega, delta = element_image(charts.nth(1)), element_image(charts.nth(2))
        assert colour_pixels(omega, (224, 32, 32), 40) > 30 and colour_pixels(delta, (224, 32, 32), 40) > 60  # limits

    # the trim-point slider of the GUI, typed into like a user
    box = page.locator(f'[id="{s.envelope.point._impl.uuid}"]').locator("xpath=../..").locator("input").last
    if not box.is_visible():
        page.get_by_text("Envelope", exact=True).first.click()
    check(s.envelope.selected())
    for i_point in (6, 14):
        box.fill(str(i_point))
        box.press("Enter")
        check(i_point)
    page.screenshot(path=str(artifacts_dir / "viewer_envelope.png"))
    # a click on a trim curve picks the nearest trim point
    b = charts.nth(0).bounding_box()
    assert b is not None
    page.mouse.click(b["x"] + 0.25 * b["width"], b["y"] + 0.5 * b["height"])
    wait_for(lambda: s.envelope.selected() not in (14,), what="the click to pick a trim point")
    page.click("#tsv-tab-flight")


def test_time_slider_moves_the_aircraft(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    _, page, _ = live
    s = session(live)
    pause(s)
    root = page.locator(f'[id="{s.panels.time_slider._impl.uuid}"]')
    thumb = root.get_by_role("slider")
    thumb.focus()
    thumb.press("End")
    wait_for(lambda: abs(s.playback.time - s.app.runs.t1) < 1e-9, what="the slider End key to reach the server")
    wait_for(lambda: pose_is(s, s.app.runs.t1), what="the pose at the last sample")
    thumb.press("Home")
    wait_for(lambda: pose_is(s, s.app.runs.t0), what="the pose at the first sample")
    box = root.locator("xpath=../..").locator("input").last
    box.fill("11.5")
    box.press("Enter")
    tr = s.app.runs.primary
    i = int(np.argmin(np.abs(tr.traj.time - 11.5)))
    wait_for(lambda: pose_is(s, float(tr.traj.time[i])), what="the pose at t = 11.5 s")
    assert np.allclose(from_scene(s.views[0].vehicle.frame.position), tr.sampler.pos_view[i])
    wait_overlay_at(page, float(tr.traj.time[i]))
    page.screenshot(path=str(artifacts_dir / "viewer_cruise.png"))


def test_play_advances_time_at_real_speed(live: tuple[ViewerApp, Any, Path]) -> None:
    _, page, _ = live
    s = session(live)
    pause(s)
    s.seek(2.0)
    wait_for(lambda: pose_is(s, 2.0), what="seek to 2 s")
    p0 = from_scene(s.views[0].vehicle.frame.position)
    page.get_by_role("button", name="Play").click()
    wait_for(lambda: s.playback.playing, what="play to start")
    # x1: a second of data per second of wall time, measured on the playback's own clock (a loaded machine
    # delivers fewer frames, each a longer step: the rate is the same)
    t_a, w_a = s.playback.clock()
    wait_for(lambda: s.playback.clock()[1] > w_a + 1.0, timeout=60.0, what="a second of playback")
    t_b, w_b = s.playback.clock()
    rate = (t_b - t_a) / (w_b - w_a)
    assert rate == pytest.approx(1.0, rel=1e-9), f"x1 playback advanced {rate:.4f} s of data per s of wall time"
    assert not np.allclose(from_scene(s.views[0].vehicle.frame.position), p0)
    wait_for(lambda: abs(float(s.panels.time_slider.value) - s.playback.time) < 0.5, what="slider follows playback")
    page.get_by_role("button", name="Pause").click()
    wait_for(lambda: not s.playback.playing, what="pause")
    t_c = s.playback.time
    time.sleep(0.3)
    assert s.playback.time == t_c


def test_envelope_view_shows_trim_point(live: tuple[ViewerApp, Any, Path], artifacts_dir: Path) -> None:
    _, page, _ = live
    s = session(live)
    ev = s.envelope
    assert ev.env is not None
    ev.point.value = 6
    page.locator(f'[id="{ev.show._impl.uuid}"]').check()
    wait_for(lambda: ev.active and ev.vehicle.last is not None, what="the trim view to open")
    exp = trim_state(ev.env, 6, ev.position)
    wait_for(lambda: np.allclose(np.abs(np.dot(ev.vehicle.frame.wxyz, exp.wxyz)), 1.0, atol=1e-9),
             what="the trim attitude")
    assert ev.vehicle.frame.visible and not s.views[0].vehicle.frame.visible
    last = ev.vehicle.last
    assert last is not None and np.isclose(last.delta1, np.radians(ev.env["delta_deg"][6]))
    assert last.omega1 < 0 < last.omega2
    time.sleep(1.0)
    page.screenshot(path=str(artifacts_dir / "viewer_trim_point.png"))
    page.locator(f'[id="{ev.show._impl.uuid}"]').uncheck()
    wait_for(lambda: not ev.active and s.views[0].vehicle.frame.visible, what="the trim view to close")


def test_bad_upload_is_reported_and_keeps_the_flight(live: tuple[ViewerApp, Any, Path]) -> None:
    app, page, d = live
    s = session(live)
    before = app.runs
    bad = d / "garbage.csv"
    bad.write_bytes(b"\x00\xff\x10 not a trajectory")
    page.locator(f'[id="file_upload_{s.panels.upload._impl.uuid}"]').set_input_files(str(bad))
    page.get_by_text("Trajectory not loaded").first.wait_for(timeout=10000)
    wait_for(lambda: "binary file" in s.panels.file_status.content, what="the error in the Runs folder")
    assert app.runs is before
    good = d / "short.csv"
    write_csv(str(good), hover_to_cruise(duration=5.0, rate=50.0))
    page.locator(f'[id="file_upload_{s.panels.upload._impl.uuid}"]').set_input_files(str(good))
    wait_for(lambda: "Loaded **short.csv**" in s.panels.file_status.content, what="the uploaded trajectory")
    assert app.runs.primary.traj.n == 251 and float(s.panels.time_slider.max) == pytest.approx(5.0)
    wait_for(lambda: page.evaluate("() => window.__tsv.data.runs[0].name") == "short.csv", what="the overlay's new run")


def test_export_writes_html_with_plots_hud_and_cursor_offline(live: tuple[ViewerApp, Any, Path],
                                                               artifacts_dir: Path) -> None:
    app, page, d = live
    s = session(live)
    out = d / "export.html"
    s.panels.export_path.value = str(out)
    button = page.get_by_role("button", name="Export offline HTML")
    if not button.is_visible():
        page.get_by_text("Export", exact=True).click()  # the folder starts collapsed
    button.click()
    wait_for(lambda: "Wrote" in s.panels.export_status.content, timeout=60.0, what="the export to finish")
    assert b"__VISER_EMBED_DATA__" in out.read_bytes()
    offline = page.context.new_page()
    try:
        offline.goto(out.as_uri())
        offline.wait_for_selector(f"{CHART} canvas", timeout=30000)
        wait_for(lambda: (offline.evaluate("() => window.__tsv.last ? window.__tsv.last.t : -1") or -1) > 0.3,
                 timeout=20.0, what="the recording to play")
        t_a = offline.evaluate("() => window.__tsv.last.t")
        wait_for(lambda: canvas_has_pixels(offline), timeout=60.0, what="the exported HTML to render the 3D scene")
        cols = offline.evaluate("() => window.__tsv.dock.cards.map(c => c.signals.map(n => window.__tsv.dock.colorOf(c, n)))")
        wait_for(lambda: all(colour_pixels(element_image(offline.locator(CHART).first), c, 45) > 40
                             for c in dict.fromkeys(cols[0])), timeout=60.0,
                 what=f"the exported chart's curve pixels in each of {list(dict.fromkeys(cols[0]))}")
        wait_for(lambda: offline.evaluate("() => window.__tsv.last.t") != t_a, timeout=60.0,
                 what="the exported plots' cursor to move")  # (it loops)
        assert offline.locator('[data-hud="airspeed"]').text_content() not in ("", "n/a")
        assert offline.locator("#tsv-readouts td").count() > 10
        offline.screenshot(path=str(artifacts_dir / "viewer_offline_export.png"))
        # offline, a click on a chart seeks the recording (through viser's playback bar) and pauses it
        box = offline.locator(f"{CHART} .tsv-chart-top").first.bounding_box()
        assert box is not None
        t_click = offline.evaluate(f"() => window.__tsv.dock.cards[0].chart.xval({0.3 * box['width']})")
        offline.mouse.click(box["x"] + 0.3 * box["width"], box["y"] + 0.5 * box["height"])
        wait_for(lambda: abs(offline.evaluate("() => window.__tsv.clock().t") - t_click) < 0.04,  # one recorded frame (30 fps)
                 what="the offline click to seek the recording")
        time.sleep(0.5)
        assert abs(offline.evaluate("() => window.__tsv.clock().t") - t_click) < 0.04, "the recording did not pause"
    finally:
        offline.close()
