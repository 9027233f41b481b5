"""ArduPilot's side of a SITL flight (flight.py's :class:`~.flight.Autopilot`): the JSON bridge over UDP
(bridge.py), ArduPlane's process (ardupilot.py), MAVLink on its SERIAL0 over TCP, the mission uploaded
with its home as item 0, AUTO and arming, its DataFlash log (.bin); without a mission, the flight phase
read on SERIAL1 while a ground station of the user's keeps SERIAL0."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

from . import mission as missions
from .ardupilot import ArduPilot, find_binary, ports
from .bridge import Bridge
from .environment import wind_table
from .config import Config, SitlError, data_file, keep_newest
from .instances import TCP, UDP, port_free
from .mavlink import ARDUPILOT, Link, LinkError, mavlink
from .mixer import Mixer, load_mixer
from .session import Session

DEFAULT_PARM = "mavion.parm"
MONITOR_PORT_OFFSET = 2   # SERIAL1 of SITL (tcp 5762 + 10 N): MAVLink, free while a ground station has SERIAL0
LOG_SETTLED = 1.0         # s of wall time over which the log file must grow by less than LOG_TRICKLE ...
LOG_TRICKLE = 32_000      # ... bytes to be written out: the buffer drains at MB/s (3.7 MB/s measured), while
                          # ArduPilot, disarmed on the ground and left without physics, goes on adding a few
                          # hundred bytes a second (0.5 kB/s measured) for as long as it runs
LOG_DRAIN_LIMIT = 60.0    # s of wall time at most for that


class Ardupilot:
    name = "ArduPilot"
    log_suffix = ".bin"
    frame_rate = 1200.0       # SIM_RATE_HZ
    waits_for = "servo packet"

    def __init__(self) -> None:
        self.binary: Path | None = None
        self.process: ArduPilot | None = None

    def prepare(self, cfg: Config) -> None:
        self.binary = None if cfg.attach else find_binary(cfg.ardupilot)
        if not 0 <= cfg.instance <= 100:
            raise SitlError(f"instance {cfg.instance} must be within 0 to 100 (ports 5760 + 10 N, 9002 + 10 N)")
        tcp, udp = ports(cfg.instance)
        if not port_free(udp, UDP):
            raise SitlError(f"UDP port {udp} (the JSON physics port of instance {cfg.instance}) is in use: another "
                            f"bridge or simulator runs; pick another instance (-I)")
        if not cfg.attach and not port_free(tcp, TCP):
            raise SitlError(f"TCP port {tcp} (ArduPilot's MAVLink port of instance {cfg.instance}) is in use: another "
                            f"ArduPilot runs; pick another instance (-I)")

    def mixer(self, cfg: Config) -> Mixer:
        return load_mixer(cfg.mixer)

    def mission(self, cfg: Config) -> tuple[list, list[int]]:
        items = missions.load(cfg.mission) if cfg.mission is not None else []
        return items, [it.command for it in items]

    def open_bridge(self, cfg: Config, u, mixer: Mixer, start: dict[str, float], record_every: int) -> Bridge:  # type: ignore[no-untyped-def]
        return Bridge(u, cfg.loop_library, mixer, start, wind_table(cfg.environment), port=ports(cfg.instance)[1],
                      record_every=record_every, spin_us=cfg.spin_us)

    def idle_reason(self, bridge: object, timeout: float) -> str | None:
        return None

    def start(self, cfg: Config, work: Path) -> None:
        assert self.binary is not None
        parms = cfg.defaults or (data_file(DEFAULT_PARM),)
        self.process = ArduPilot(self.binary, work, tuple(Path(p).resolve() for p in parms), cfg.instance, cfg.speedup,
                                 cfg.home)
        self.process.start()
        tcp, udp = ports(cfg.instance)
        cfg.say(f"ArduPlane SITL {self.binary} started (instance {cfg.instance}: MAVLink tcp:127.0.0.1:{tcp}, "
                f"JSON physics udp:{udp})")

    def _alive(self) -> Callable[[], bool]:
        return self.process.alive if self.process is not None else (lambda: True)

    def connect(self, cfg: Config, session: Session) -> Link:
        return Link(ports(cfg.instance)[0], lambda: session.t, self._alive(), connect_timeout=cfg.startup_timeout,
                    guard=session.guard, dialect=ARDUPILOT)

    def fly(self, link: Link, session: Session, items: list, cfg: Config) -> None:
        link.wait(lambda s: s.heartbeats > 0, "ArduPilot's first heartbeat", 30.0)
        # the phase of every recorded row comes from these (docs/sitl.md): 10 Hz instead of ArduPilot's 1-2 Hz
        for msg in (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
                    mavlink.MAVLINK_MSG_ID_HEARTBEAT):
            link.message_interval(msg, 10.0)
        link.wait(lambda s: s.prearm_ok and s.gps_fix >= 3, "ArduPilot's pre-arm checks (EKF, GPS)", cfg.ready_timeout)
        link.upload_mission(items)
        cfg.say(f"t = {session.t:6.1f} s: mission of {len(items) - 1} items uploaded; AUTO, arming")
        link.set_mode("AUTO")
        link.arm()

    def serve(self, cfg: Config, session: Session) -> tuple[Link | None, Callable[[], None]]:
        tcp = ports(cfg.instance)[0]
        cfg.say("serving: connect your ground station to tcp:127.0.0.1:%d (ArduPilot waits for it); Ctrl-C ends"
                % tcp if not cfg.attach else f"serving ArduPilot's JSON packets on udp:{ports(cfg.instance)[1]}; "
                "Ctrl-C ends")
        monitor = _Monitor(tcp + MONITOR_PORT_OFFSET, session, self._alive())
        monitor.start()
        return _MonitorLink(monitor), monitor.stop  # type: ignore[return-value]

    def finish_log(self, work: Path) -> None:
        """After the flight, until ArduPilot has written its log out: its file writer drains its buffer
        (LOG_FILE_BUFSIZE) in real time while the simulation may have run several times faster; done when
        the newest logs/*.BIN has grown by less than LOG_TRICKLE bytes over the last LOG_SETTLED s (at most
        LOG_DRAIN_LIMIT s). (Waiting for a size that never changes again would wait for the limit: the
        disarmed ArduPilot never stops adding its trickle.)"""
        alive = self.process.alive if self.process is not None else (lambda: False)
        logs = work / "logs"
        start = time.monotonic()
        seen: list[tuple[float, int]] = []
        while time.monotonic() - start < LOG_DRAIN_LIMIT and alive():
            files = sorted(logs.glob("*.BIN")) if logs.is_dir() else []
            now = time.monotonic()
            seen.append((now, files[-1].stat().st_size if files else 0))
            back = [sz for t, sz in seen if t <= now - LOG_SETTLED]
            if back and files and seen[-1][1] - back[-1] < LOG_TRICKLE:
                return
            time.sleep(0.1)

    def keep_log(self, work: Path, dest: Path) -> Path | None:
        """ArduPilot's newest DataFlash log of the run (logs/*.BIN) copied to ``dest`` atomically."""
        logs = sorted((work / "logs").glob("*.BIN")) if (work / "logs").is_dir() else []
        return keep_newest(logs, dest)


class _Monitor:
    """Without a mission: the flight phase from ArduPilot's SERIAL1, connected in the background (it
    listens only once a ground station has connected to SERIAL0); the phase stays "ground" without it."""

    def __init__(self, port: int, session: Session, alive: Callable[[], bool]) -> None:
        self.port, self.session, self.alive = port, session, alive
        self.link: Link | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="sitl-monitor", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop and self.link is None:
            try:
                link = Link(self.port, lambda: self.session.t, lambda: self.alive() and not self._stop,
                            connect_timeout=1.0)
            except LinkError:
                continue
            self.link = link
            self.session.set_state(link.state)
            try:
                link.wait(lambda s: s.heartbeats > 0, "a heartbeat", 60.0)
                for msg in (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, mavlink.MAVLINK_MSG_ID_HEARTBEAT):
                    link.message_interval(msg, 10.0)
            except LinkError:
                pass

    def stop(self) -> None:
        self._stop = True
        self._thread.join(timeout=3.0)


class _MonitorLink:
    """The monitor's link once it has one (flight.run closes it and reads its texts)."""

    def __init__(self, monitor: _Monitor) -> None:
        self._m = monitor

    @property
    def state(self):  # type: ignore[no-untyped-def]
        from .mavlink import VehicleState

        return self._m.link.state if self._m.link is not None else VehicleState()

    def close(self) -> None:
        if self._m.link is not None:
            self._m.link.close()
