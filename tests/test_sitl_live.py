"""`tailsitter-fmu sitl ardupilot --live`: the real ArduPlane's flight in the web viewer while it flies
(pixels of the charts mid-flight, the flight growing in the page), then served until Ctrl-C.

What happens when is decided by events, not by how fast ArduPlane, the bridge and the browser run beside
each other: the command says when the vehicle flies the circuit (its progress lines, on standard output
at once even into a buffered pipe); the test then holds ArduPlane (SIGSTOP: in lockstep the whole flight
stops with it, and ``--packet-timeout`` is long enough for the hold) and checks the page at leisure, and
lets it fly on (SIGCONT).  ``--speedup 10`` paces the flight (at most 10 x real time: the circuit's last
80 s of simulated time take at least 8 s), so that the line is read long before the flight ends."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest

from cli_support import command, env_for
from sitl_support import ROOT, child_named, instance
from test_viewer_browser import chart_colours, chart_image, wait_for
from test_viewer_live import _need_browser, _reader, _wait_line
from viewer.browser import browser_page, colour_pixels
from viewer.export import free_port

pytestmark = pytest.mark.requires_ardupilot   # every test here flies the real ArduPlane SITL binary


def _charts_drawn(page) -> bool:  # type: ignore[no-untyped-def]
    return all(max(colour_pixels(chart_image(page, i), col, 45) for col in c) > 30
               for i, c in enumerate(chart_colours(page)))


def test_live_shows_the_flight_while_ardupilot_flies_it(fmu_path: Path, tmp_path: Path, artifacts_dir: Path) -> None:
    _need_browser()
    out = tmp_path / "live.csv"
    port = free_port()
    proc = subprocess.Popen(command(["sitl", "ardupilot", "--mission", "circuit", "--out", str(out), "--fmu",
                                     str(fmu_path), "--live", "--port", str(port), "--speedup", "10",
                                     "--packet-timeout", "600", "-I", str(instance(17))]),
                            cwd=ROOT, env=env_for(buffered=True), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    seen: list[str] = []
    t_page = lambda page: page.evaluate(  # noqa: E731
        "() => window.__tsv && window.__tsv.data ? window.__tsv.data.t1 : -1")
    try:
        q = _reader(proc)
        _wait_line(q, "live view: http://", 60.0, seen)
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            line = _wait_line(q, "s: cruise", 600.0, seen)       # transition done: the circuit, fixed-wing
            t_cruise = float(line.split("t =")[1].split(" s:")[0])
            arduplane = child_named(proc.pid, "arduplane")
            os.kill(arduplane, signal.SIGSTOP)                     # the flight holds in the circuit
            try:
                assert not out.exists() and "wrote" not in "".join(seen), "the flight ended before the line was read"
                wait_for(lambda: t_page(page) >= t_cruise - 0.1, timeout=120.0, what="the circuit in the page")
                held = t_page(page)
                wait_for(lambda: _charts_drawn(page), timeout=120.0, what="the live charts drawn")
                assert not out.exists() and proc.poll() is None, "the flight is still going on"
                page.screenshot(path=str(artifacts_dir / "sitl_live.png"))
            finally:
                os.kill(arduplane, signal.SIGCONT)
            wait_for(lambda: t_page(page) > held + 5.0, timeout=300.0, what="the flight growing in the page")
            _wait_line(q, f"wrote {out}", 600.0, seen)
            _wait_line(q, "still serving", 60.0, seen)
            from tailsitter_fmu.simulation import read_result

            t_end = read_result(out)["time"][-1]
            wait_for(lambda: t_page(page) == pytest.approx(t_end, abs=0.05), timeout=120.0, what="the whole flight")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0, "".join(seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "landed upright" in "".join(seen)
