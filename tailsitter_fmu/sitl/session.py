"""One SITL session, for either autopilot: the bridge answering it in a thread, the rows it records with
the phase of the flight, and the order in which everything starts and stops.

The bridge thread serves chunks of ``CHUNK`` s of simulated time (the C loop runs with the GIL
released); after each chunk it tags the chunk's rows with the flight phase read over MAVLink,
hands them to the live viewer, and checks the flight (a crash ends the session).  The main thread
talks MAVLink (flight.py) with waits bounded in simulated and wall time.  ``close()`` always runs:
the autopilot is stopped while the bridge keeps answering it (ArduPilot ignores SIGTERM while it waits
for a reply, PX4 needs simulated time to shut down), then the bridge stops, then the socket and the
FMU are freed.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..flight.phases import CODES
from .core import RECORDED, BridgeError, Served
from .mavlink import VehicleState, mavlink

CHUNK = 0.1              # s of simulated time per bridge call
WALL_SLICE = 0.25        # s of wall time at most per bridge call (the thread stays responsive)
# beside the FMU's outputs and inputs: the flight phase (flight/phases.py), the autopilot's flight mode number
# (ArduPilot's mode, PX4's custom_mode) and the sequence number of its current mission item (-1: unknown)
RECORD_COLUMNS = ("time", *RECORDED, "phase", "ap_mode", "ap_mission_seq")
LAG_WAIT = 0.5           # s of wall time at most that a chunk waits for late telemetry (Session.keep_up)
CRASH_TILT_DEG = 60.0    # on the ground and the nose more than this far from vertical: a crash
CRASH_SPEED = 4.0        # m/s: touching the ground faster than this: a crash


class SessionError(RuntimeError):
    """The session stopped on a fault (the message says which)."""


def phase_of(state: VehicleState, commands: Sequence[int] = ()) -> int:
    """The flight phase (flight/phases.py codes) of the autopilot's state: disarmed or landed is ground; the
    VTOL state gives transition, cruise (fixed wing), back-transition and hover, and hover while the
    mission's current item (``commands[seq]``) is a VTOL take-off or a VTOL landing is take-off or landing."""
    if not state.armed or state.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
        return CODES["ground"]
    if state.landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF:
        return CODES["takeoff"]
    if state.landed_state == mavlink.MAV_LANDED_STATE_LANDING:
        return CODES["landing"]
    code = {mavlink.MAV_VTOL_STATE_TRANSITION_TO_FW: CODES["transition"],
            mavlink.MAV_VTOL_STATE_TRANSITION_TO_MC: CODES["back-transition"],
            mavlink.MAV_VTOL_STATE_FW: CODES["cruise"]}.get(state.vtol_state, CODES["hover"])
    if code == CODES["hover"] and 0 <= state.mission_seq < len(commands):
        cmd = commands[state.mission_seq]
        if cmd in (mavlink.MAV_CMD_NAV_VTOL_TAKEOFF, mavlink.MAV_CMD_NAV_TAKEOFF):
            return CODES["takeoff"]
        if cmd in (mavlink.MAV_CMD_NAV_VTOL_LAND, mavlink.MAV_CMD_NAV_LAND):
            return CODES["landing"]
    return code


@dataclass
class Crash:
    time: float
    reason: str


def tilt_deg(rows: np.ndarray, ix: dict[str, int]) -> np.ndarray:
    """The angle of the nose (b1) from the vertical, deg (0: standing on the tail): from the down
    component of R e1, R the rotation of the quaternion."""
    w, x, y, z = (rows[:, ix[f"quat_{c}"]] for c in "wxyz")
    up = -2.0 * (x * z - w * y)
    return np.degrees(np.arccos(np.clip(up, -1.0, 1.0)))


