"""An autopilot over MAVLink (pymavlink): connect, read its state, upload a mission, arm, change mode.

A :class:`Link` keeps one connection to the autopilot (ArduPilot: TCP to its SERIAL0; PX4: UDP, where its
onboard link sends) and a reader thread that folds every message into :class:`VehicleState` (flight mode,
armed, VTOL and landed state, mission item, status texts).  What differs between the autopilots is a
:class:`Dialect`: the system id to talk to, the flight modes and how to ask for one, whether it needs
a ground station's heartbeat.  Every wait is bounded twice: in simulated seconds (``clock``, the
bridge's FMU time: the autopilot's time) and in wall seconds, and says what it waited for when it gives up.
"""

from __future__ import annotations

import contextlib
import io
import math
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from pymavlink import mavutil

mavlink = mavutil.mavlink

# ArduPlane's custom modes (ArduPlane/mode.h)
PLANE_MODES: dict[int, str] = {
    0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB", 7: "CRUISE",
    8: "AUTOTUNE", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF", 14: "AVOID_ADSB", 15: "GUIDED",
    17: "QSTABILIZE", 18: "QHOVER", 19: "QLOITER", 20: "QLAND", 21: "QRTL", 22: "QAUTOTUNE", 23: "QACRO",
    24: "THERMAL", 25: "LOITERALTQLAND",
}
MODE_NUMBERS = {v: k for k, v in PLANE_MODES.items()}
UDP_BUFFER = 8 * 2 ** 20   # bytes: the receive buffer asked for a UDP link (the kernel may grant less)


@dataclass(frozen=True)
class Dialect:
    """How one autopilot speaks: its name (for messages), system id, flight modes (custom_mode -> name),
    the DO_SET_MODE parameters of a mode name, and whether it needs a ground station's HEARTBEAT (PX4
    sends its status texts only to a link that has one; it counts a link lost after a few seconds)."""

    name: str = "ArduPilot"
    system: int = 1
    component: int = 1
    modes: dict[int, str] = field(default_factory=lambda: dict(PLANE_MODES))
    gcs_heartbeat: bool = False

    def mode_number(self, name: str) -> int:
        for k, v in self.modes.items():
            if v == name:
                return k
        raise LinkError(f"{self.name} has no flight mode {name!r}")

    def set_mode_params(self, name: str) -> tuple[float, ...]:
        """DO_SET_MODE's parameters: ArduPilot (custom-mode flag, mode number); PX4 (custom-mode flag, main
        mode, sub mode) from its custom_mode (main << 16 | sub << 24)."""
        n = self.mode_number(name)
        if self.name == "PX4":
            return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (n >> 16) & 0xFF, (n >> 24) & 0xFF)
        return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, n)


ARDUPILOT = Dialect()


class LinkError(RuntimeError):
    """MAVLink with ArduPilot failed or timed out; the message says what was waited for."""


@dataclass
class VehicleState:
    heartbeats: int = 0
    mode: int = -1
    armed: bool = False
    vtol_state: int = 0        # MAV_VTOL_STATE
    landed_state: int = 0      # MAV_LANDED_STATE
    mission_seq: int = -1
    mission_reached: int = -1
    gps_fix: int = 0
    prearm_ok: bool = False
    home: bool = False         # HOME_POSITION received
    clock: float = math.nan    # s: the autopilot's clock in its latest SYSTEM_TIME (PX4 in lockstep: simulated time)
    texts: list[tuple[float, str]] = field(default_factory=list)   # (simulated time, STATUSTEXT)
    modes: dict[int, str] = field(default_factory=lambda: dict(PLANE_MODES), repr=False)

    @property
    def mode_name(self) -> str:
        return self.modes.get(self.mode, str(self.mode))


