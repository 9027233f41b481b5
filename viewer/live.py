"""Live mode: show a flight while it is being simulated.

The scenario runner (``tailsitter_fmu.flight.scenarios.run(..., on_rows=feed.on_rows)``) hands over
the rows recorded since its last call, about every 0.1 s of simulated time; the feed appends them
to the live run and every browser tab extends its timeline, plots and vehicle (a tab that follows
the live flight shows the newest sample).  ``realtime=True`` paces the simulation to the wall clock
(the callback waits), otherwise it runs at the rate it is computed.

    feed = LiveViewer(host, port, geom, params, name="transition.csv", realtime=True)
    feed.wait_for_browser()
    result = run(scenario, ..., on_rows=feed.on_rows)
    feed.finish()           # the viewer keeps serving the complete flight
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import viser

from .loading import Envelope, LoadError, trajectory_from_array
from .runs import RunSet
from .vehicle import VehicleGeometry

PUSH_PERIOD = 0.1  # s of wall time between two updates of the tabs


def port_note(asked: int, got: int) -> str:
    """" (port 8080 is in use)" when viser moved to another port, else ""."""
    return "" if asked == got else f" (port {asked} is in use)"


class LiveViewer:
    """A viser server whose last run grows with the rows of a flight being simulated."""

    def __init__(self, host: str, port: int, geom: VehicleGeometry, params: Mapping[str, float],
                 name: str = "live flight", envelope: Envelope | None = None, realtime: bool = True,
                 others: list | None = None, verbose: bool = True) -> None:
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.asked_port = port
        self.geom = geom
        self.params = dict(params)
        self.name = name
        self.envelope = envelope
        self.realtime = realtime
        self.others = list(others or [])
        self.verbose = verbose
        self.app = None  # the ViewerApp, created with the first rows
        self.done = False
        self.rows: list[np.ndarray] = []
        self.n = 0
        self._pushed = 0
        self._wall0: float | None = None
        self._t0 = 0.0
        self._lock = threading.Lock()
        self._waiting = self.server.gui.add_markdown("**Waiting for the simulation to start...**")
        self._stop = threading.Event()
        # rows are pushed to the tabs from here, every PUSH_PERIOD, whatever the pace of the flight
        self._flusher = threading.Thread(target=self._flush_loop, name="viewer-live-flush", daemon=True)
        self._flusher.start()

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    @property
    def port_note(self) -> str:
        """What to tell the user when the asked port was taken (viser then serves on the next free one)."""
        return port_note(self.asked_port, self.server.get_port())

    def wait_for_browser(self, timeout: float | None = None) -> bool:
        """Block until a browser tab is connected (True), or until ``timeout`` s passed (False)."""
        t0 = time.perf_counter()
        while not self.server.get_clients():
            if timeout is not None and time.perf_counter() - t0 > timeout:
                return False
            time.sleep(0.05)
        return True

    # --- the scenario runner's callback ---------------------------------------------------------
    def on_rows(self, rows: np.ndarray) -> None:
        """Rows recorded since the last call (a structured array slice of the result)."""
        if rows.size == 0:
            return
        with self._lock:
            self.rows.append(np.array(rows, copy=True))
            self.n += int(rows.size)
            now = time.perf_counter()
            if self._wall0 is None:
                self._wall0 = now
                self._t0 = float(rows["time"][0])
            if self.app is None:
                self._push()
        if self.realtime:
            ahead = (float(rows["time"][-1]) - self._t0) - (time.perf_counter() - (self._wall0 or 0.0))
            if ahead > 0:
                time.sleep(ahead)

    def _flush_loop(self) -> None:
        while not self._stop.wait(PUSH_PERIOD):
            with self._lock:
                if self.app is not None and self._pushed < self.n and not self.done:
                    try:
                        self._push()
                    except Exception as e:  # keep flushing; the flight goes on
                        print(f"viewer: live update failed: {e}")

    def _trajectory(self):  # type: ignore[no-untyped-def]
        arr = np.concatenate(self.rows) if len(self.rows) > 1 else self.rows[0]
        self.rows = [arr]
        return trajectory_from_array(arr, self.name)

    def _push(self) -> None:
        try:
            traj = self._trajectory()
        except LoadError as e:  # e.g. the state became non-finite: show what came before, say why
            print(f"viewer: live rows not shown: {e}")
            return
        ground_d = float(self.params.get("ground_d", 0.0))
        if self.app is None:
            from .app import ViewerApp

            self._waiting.remove()
            self.app = ViewerApp(self.server, self.others + [traj], self.geom, self.envelope,
                                 source=Path(self.name), params=self.params, live=self)
        else:
            runs = RunSet([r.traj for r in self.app.runs.runs[:-1]] + [traj], ground_d)
            self.app.live_rows(runs, self._pushed, traj.n)
        self._pushed = traj.n

    def finish(self) -> None:
        """The flight is over: push the last rows; tabs keep the complete flight for replay."""
        with self._lock:
            if self.rows and (self.app is None or self._pushed < self.n):
                self._push()
            self.done = True
        if self.app is not None:
            for s in self.app.all_sessions():
                s.live_done()

    def close(self) -> None:
        self._stop.set()
        if self.app is not None:
            self.app.close()
        self.server.stop()