def find_crash(rows: np.ndarray, ix: dict[str, int]) -> Crash | None:
    """The first sample where the vehicle touches the ground too fast or lies down (rows: RECORD_COLUMNS)."""
    on = rows[:, ix["ground_force"]] > 0
    if not on.any():
        return None
    tilt = tilt_deg(rows, ix)
    speed = np.sqrt(sum(rows[:, ix[f"vel_{c}"]] ** 2 for c in "ned"))
    bad_tilt = on & (tilt > CRASH_TILT_DEG)
    bad_speed = on & (speed > CRASH_SPEED)
    for mask, what in ((bad_speed, "hit the ground at {v:.1f} m/s"), (bad_tilt, "lies on the ground {a:.0f} deg from "
                                                                               "upright")):
        if mask.any():
            k = int(np.argmax(mask))
            return Crash(float(rows[k, 0]), what.format(v=speed[k], a=tilt[k]))
    return None


class Session:
    """The bridge serving in a thread, recording; ``state`` gives the MAVLink state for the phase.
    ``who``, ``waits_for``: the autopilot and what the bridge waits for from it (for the messages);
    ``idle_reason(timeout)``: the bridge's own account of a timeout, if it has one (PX4's)."""

    def __init__(self, bridge, state: Callable[[], VehicleState | None],  # type: ignore[no-untyped-def]
                 on_rows: Callable[[np.ndarray], None] | None = None, packet_timeout: float = 10.0,
                 first_packet_timeout: float = 60.0, stop_on_crash: bool = True,
                 commands: Sequence[int] = (), who: str = "ArduPilot", waits_for: str = "servo packet",
                 idle_reason: Callable[[float], str | None] | None = None) -> None:
        self.bridge = bridge
        self.who, self.waits_for = who, waits_for
        self._idle_reason = idle_reason
        self.commands = tuple(commands)   # the mission's commands by sequence number (for the phase)
        self._state = state
        self.on_rows = on_rows
        self.feed_until = math.inf               # s: on_rows gets no row after this (the flight's end)
        self._feeding = threading.Lock()
        self.packet_timeout = packet_timeout
        self.first_packet_timeout = first_packet_timeout
        self.stop_on_crash = stop_on_crash
        self.chunks: list[np.ndarray] = []
        self.ix = {n: i for i, n in enumerate(RECORD_COLUMNS)}
        self.error: str | None = None
        self.crash: Crash | None = None
        self.restarts = 0
        self.closed = False                      # the autopilot closed the connection (PX4)
        self.started_wall: float | None = None   # first packet
        self.idle = threading.Event()            # no packet for packet_timeout
        self.max_lag: float | None = None        # s: keep_up's
        self.lag_waits = 0                       # chunks that waited for the telemetry
        self.lag_wall = 0.0                      # s of wall time they waited
        self.late_chunks = 0                     # chunks served with the telemetry still late after LAG_WAIT
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="sitl-bridge", daemon=True)

    # --- the thread ---------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def _serve(self) -> None:
        b = self.bridge
        last_packets, last_change = 0, time.monotonic()
        try:
            while not self._stop.is_set():
                self._wait_for_telemetry()
                wait = self.first_packet_timeout if last_packets == 0 else self.packet_timeout
                rc, rows = b.serve(b.status.t + CHUNK, wait, WALL_SLICE)
                now = time.monotonic()
                if b.status.packets != last_packets:
                    if last_packets == 0:
                        self.started_wall = now
                    last_packets, last_change = b.status.packets, now
                    self.idle.clear()
                elif now - last_change >= wait:   # (the C loop's own timeout restarts with every call)
                    self.idle.set()
                if rc is Served.RESTARTED:
                    self.restarts += 1
                    self.chunks.clear()      # ArduPilot restarted: the flight starts again
                if len(rows):
                    self._keep(rows)
                if rc is Served.CLOSED:      # PX4 closed its connection: nothing more will come
                    self.closed = True
                    self.idle.set()
                    return
                if self.crash is not None and self.stop_on_crash:
                    return
        except BridgeError as e:
            if len(e.rows):
                self._keep(e.rows)
            self.error = str(e)

    def _wait_for_telemetry(self) -> None:
        """Before the next chunk (keep_up): while the autopilot's clock in its telemetry is more than max_lag
        behind the bridge's, serve nothing (the autopilot, in lockstep, waits too), LAG_WAIT s of wall time
        at most (a lost message is not waited for twice: the next one comes a tenth of a second later)."""
        lag, s = self.max_lag, self._state()
        if lag is None or s is None or not math.isfinite(s.clock) or self.bridge.status.t - s.clock <= lag:
            return
        start = time.monotonic()
        self.lag_waits += 1
        while self.max_lag is not None and self.bridge.status.t - s.clock > lag and not self._stop.is_set():
            if time.monotonic() - start > LAG_WAIT:
                self.late_chunks += 1
                break
            time.sleep(0.0005)
        self.lag_wall += time.monotonic() - start

    def _keep(self, rows: np.ndarray) -> None:
        s = self._state()
        tail = np.empty((rows.shape[0], 3))
        tail[:, 0] = phase_of(s, self.commands) if s is not None else CODES["ground"]
        tail[:, 1] = s.mode if s is not None else -1
        tail[:, 2] = s.mission_seq if s is not None else -1
        full = np.hstack([rows, tail])
        self.chunks.append(full)
        if self.crash is None:
            self.crash = find_crash(full, self.ix)
        if self.on_rows is not None:   # (not what is flown after the flight: the CSV ends with it too)
            with self._feeding:
                fed = full[full[:, 0] <= self.feed_until + 1e-9]
                if len(fed):
                    self.on_rows(fed)

    def end_feed(self) -> float:
        """The flight ends now: on_rows gets no row after the present time, which is returned (rows being
        passed on finish first, so that the time read after them covers them)."""
        with self._feeding:
            self.feed_until = self.t
            return self.feed_until

    def set_state(self, state: VehicleState) -> None:
        """From now on the rows' phase comes from ``state`` (a MAVLink link's)."""
        self._state = lambda: state

    def keep_up(self, lag: float | None) -> None:
        """From now on the bridge serves no chunk while the autopilot's telemetry (the clock of its latest
        SYSTEM_TIME, VehicleState.clock) is more than ``lag`` s of simulated time behind its own, so that the
        phase of the rows is the autopilot's state of their time however loaded the machine: PX4 sends its
        telemetry from a thread that lockstep does not wait for, and the reader may fall behind too.  None:
        no more (before the autopilot shuts down: PX4 stops its telemetry first)."""
        self.max_lag = lag

    # --- the main thread's view ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.bridge.status.t

    @property
    def thread_id(self) -> int | None:
        """The native id of the bridge's thread (once started; for pinning it to a core)."""
        return self._thread.native_id

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def check(self) -> None:
        """SessionError if the bridge stopped on an error or the vehicle crashed."""
        if self.error is not None:
            raise SessionError(f"the bridge stopped: {self.error}")
        if self.crash is not None and self.stop_on_crash:
            raise SessionError(f"the vehicle crashed at t = {self.crash.time:.2f} s: it {self.crash.reason}")

    def idle_message(self) -> str:
        """Why the autopilot went silent (the connection closed, no packet for the timeout)."""
        if self.closed:
            return f"{self.who} closed its connection to the bridge"
        wait = self.first_packet_timeout if self.bridge.status.packets == 0 else self.packet_timeout
        told = self._idle_reason(wait) if self._idle_reason is not None else None
        if told:
            return told
        return (f"{self.who} sent no {self.waits_for} for {wait:g} s"
                + (" (none at all since it started)" if self.bridge.status.packets == 0 else ""))

    def guard(self) -> None:
        """SessionError when the flight cannot go on: check(), and the autopilot silent for the packet timeout."""
        self.check()
        if self.idle.is_set():
            raise SessionError(self.idle_message())

    def rows(self) -> np.ndarray:
        return np.concatenate(self.chunks) if self.chunks else np.zeros((0, len(RECORD_COLUMNS)))

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout)