class Link:
    """One MAVLink connection to an autopilot with a reader thread: TCP to ``host:port`` (ArduPilot), or,
    with ``udp``, listening on UDP ``host:port`` for what the autopilot sends there (PX4's onboard link)."""

    def __init__(self, port: int, clock: Callable[[], float], alive: Callable[[], bool],
                 connect_timeout: float = 30.0, host: str = "127.0.0.1",
                 guard: Callable[[], None] | None = None, dialect: Dialect = ARDUPILOT, udp: bool = False,
                 peer: int | None = None) -> None:
        self.clock = clock          # simulated time, s
        self.alive = alive          # is the autopilot still running?
        self.guard = guard          # raises to end any wait (the bridge stopped, no packets)
        self.dialect = dialect
        self.who = dialect.name
        self.state = VehicleState(modes=dict(dialect.modes))
        self._cond = threading.Condition()
        self._acks: dict[int, int] = {}
        self._mission: list = []
        self._stop = threading.Event()
        self._last_heartbeat = -math.inf
        self._sending = threading.Lock()   # pymavlink's encoder is not thread-safe (sequence numbers, buffer)
        self.conn = self._bind(host, port, peer) if udp else self._connect(host, port, connect_timeout)
        self.closed_by_peer = False
        self.conn.handle_eof = self.conn.handle_disconnect = self._peer_closed   # (pymavlink prints, reconnects)
        self._thread = threading.Thread(target=self._read, name="mavlink-reader", daemon=True)
        self._thread.start()

    def _bind(self, host: str, port: int, peer: int | None):  # type: ignore[no-untyped-def]
        """Listen on udp ``port``; ``peer``: the autopilot's own port, where what is sent goes before the
        autopilot has said anything (PX4's link then answers to this port, whatever its start script's
        remote port: 14549 for every instance above 9)."""
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                conn = mavutil.mavlink_connection(f"udpin:{host}:{port}", source_system=255)
        except OSError as e:
            raise LinkError(f"cannot listen for {self.who}'s MAVLink on udp:{host}:{port}: {e.strerror or e}") from None
        try:   # PX4's onboard link streams fast at many times real time: room for a burst the reader has not read
            conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_BUFFER)
        except (OSError, AttributeError):
            pass
        if peer is not None:   # (pymavlink's udpin sends to the addresses it has heard from)
            conn.clients.add((host, peer))
            conn.clients_last_alive[(host, peer)] = time.time()
        return conn

    def _connect(self, host: str, port: int, timeout: float):  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout
        while True:
            if not self.alive():
                raise LinkError(f"{self.who} stopped before it listened on tcp:{host}:{port}")
            if self.guard is not None:
                self.guard()
            with contextlib.redirect_stdout(io.StringIO()):   # pymavlink prints every refused attempt
                try:
                    return mavutil.mavlink_connection(f"tcp:{host}:{port}", source_system=255, retries=0)
                except OSError as e:
                    last = e
            if time.monotonic() > deadline:
                raise LinkError(f"no MAVLink connection to {self.who} on tcp:{host}:{port} within {timeout:g} s "
                                f"({last.strerror or last})")
            time.sleep(0.05)

    # --- reading -----------------------------------------------------------------------------------
    def _peer_closed(self) -> None:
        self.closed_by_peer = True
        raise ConnectionError(f"{self.who} closed the MAVLink connection")

    def _heartbeat(self) -> None:
        """A ground station's HEARTBEAT every simulated half second (dialect.gcs_heartbeat)."""
        t = self.clock()
        if t - self._last_heartbeat >= 0.5 or t < self._last_heartbeat:
            self._last_heartbeat = t
            try:
                with self._sending:
                    self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            except (OSError, AttributeError):   # (no peer address yet on UDP)
                pass

    def _read(self) -> None:
        while not self._stop.is_set():
            if self.dialect.gcs_heartbeat:
                self._heartbeat()
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.1)
            except (OSError, ValueError):
                if self._stop.is_set() or self.closed_by_peer:
                    with self._cond:
                        self._cond.notify_all()
                    return
                time.sleep(0.05)
                continue
            if m is None:
                continue
            self._fold(m)

    def _fold(self, m) -> None:
        if m.get_srcSystem() != self.dialect.system:   # (another autopilot's, or a ground station's, on a UDP port)
            return
        kind = m.get_type()
        s = self.state
        with self._cond:
            if kind == "HEARTBEAT" and m.get_srcComponent() == self.dialect.component and m.type != mavlink.MAV_TYPE_GCS:
                s.heartbeats += 1
                s.mode = m.custom_mode
                s.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "EXTENDED_SYS_STATE":
                s.vtol_state, s.landed_state = m.vtol_state, m.landed_state
            elif kind == "STATUSTEXT":
                s.texts.append((self.clock(), m.text.strip()))   # (PX4's end in a tab)
            elif kind == "SYSTEM_TIME":
                s.clock = m.time_boot_ms * 1e-3
            elif kind == "HOME_POSITION":
                s.home = True
            elif kind == "COMMAND_ACK":
                self._acks[m.command] = m.result
            elif kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"):
                self._mission.append(m)
            elif kind == "MISSION_CURRENT":
                s.mission_seq = m.seq
            elif kind == "MISSION_ITEM_REACHED":
                s.mission_reached = m.seq
            elif kind == "GPS_RAW_INT":
                s.gps_fix = m.fix_type
            elif kind == "SYS_STATUS":
                bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
                # (ArduPilot marks the check present; PX4 sets only its health bit)
                known = (m.onboard_control_sensors_present | m.onboard_control_sensors_health) & bit
                s.prearm_ok = bool(m.onboard_control_sensors_health & bit) if known else s.prearm_ok
            else:
                return
            self._cond.notify_all()

    def wait(self, predicate: Callable[[VehicleState], bool], what: str, sim_timeout: float,
             wall_timeout: float | None = None, quiet: bool = False) -> bool:
        """Until ``predicate(state)`` (True); LinkError naming ``what`` after ``sim_timeout`` simulated
        seconds or ``wall_timeout`` wall seconds (default: as many as simulated, plus 30) -- False instead
        with ``quiet`` -- and LinkError if ArduPilot stops (or the guard raises)."""
        t_end = self.clock() + sim_timeout
        wall = sim_timeout + 30.0 if wall_timeout is None else wall_timeout
        wall_end = time.monotonic() + wall
        with self._cond:
            while not predicate(self.state):
                if not self.alive() or self.closed_by_peer:
                    raise LinkError(f"{self.who} stopped while waiting for {what}")
                if self.guard is not None:
                    self.guard()
                if self.clock() > t_end:
                    if quiet:
                        return False
                    raise LinkError(f"timed out after {sim_timeout:g} s (simulated) waiting for {what}"
                                    + self._last_texts())
                if time.monotonic() > wall_end:
                    if quiet:
                        return False
                    raise LinkError(f"timed out after {wall:g} s (wall clock) waiting for {what}" + self._last_texts())
                self._cond.wait(0.05)
        return True

    def _last_texts(self, n: int = 4) -> str:
        texts = [t for _, t in self.state.texts[-n:]]
        return (f"; {self.who} said: " + " | ".join(texts)) if texts else ""

    # --- commands ------------------------------------------------------------------------------------
    def command(self, cmd: int, params: Sequence[float] = (), what: str = "", sim_timeout: float = 10.0) -> None:
        """COMMAND_LONG, and its COMMAND_ACK must be MAV_RESULT_ACCEPTED."""
        p = list(params) + [0.0] * (7 - len(params))
        with self._cond:
            self._acks.pop(cmd, None)
        with self._sending:
            self.conn.mav.command_long_send(self.dialect.system, self.dialect.component, cmd, 0, *p)
        name = what or mavlink.enums["MAV_CMD"][cmd].name
        self.wait(lambda s: cmd in self._acks, f"the answer to {name}", sim_timeout)
        result = self._acks[cmd]
        if result != mavlink.MAV_RESULT_ACCEPTED:
            res = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] else str(result)
            raise LinkError(f"{self.who} refused {name}: {res}" + self._last_texts())

    def send_command(self, cmd: int, params: Sequence[float] = ()) -> None:
        """COMMAND_LONG without waiting for its answer."""
        p = list(params) + [0.0] * (7 - len(params))
        with self._sending:
            self.conn.mav.command_long_send(self.dialect.system, self.dialect.component, cmd, 0, *p)

    def message_interval(self, msg_id: int, hz: float) -> None:
        self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / hz), f"a {hz:g} Hz stream of message {msg_id}")

    def set_mode(self, name: str, sim_timeout: float = 10.0) -> None:
        number = self.dialect.mode_number(name)
        self.command(mavlink.MAV_CMD_DO_SET_MODE, self.dialect.set_mode_params(name), f"mode {name}", sim_timeout)
        self.wait(lambda s: s.mode == number, f"mode {name}", sim_timeout)

    def arm(self, sim_timeout: float = 10.0) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), "arming", sim_timeout)
        self.wait(lambda s: s.armed, "the vehicle to arm", sim_timeout)

    def set_param(self, name: str, value: float) -> None:
        with self._sending:
            self.conn.mav.param_set_send(self.dialect.system, self.dialect.component, name.encode(), float(value),
                                         mavlink.MAV_PARAM_TYPE_REAL32)

    def upload_mission(self, items: Sequence, sim_timeout: float = 60.0) -> None:
        """Upload MISSION_ITEM_INT messages (pymavlink's mavwp items) by the mission protocol.  A message lost
        either way (a UDP link) is no failure: when nothing comes for a simulated second, the last thing sent
        (the count, or the last item) is sent again, which makes the autopilot ask again or acknowledge again."""
        with self._cond:
            self._mission.clear()
        sysid, comp = self.dialect.system, self.dialect.component

        def send_count() -> None:
            with self._sending:
                self.conn.mav.mission_count_send(sysid, comp, len(items), mavlink.MAV_MISSION_TYPE_MISSION)

        def send_item(i: int) -> None:
            it = items[i]
            with self._sending:
                self.conn.mav.mission_item_int_send(sysid, comp, i, it.frame, it.command, 0 if i else 1, it.autocontinue,
                                                    it.param1, it.param2, it.param3, it.param4, int(it.x), int(it.y),
                                                    it.z, mavlink.MAV_MISSION_TYPE_MISSION)

        resend: Callable[[], None] = send_count
        resend()
        sent = 0
        t_end = self.clock() + sim_timeout
        while True:
            while not self.wait(lambda s: bool(self._mission), "", 1.0, quiet=True):
                if self.clock() > t_end:
                    raise LinkError(f"timed out after {sim_timeout:g} s (simulated) in the mission upload: {self.who} "
                                    f"asked for {sent} of {len(items)} items and did not acknowledge them"
                                    + self._last_texts())
                resend()
            with self._cond:
                m = self._mission.pop(0)
            if m.get_type() == "MISSION_ACK":
                if m.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise LinkError(f"{self.who} refused the mission: {mavlink.enums['MAV_MISSION_RESULT'][m.type].name}"
                                    + self._last_texts())
                if sent < len(items):
                    raise LinkError(f"{self.who} ended the mission upload after {sent} of {len(items)} items")
                return
            i = m.seq
            if not 0 <= i < len(items):
                raise LinkError(f"{self.who} asked for mission item {i} of {len(items)}")
            send_item(i)
            resend = lambda i=i: send_item(i)  # noqa: E731
            sent = max(sent, i + 1)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.conn.close()
        except OSError:
            pass
