"""The viewer's default plots through hover, on the real ``transition`` flight (issue 21): the attitude
chart is continuous (Z-X-Y angles, viewer/attitude.py) and alpha/beta are a gap, not a spike, where
the airspeed is below 1 m/s, in the live view (the flight pushed row by row as it is simulated) and
in the exported HTML.  Checked on the data the page plots and on its pixels; screenshots in
test-artifacts/.  (Its own module: playwright's sync API cannot nest in the shared page of
test_viewer_browser.py.)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from test_viewer_browser import CHART, wait_for
from viewer.attitude import AIR_DATA_MIN_SPEED
from viewer.browser import BrowserMissing, browser_page, chromium_path, element_image, hex_rgb, wait_live
from viewer.cli import load_params
from viewer.export import export_html, free_port
from viewer.live import LiveViewer
from viewer.loading import trajectory_from_array
from viewer.runs import RunSet
from viewer.vehicle import VehicleGeometry

DEG = 180.0 / math.pi
JUMP_BOUND = 5.0  # deg: the largest change between two consecutive samples of a plotted angle (10 ms)
STROKE_BOUND = 0.15  # the longest vertical stroke of one colour in one pixel column, share of the plot height
ATTITUDE = ("pitch_zxy", "yaw_zxy")  # a default chart holding either is an attitude chart


@pytest.fixture(scope="module")
def transition(unpacked) -> np.ndarray:
    from tailsitter_fmu.flight import scenarios

    return scenarios.run(scenarios.load("transition"), fmu=unpacked).result


def _need_browser() -> None:
    try:
        chromium_path()
    except BrowserMissing as e:
        pytest.fail(str(e))


def plotted(page: Any) -> dict[str, Any]:
    """What the page draws: its default charts' signals, and each signal's samples in display units."""
    return page.evaluate("""() => {
      const d = window.__tsv.data, r = d.runs[0], out = {charts: [], t: Array.from(r.t), y: {}};
      for (const c of window.__tsv.dock.cards) {
        out.charts.push(c.signals.slice());
        for (const n of c.signals) if (r.cols[n]) out.y[n] = Array.from(r.cols[n], v => v * d.signals[n].k);
      }
      for (const n of ["roll", "yaw", "airspeed", "beta"]) out.y["_" + n] = Array.from(r.cols[n], v => v * d.signals[n].k);
      return out;
    }""")


def largest_step(y: np.ndarray) -> float:
    d = np.abs(np.diff(y))
    d = d[np.isfinite(d)]
    return float(d.max()) if d.size else 0.0


def longest_stroke(img: np.ndarray, colour: str, skip: tuple[int, int] | None) -> int:
    """The longest vertical run of pixels of ``colour`` in one pixel column (a jump draws one)."""
    c = np.array(hex_rgb(colour), dtype=np.int16)
    mask = np.abs(img.astype(np.int16) - c).max(axis=2) <= 40
    if skip is not None:
        mask[:, max(0, skip[0]):skip[1]] = False
    best = 0
    for col in mask.T:
        if col.any():
            edges = np.flatnonzero(np.diff(np.concatenate([[0], col.astype(np.int8), [0]])))
            best = max(best, int((edges[1::2] - edges[::2]).max()))
    return best


def chart_geometry(page: Any, i: int) -> dict[str, Any]:
    return page.evaluate(f"""() => {{ const c = window.__tsv.dock.cards[{i}], ch = c.chart, M = window.__tsv.chartMargins;
        const t = window.__tsv.last ? window.__tsv.last.t : null;
        return {{colours: c.signals.map(n => window.__tsv.dock.colorOf(c, n)), h: ch.h - M.top - M.bottom,
                 cursor: t === null ? null : ch.xpix(t), gap: [ch.xpix(0.1), ch.xpix(1.8)], top: M.top,
                 bottom: ch.h - M.bottom}}; }}""")


def strokes(page: Any, i: int) -> tuple[dict[str, int], dict[str, Any], np.ndarray]:
    """The longest vertical stroke of each colour of chart i (the cursor's columns left out)."""
    img = element_image(page.locator(CHART).nth(i))
    info = chart_geometry(page, i)
    cur = None if info["cursor"] is None else (int(info["cursor"]) - 6, int(info["cursor"]) + 7)
    plot = img[int(info["top"]) + 2:int(info["bottom"]) - 2]
    return {c: longest_stroke(plot, c, cur) for c in dict.fromkeys(info["colours"])}, info, plot


def check_default_plots(page: Any, shot: Path) -> None:
    p = plotted(page)
    t = np.array(p["t"])
    y = {k: np.array(v, dtype=float) for k, v in p["y"].items()}
    charts = p["charts"]
    att = [i for i, c in enumerate(charts) if any(n in c for n in ATTITUDE)]
    assert len(att) == 2 and ["pitch_zxy", "ref_pitch_zxy", "alpha"] in charts, charts
    assert ["yaw_zxy", "ref_yaw_zxy", "roll_zxy"] in charts, charts
    # the data: no plotted angle jumps by more than JUMP_BOUND between samples; the FMU's ZYX roll and
    # yaw, which the attitude chart showed before, jump by 360 deg in the hover phases
    for i in att:
        for n in charts[i]:
            assert largest_step(y[n]) < JUMP_BOUND, f"{n} jumps by {largest_step(y[n]):.1f} deg in one sample"
    assert largest_step(y["_roll"]) > 300 and largest_step(y["_yaw"]) > 300
    assert 80 < np.nanmax(y["pitch_zxy"]) < 100 and np.nanmin(y["pitch_zxy"]) < 20   # hover and cruise
    # alpha: a gap where the air is slower than 1 m/s in the plane of symmetry (hover), shown elsewhere
    in_plane = y["_airspeed"] * np.cos(y["_beta"] / DEG)
    alpha = y["alpha"]
    assert np.all(np.isnan(alpha[in_plane <= AIR_DATA_MIN_SPEED * (1 - 1e-6)]))
    assert np.all(np.isfinite(alpha[in_plane > AIR_DATA_MIN_SPEED * (1 + 1e-6)]))
    hover = (t < 1.9) & np.isnan(alpha)
    assert hover.sum() > 150, "no hover gap at the start of the transition"
    # the pixels: every default attitude chart, each series colour
    page.evaluate("() => new Promise(r => setTimeout(r, 500))")  # the charts redraw at most 3 times/s
    page.screenshot(path=str(shot))
    for i in att:
        got, info, plot = strokes(page, i)
        print(f"chart {charts[i]}: longest vertical strokes {got} px of a {info['h']} px plot")
        # (a curve may hide another: the transition's roll lies on its yaw, both 0)
        assert max(got.values()) > 0, f"chart {i}: no curve drawn"
        for colour, stroke in got.items():
            assert stroke <= STROKE_BOUND * info["h"], (f"chart {i} ({charts[i]}): a vertical stroke of {stroke} px in "
                                                         f"{colour}, {stroke / info['h']:.0%} of the plot height")
        if "alpha" in charts[i]:   # no alpha pixels over the hover at the start: a gap
            colour = info["colours"][charts[i].index("alpha")]
            c = np.array(hex_rgb(colour), dtype=np.int16)
            a, b = int(info["gap"][0]), int(info["gap"][1])
            region = plot[:, a:b]
            assert not (np.abs(region.astype(np.int16) - c).max(axis=2) <= 40).any(), "alpha drawn in the hover"


def test_live_view_of_the_transition_plots_hover_without_jumps(transition: np.ndarray, unpacked,
                                                                artifacts_dir: Path) -> None:
    """The flight simulated while the page shows it (the live path: rows appended as they come)."""
    from tailsitter_fmu.flight import scenarios

    _need_browser()
    params = load_params(None)
    live = LiveViewer("127.0.0.1", free_port(), VehicleGeometry.from_parameters(params), params,
                      name="transition.csv", realtime=False)
    try:
        with browser_page(1280, 1000) as page:
            page.goto(live.url)
            wait_live(live.server, page, timeout=40.0)
            assert live.wait_for_browser(timeout=5.0)
            res = scenarios.run(scenarios.load("transition"), fmu=unpacked, on_rows=live.on_rows)
            live.finish()
            t1 = float(res.result["time"][-1])
            wait_for(lambda: page.evaluate("() => window.__tsv && window.__tsv.data ? window.__tsv.data.t1 : -1") == t1,
                     timeout=30.0, what="the whole flight in the page")
            wait_for(lambda: page.evaluate("() => window.__tsv.last.live") is False, what="the live flag to go")
            assert np.array_equal(res.result, transition)   # the flight the other test exports
            # every row reached the page once, in order (a tab that connected while the flight started
            # used to miss the rows pushed while it was being set up)
            got_t = np.array(page.evaluate("() => Array.from(window.__tsv.data.runs[0].t)"))
            assert np.array_equal(got_t, transition["time"]), (got_t.size, transition.size)
            check_default_plots(page, artifacts_dir / "viewer_transition_live.png")
            # negative control: the FMU's ZYX yaw and roll, as the attitude chart showed them, fail the check
            n = page.evaluate("() => { window.__tsv.dock.addChart(['yaw', 'roll']); return window.__tsv.dock.cards.length; }")
            page.evaluate("() => new Promise(r => setTimeout(r, 600))")
            got, info, _ = strokes(page, n - 1)
            print(f"ZYX yaw, roll: longest vertical strokes {got} px of a {info['h']} px plot")
            page.screenshot(path=str(artifacts_dir / "viewer_transition_live_zyx.png"))
            assert max(got.values()) > 0.5 * info["h"], (got, info["h"])
    finally:
        live.close()


def test_exported_html_of_the_transition_plots_hover_without_jumps(transition: np.ndarray, tmp_path: Path,
                                                                    artifacts_dir: Path) -> None:
    _need_browser()
    params = load_params(None)
    runs = RunSet([trajectory_from_array(transition, "transition.csv")], float(params.get("ground_d", 0.0)))
    out = export_html(runs, VehicleGeometry.from_parameters(params), tmp_path / "transition.html", params=params)
    with browser_page(1280, 1000) as page:
        page.goto(out.as_uri())
        page.wait_for_selector(f"{CHART} canvas", timeout=30000)
        wait_for(lambda: (page.evaluate("() => window.__tsv.last ? window.__tsv.last.t : -1") or -1) > 0.3,
                 timeout=20.0, what="the recording to play")
        check_default_plots(page, artifacts_dir / "viewer_transition_export.png")
