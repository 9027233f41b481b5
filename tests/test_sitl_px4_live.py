"""`tailsitter-fmu sitl px4 --mission circuit --live`: the real PX4's flight in the web viewer while it flies
(the charts drawn mid-flight, the view following the vehicle on the wing in the circuit, the flight growing
in the page), then served until Ctrl-C (exit 0), with no PX4 process left.

What happens when is decided by events, not by how fast PX4, the bridge and the browser run beside each
other.  PX4 says what it does on its ground-station link, which the test listens to (EXTENDED_SYS_STATE,
and its clock in ATTITUDE); at the message that says it flies on the wing, the watch's own thread holds PX4
(SIGSTOP: in lockstep the whole flight stops with it; ``--packet-timeout`` is longer than any hold; at 20 x
real time the whole flight takes less than the browser needs to start), the test waits until the page has
the flight up to PX4's clock, checks the page at leisure, and lets it fly on (SIGCONT).  The page itself is no
clock to go by: on this machine, with PX4 flying at 7 x real time, it answered a query only every few
seconds, by which time the flight had landed.  ``--speedup 20`` keeps the flight short (--live's default is
real time); nothing here depends on that speed.  The watch speaks first to PX4's ground-station port, so
that PX4 sends that link to it whatever the instance (PX4 adopts the first local sender)."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from px4_support import px4_instance
from sitl_support import ROOT
from tailsitter_fmu.sitl.px4 import GCS_PORT
from test_sitl_px4_faults import assert_nothing_left, px4_pids
from test_viewer_browser import chart_colours, chart_image, wait_for
from test_viewer_live import _need_browser, _reader, _wait_line
from viewer.browser import browser_page, colour_pixels
from viewer.export import free_port

pytestmark = pytest.mark.requires_px4   # flies the real PX4 SITL binary (../shared/px4)

SPEEDUP = 20.0         # --speedup: at most 20 x real time (--live's default, real time, would take minutes)
HOLD_TIMEOUT = 300.0   # s: --packet-timeout, longer than the page is looked at while PX4 is held

_LAST = "(() => { const d = window.__tsv && window.__tsv.data; return d ? d.runs[d.runs.length - 1] : null; })()"


class GcsWatch:
    """PX4's ground-station link (UDP 18570 + instance), as QGroundControl listens to it: PX4 sends its
    telemetry to whoever last sent it a packet, and a ground station's HEARTBEAT every half second makes
    that this watch (from before PX4 starts: until then the heartbeats go nowhere).  It keeps PX4's VTOL
    state (EXTENDED_SYS_STATE, about once a simulated second) and PX4's clock (ATTITUDE's time_boot_ms:
    in lockstep the bridge's simulated time).

    It holds PX4 itself (SIGSTOP, from its reader thread) at the first EXTENDED_SYS_STATE that
    :meth:`hold_at` names: the flight may run many simulated seconds in the time a browser starts, so the
    hold is the event's, not the test's main thread's."""

    def __init__(self, instance: int) -> None:
        from pymavlink import mavutil

        self.mav = mavutil.mavlink
        self.instance = instance
        self.system = instance + 1                      # PX4's MAV_SYS_ID
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{GCS_PORT + instance}", source_system=250)
        self.vtol = 0
        self.t = 0.0                                    # s: PX4's clock
        self.seen: list[int] = []                       # the VTOL states, as they changed
        self.held_pids: list[int] = []                  # PX4's processes while held
        self.held_t = -1.0                              # PX4's clock when it was held
        self._hold_when: Callable[[int], bool] | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-watch", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = -1.0
        while not self._stop.is_set():
            try:
                if time.monotonic() - last >= 0.5:
                    last = time.monotonic()
                    self.conn.mav.heartbeat_send(self.mav.MAV_TYPE_GCS, self.mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                m = self.conn.recv_match(type=["EXTENDED_SYS_STATE", "ATTITUDE"], blocking=True, timeout=0.1)
            except (OSError, ValueError):   # (PX4 not listening yet, or gone: ICMP port unreachable)
                time.sleep(0.1)
                continue
            if m is None or m.get_srcSystem() != self.system:
                continue
            with self._cond:
                if m.get_type() == "ATTITUDE":
                    self.t = max(self.t, m.time_boot_ms * 1e-3)
                else:
                    self.vtol = m.vtol_state
                    if not self.seen or self.seen[-1] != self.vtol:
                        self.seen.append(self.vtol)
                    if self._hold_when is not None and self._hold_when(self.vtol) and not self.held_pids:
                        self._hold_when = None
                        self.held_pids = px4_pids(self.instance)
                        for pid in self.held_pids:
                            os.kill(pid, signal.SIGSTOP)
                        self.held_t = self.t
                self._cond.notify_all()

    def hold_at(self, state: Callable[[int], bool]) -> None:
        """Hold PX4 at the next EXTENDED_SYS_STATE whose VTOL state satisfies ``state``."""
        with self._cond:
            self._hold_when = state

    def wait_held(self, timeout: float, running: Callable[[], bool], what: str) -> None:
        """Until PX4 is held, while ``running()``."""
        end = time.monotonic() + timeout
        with self._cond:
            while not self.held_pids:
                if not running() or time.monotonic() > end:
                    why = "the flight ended" if not running() else f"within {timeout:g} s"
                    raise AssertionError(f"PX4 did not say {what} ({why}; its VTOL states {self.seen}, its clock "
                                         f"{self.t:.1f} s)")
                self._cond.wait(0.5)

    def release(self) -> None:
        """PX4 flies on (SIGCONT)."""
        with self._cond:
            pids, self.held_pids = self.held_pids, []
        for pid in pids:
            os.kill(pid, signal.SIGCONT)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self.release()
        self.conn.close()


def _printed(q: queue.Queue, seen: list[str]) -> str:
    """Everything the command printed so far (the lines not yet read taken from ``q``)."""
    while True:
        try:
            line = q.get(timeout=1.0)
        except queue.Empty:
            break
        if line is None:
            break
        seen.append(line)
    return "".join(seen)


def _t_page(page) -> float:  # type: ignore[no-untyped-def]
    return page.evaluate("() => window.__tsv && window.__tsv.data ? window.__tsv.data.t1 : -1")


def _clock(page) -> float:  # type: ignore[no-untyped-def]
    """The page's playback time (what its 3D view and HUD show)."""
    return page.evaluate("() => { const c = window.__tsv && window.__tsv.clock ? window.__tsv.clock() : null; "
                         "return c ? c.t : -1; }")


def _phases(page) -> list[list]:  # type: ignore[no-untyped-def]
    """The phases of the page's flight, in order: [t_start, t_end, code, name]."""
    return page.evaluate(f"() => {{ const r = {_LAST}; return r ? r.phases : []; }}")


def _last_values(page, names: list[str]) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """The page's newest sample of these columns (SI units, as recorded)."""
    return page.evaluate(f"names => {{ const r = {_LAST}; const out = {{}}; "
                         "for (const n of names) out[n] = r.cols[n] ? r.cols[n][r.cols[n].length - 1] : null; "
                         "return out; }", names)


def _charts_drawn(page) -> bool:  # type: ignore[no-untyped-def]
    return all(max(colour_pixels(chart_image(page, i), col, 45) for col in c) > 30
               for i, c in enumerate(chart_colours(page)))


def test_live_shows_the_flight_while_px4_flies_it(fmu_path: Path, tmp_path: Path, artifacts_dir: Path) -> None:
    _need_browser()
    out = tmp_path / "live.csv"
    port = free_port()
    inst = px4_instance(11)
    env = dict(os.environ, PYTHONUNBUFFERED="1")   # (the progress lines into the pipe as they are printed)
    gcs = GcsWatch(inst)
    gcs.hold_at(lambda v: v == gcs.mav.MAV_VTOL_STATE_FW)
    proc = subprocess.Popen([sys.executable, "-m", "tailsitter_fmu", "sitl", "px4", "--mission", "circuit",
                             "--out", str(out), "--fmu", str(fmu_path), "--live", "--port", str(port),
                             "--speedup", str(SPEEDUP), "--packet-timeout", str(HOLD_TIMEOUT),
                             "-I", str(inst)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: list[str] = []
    flying = lambda: not out.exists() and proc.poll() is None  # noqa: E731   (the CSV is written at the end)
    q = _reader(proc)
    try:
        _wait_line(q, "live view: http://", 120.0, seen)
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            # on the wing, in the circuit: PX4 held (by the watch, at its first EXTENDED_SYS_STATE on the wing)
            # while the page is looked at.  The page must first have every row the bridge recorded up to PX4's
            # clock, and those rows the cruise phase, which the command takes from its own link to PX4 (it may
            # lag behind this one's), and the page's view must have followed them (a tab follows the live flight
            # from the rows after it connected): if not yet, PX4 flies on to its next EXTENDED_SYS_STATE (a
            # simulated second) and is held again.
            gcs.wait_held(600.0, flying, "it flew on the wing")
            for step in range(20):
                assert flying(), "the flight ended before it was held"
                t_px4 = gcs.held_t
                wait_for(lambda: _t_page(page) >= t_px4 - 0.1, timeout=HOLD_TIMEOUT / 3,
                         what=f"the page's flight up to PX4's clock, t = {t_px4:.2f} s")
                last = _phases(page)[-1]
                if last[3] == "cruise" and _clock(page) >= last[0]:
                    held_t = _t_page(page)
                    v = _last_values(page, ["pos_d", "airspeed", "ground_force"])
                    # mid-flight, on the wing: off the ground, well above it, at least at the transition's airspeed
                    assert v["ground_force"] == 0.0 and -v["pos_d"] > 10.0 and v["airspeed"] > 10.0, v
                    wait_for(lambda: _charts_drawn(page), timeout=HOLD_TIMEOUT / 3, what="the live charts drawn")
                    page.screenshot(path=str(artifacts_dir / "sitl_px4_live.png"))
                    assert flying(), "the flight is still going on"
                    print(f"held on the wing at PX4's t = {t_px4:.2f} s (page: {held_t:.2f} s, its cruise from "
                          f"{last[0]:.2f} s) after {step} more simulated seconds; {v}")
                    gcs.release()
                    break
                assert gcs.vtol == gcs.mav.MAV_VTOL_STATE_FW, f"PX4 left the wing before the page showed it: {gcs.seen}"
                gcs.hold_at(lambda v: True)
                gcs.release()
                gcs.wait_held(120.0, flying, "anything more")
            else:
                raise AssertionError(f"the page never showed the cruise in 20 simulated seconds of it: {_phases(page)}")
            wait_for(lambda: _t_page(page) > held_t + 5.0, timeout=300.0, what="the flight growing in the page")
            _wait_line(q, f"wrote {out}", 600.0, seen)
            _wait_line(q, "still serving", 60.0, seen)
            from tailsitter_fmu.simulation import read_result

            t_end = read_result(out)["time"][-1]
            wait_for(lambda: _t_page(page) == pytest.approx(t_end, abs=0.05), timeout=120.0, what="the whole flight")
            names = [p[3] for p in _phases(page)]
            assert names[0] == "ground" and "cruise" in names and "landing" in names and names[-1] == "ground", names
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0, "".join(seen)
    except AssertionError as e:
        raise AssertionError(f"{e}\n--- the command printed:\n{_printed(q, seen)}") from None
    finally:
        gcs.close()   # (PX4 released, if held)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "landed upright" in "".join(seen), "".join(seen)
    assert_nothing_left(inst)
