"""`tailsitter-fmu sitl ardupilot --live`: the real ArduPlane's flight in the web viewer while it flies
(pixels of the charts mid-flight, the flight growing in the page), then served until Ctrl-C."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sitl_support import ROOT, instance
from test_viewer_browser import chart_colours, chart_image, wait_for
from test_viewer_live import _need_browser, _reader, _wait_line
from viewer.browser import browser_page, colour_pixels
from viewer.export import free_port


def test_live_shows_the_flight_while_ardupilot_flies_it(fmu_path: Path, tmp_path: Path, artifacts_dir: Path) -> None:
    _need_browser()
    out = tmp_path / "live.csv"
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "tailsitter_fmu", "sitl", "ardupilot", "--mission", "circuit",
                             "--out", str(out), "--fmu", str(fmu_path), "--live", "--port", str(port), "--speedup", "10",
                             "-I", str(instance(17))],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: list[str] = []
    t_page = lambda page: page.evaluate(  # noqa: E731
        "() => window.__tsv && window.__tsv.data ? window.__tsv.data.t1 : -1")
    try:
        q = _reader(proc)
        _wait_line(q, "live view: http://", 60.0, seen)
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            _wait_line(q, "mission of 5 items uploaded", 120.0, seen)
            wait_for(lambda: t_page(page) > 60.0, timeout=120.0, what="the flight in the circuit, in the page")
            first = t_page(page)
            assert not out.exists(), "the flight is still going on"
            colours = chart_colours(page)
            for i, c in enumerate(colours):
                img = chart_image(page, i)
                assert max(colour_pixels(img, col, 45) for col in c) > 30, f"live chart {i} is blank"
            page.screenshot(path=str(artifacts_dir / "sitl_live.png"))
            wait_for(lambda: t_page(page) > first + 5.0, timeout=60.0, what="the flight growing in the page")
            _wait_line(q, f"wrote {out}", 300.0, seen)
            _wait_line(q, "still serving", 20.0, seen)
            from tailsitter_fmu.simulation import read_result

            t_end = read_result(out)["time"][-1]
            wait_for(lambda: t_page(page) == pytest.approx(t_end, abs=0.05), timeout=20.0, what="the whole flight")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, "".join(seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "landed upright" in "".join(seen)
