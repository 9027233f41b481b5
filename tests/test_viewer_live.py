"""Live mode: the scenario runner's on_rows hook, the live viewer in a browser, ``simulate --live``.

Separate module: playwright's sync API cannot nest inside the browser module's shared page.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from test_viewer_browser import CHART, chart_colours, chart_image, wait_for
from viewer.browser import BrowserMissing, browser_page, chromium_path, colour_pixels, wait_live
from viewer.cli import load_params
from viewer.export import free_port
from viewer.live import LiveViewer
from viewer.synthetic import hover_to_cruise
from viewer.vehicle import VehicleGeometry

ROOT = Path(__file__).resolve().parent.parent
SHORT = """[scenario]
kind = "transition"
[transition]
cruise_speed = 8.0
hover_before = 0.5
accel_time = 2.0
cruise_time = 0.5
decel_time = 2.0
hover_after = 0.5
"""


def _need_browser() -> None:
    try:
        chromium_path()
    except BrowserMissing as e:
        pytest.fail(str(e))


def test_on_rows_hands_over_the_flight_in_slices_of_a_tenth_of_a_second(fmu_path: Path) -> None:
    from tailsitter_fmu.flight.scenarios import from_dict, run

    sc = from_dict({"scenario": {"kind": "hover"}, "hover": {"duration": 1.05}, "gust": {"speed": 0.0}})
    calls: list[np.ndarray] = []
    res = run(sc, fmu=fmu_path, on_rows=lambda rows: calls.append(np.array(rows, copy=True)))
    got = np.concatenate(calls)
    assert got.dtype == res.result.dtype and np.array_equal(got, res.result)  # every row once, in order
    sizes = [c.size for c in calls]
    # the first slice is t = 0 to 0.1 s (11 rows), then 0.1 s at 10 ms each, then the rest
    assert sizes[0] == 11 and sizes[1:-1] == [10] * (len(sizes) - 2) and 1 <= sizes[-1] <= 10
    assert calls[-1]["time"][-1] == res.result["time"][-1]


def test_live_viewer_shows_the_flight_as_it_grows(artifacts_dir: Path) -> None:
    _need_browser()
    flight = hover_to_cruise(duration=6.0, rate=100.0)
    params = load_params(None)
    live = LiveViewer("127.0.0.1", free_port(), VehicleGeometry.from_parameters(params), params,
                      name="growing.csv", realtime=False)
    try:
        with browser_page(1280, 800) as page:
            page.goto(live.url)
            wait_live(live.server, page, timeout=40.0)
            assert live.wait_for_browser(timeout=5.0)
            chunks = [flight[i:i + 10] for i in range(0, flight.size, 10)]
            for c in chunks[:20]:  # the first 2 s
                live.on_rows(c)
                time.sleep(0.01)
            app = live.app
            assert app is not None
            s = app.session()
            page.wait_for_selector(f"{CHART} canvas", timeout=20000)

            def page_t1() -> float:
                return float(page.evaluate("() => window.__tsv && window.__tsv.data ? window.__tsv.data.t1 : -1"))

            for c in chunks[20:40]:
                live.on_rows(c)
                time.sleep(0.03)
            wait_for(lambda: abs(page_t1() - 3.99) < 1e-9, what="the page to receive rows up to 3.99 s")
            wait_for(lambda: abs(s.playback.time - 3.99) < 1e-9, what="the tab to follow the newest sample")
            assert float(s.panels.time_slider.max) == pytest.approx(3.99)
            assert page.evaluate("() => window.__tsv.last.live") is True
            st = s.views[0].state(3.99)
            assert np.allclose(s.views[0].vehicle.frame.position / 10.0, st.position, atol=1e-6)
            for c in chunks[40:]:
                live.on_rows(c)
            live.finish()
            wait_for(lambda: abs(page_t1() - 6.0) < 1e-9, what="the last rows")
            wait_for(lambda: page.evaluate("() => window.__tsv.last.live") is False, what="the live flag to go")
            # the charts redraw after rows at most 3 times a second: wait for the drawing, not for a time
            for i, colours in enumerate(chart_colours(page)):
                wait_for(lambda: max(colour_pixels(chart_image(page, i), c, 45) for c in colours) > 30,  # noqa: B023
                         timeout=60.0, what=f"live chart {i} drawn")
            page.screenshot(path=str(artifacts_dir / "viewer_live.png"))
    finally:
        live.close()


def _reader(proc: subprocess.Popen) -> queue.Queue:
    q: queue.Queue = queue.Queue()

    def pump() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            q.put(line)
        q.put(None)

    threading.Thread(target=pump, daemon=True).start()
    return q


def _wait_line(q: queue.Queue, needle: str, timeout: float, seen: list[str]) -> str:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        try:
            line = q.get(timeout=0.2)
        except queue.Empty:
            continue
        if line is None:
            break
        seen.append(line)
        if needle in line:
            return line
    raise AssertionError(f"no line with {needle!r} within {timeout} s; output:\n{''.join(seen)}")


def test_simulate_live_flies_when_a_browser_connects_and_keeps_serving(fmu_path: Path, tmp_path: Path) -> None:
    _need_browser()
    scen = tmp_path / "short.toml"
    scen.write_text(SHORT)
    out = tmp_path / "live.csv"
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "tailsitter_fmu", "simulate", str(scen), "--out", str(out),
                             "--fmu", str(fmu_path), "--live", "--live-rate", "compute", "--port", str(port)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: list[str] = []
    try:
        q = _reader(proc)
        _wait_line(q, "live view: open", 60.0, seen)
        time.sleep(1.0)
        assert not out.exists(), "the flight must wait for a browser tab"
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            _wait_line(q, f"wrote {out}", 90.0, seen)
            assert out.is_file()
            _wait_line(q, "still serving", 10.0, seen)
            wait_for(lambda: page.evaluate("() => window.__tsv && window.__tsv.data ? window.__tsv.data.t1 : -1")
                     == pytest.approx(5.5), timeout=20.0, what="the whole flight in the page")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, "".join(seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    from tailsitter_fmu.simulation import read_result

    assert read_result(out)["time"][-1] == pytest.approx(5.5)


@pytest.mark.parametrize("extra, needle", [(["--envelope", "e.csv"], "--envelope is for the live view"),
                                           (["--live", "--port", "0"], "not a valid port")])
def test_simulate_live_bad_options_exit_2(tmp_path: Path, extra: list[str], needle: str) -> None:
    r = subprocess.run([sys.executable, "-m", "tailsitter_fmu", "simulate", "hover", "--out", str(tmp_path / "x.csv"),
                        *extra], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x.csv").exists()
