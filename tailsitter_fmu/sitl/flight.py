"""A SITL flight from start to end: what is checked before anything starts, the order things start
in, the unattended mission (upload, arm, AUTO, until it disarms on the ground), and what is kept.

``run(cfg)`` checks every input first (the ArduPlane binary, the mission, the mixer, the parameters,
the settings, the output path, the ports), then opens the bridge, starts ArduPlane in a scratch
directory, and either flies ``cfg.mission`` unattended or serves until ArduPilot stops or the user
interrupts.  Whatever happens, ArduPilot is stopped, the bridge closed, the scratch directory
removed; the rows flown so far and ArduPilot's log are written (atomically) when there are any.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..files import atomic_write, check_writable
from ..parameters import check as check_parameters
from ..parameters import default_parameters, standing_pos_d
from ..simulation import Unpacked, unpack, write_result
from . import mission as missions
from .ardupilot import ArduPilot, ArduPilotError, Home, find_binary, ports
from .bridge import Bridge, Status
from .environment import Environment, wind_table
from .instances import TCP, UDP, port_free
from .mavlink import Link, LinkError, VehicleState, mavlink
from .mixer import Mixer, load_mixer
from .session import RECORD_COLUMNS, Session, SessionError
from .summary import Summary, summarise

DEFAULT_PARM = "mavion.parm"
FORCED = {"actuator_dynamics": 1.0, "ground_contact": 1.0}   # the bridge's vehicle takes off from the ground


class SitlError(RuntimeError):
    """A SITL run that cannot start or did not finish; the message says why."""


def data_file(name: str) -> Path:
    return Path(__file__).resolve().parent / "data" / name


@dataclass
class Config:
    fmu: Path
    loop_library: Path
    ardupilot: Path | None = None            # the binary (None: find_binary's search)
    attach: bool = False                     # serve an ArduPilot started by the user
    defaults: tuple[Path, ...] = ()          # parameter files for ArduPilot (empty: the MAVion's)
    mixer: Path | None = None
    mission: Path | None = None              # an unattended flight of this waypoint file
    out: Path | None = None                  # the result CSV; ArduPilot's log beside it (.bin)
    environment: Environment = field(default_factory=Environment)
    params: dict[str, float] = field(default_factory=dict)   # FMU parameter overrides
    instance: int = 0
    speedup: float = 100.0
    home: Home = field(default_factory=Home)
    record_rate: float = 100.0               # Hz
    time_limit: float = 900.0                # s of simulated time for the whole mission
    startup_timeout: float = 60.0            # s (wall) for ArduPilot's first packet
    packet_timeout: float = 10.0             # s (wall) without a packet: ArduPilot stopped
    ready_timeout: float = 180.0             # s (simulated) for the pre-arm checks
    on_rows: Callable[[np.ndarray], None] | None = None
    say: Callable[[str], None] = print


@dataclass
class Result:
    rows: np.ndarray                          # RECORD_COLUMNS
    summary: Summary | None
    log: Path | None                          # ArduPilot's .bin, kept beside the CSV
    texts: list[tuple[float, str]]
    wall: float
    error: str | None = None
    bridge: Status | None = None              # the bridge's counters at the end (packets, time per part)


def standing_heading(env: Environment) -> float:
    """Where the belly faces (deg from north) as the vehicle stands on its tail before take-off: north in
    calm air; in a steady wind, 90 deg to the right of where it blows from, so that the span lies along
    the wind, edge-on (docs/sitl.md: broadside, the phi model's flat-plate force would push it over the
    ground)."""
    w = env.wind
    if w.speed <= 0:
        return 0.0
    return ((w.from_deg or 0.0) + 90.0) % 360.0


def start_values(cfg: Config) -> dict[str, float]:
    """The FMU's start values: the defaults, the settings file's and the command's parameters, the ground
    and the actuators on, standing on the tail at the origin (ParameterError naming a bad one)."""
    p = default_parameters()
    p.update(cfg.environment.parameters)
    p.update(cfg.params)
    p.update(FORCED)
    p.update(pitch0=math.pi / 2, roll0=0.0, yaw0=math.radians(standing_heading(cfg.environment)), pos_n0=0.0,
             pos_e0=0.0)
    p["pos_d0"] = standing_pos_d(p) - 0.001   # 1 mm above the ground: it settles on its contact points
    check_parameters(p)
    return p


def check_outputs(out: Path, inputs: list) -> None:
    """The result CSV ``out`` and ArduPilot's log beside it (``out`` with ``.bin``) can be written, and
    neither is the log itself nor one of the run's ``inputs`` (paths or None): a run never writes over
    what it reads."""
    if out.suffix.lower() == ".bin":
        raise SitlError(f"--out {str(out)!r}: ArduPilot's log is written beside the CSV as {out.stem}.bin; name the "
                        "CSV FILE.csv")
    log = out.with_suffix(".bin")
    check_writable(out)
    check_writable(log)
    written = {out.resolve(): out, log.resolve(): log}
    for p in inputs:
        if p is not None and Path(p).resolve() in written:
            w = written[Path(p).resolve()]
            raise SitlError(f"{'--out' if w == out else 'the log beside --out'} {str(w)!r} is one of the run's inputs "
                            f"({str(p)!r}): choose another --out")


def prepare(cfg: Config) -> tuple[Path | None, list, Mixer, dict[str, float]]:
    """Every check that needs nothing started: (binary, mission items, mixer, start values)."""
    binary = None if cfg.attach else find_binary(cfg.ardupilot)
    items = missions.load(cfg.mission) if cfg.mission is not None else []
    mixer = load_mixer(cfg.mixer)
    start = start_values(cfg)
    for d in cfg.defaults:
        if not Path(d).is_file():
            raise SitlError(f"ArduPilot parameter file {str(d)!r} does not exist")
    if cfg.out is not None:
        check_outputs(cfg.out, [cfg.mission, cfg.mixer, cfg.fmu, *cfg.defaults])
    if not 0 <= cfg.instance <= 100:
        raise SitlError(f"instance {cfg.instance} must be within 0 to 100 (ports 5760 + 10 N, 9002 + 10 N)")
    tcp, udp = ports(cfg.instance)
    if not port_free(udp, UDP):
        raise SitlError(f"UDP port {udp} (the JSON physics port of instance {cfg.instance}) is in use: another "
                        f"bridge or simulator runs; pick another instance (-I)")
    if not cfg.attach and not port_free(tcp, TCP):
        raise SitlError(f"TCP port {tcp} (ArduPilot's MAVLink port of instance {cfg.instance}) is in use: another "
                        f"ArduPilot runs; pick another instance (-I)")
    return binary, items, mixer, start


LOG_FLUSH = 3.0   # s (simulated) served after the disarm: ArduPilot writes the rest of its log


def _settle(session: Session, seconds: float) -> None:
    """Keep serving ``seconds`` of simulated time (at most 4 x that in wall time)."""
    t_end, wall_end = session.t + seconds, time.monotonic() + 4 * seconds
    while session.t < t_end and time.monotonic() < wall_end and session.running:
        time.sleep(0.01)


def _arm_and_fly(link: Link, session: Session, items: list, cfg: Config) -> None:
    say = cfg.say
    link.wait(lambda s: s.heartbeats > 0, "ArduPilot's first heartbeat", 30.0)
    # the phase of every recorded row comes from these (docs/sitl.md): 10 Hz instead of ArduPilot's 1-2 Hz
    for msg in (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
                mavlink.MAVLINK_MSG_ID_HEARTBEAT):
        link.message_interval(msg, 10.0)
    link.wait(lambda s: s.prearm_ok and s.gps_fix >= 3, "ArduPilot's pre-arm checks (EKF, GPS)", cfg.ready_timeout)
    link.upload_mission(items)
    say(f"t = {session.t:6.1f} s: mission of {len(items) - 1} items uploaded; AUTO, arming")
    link.set_mode("AUTO")
    link.arm()
    t_end = session.t + cfg.time_limit
    while not link.wait(lambda s: not s.armed, "the vehicle to disarm", 1.0, wall_timeout=1.0, quiet=True):
        session.check()
        if session.t > t_end:
            raise SitlError(f"the mission did not end within {cfg.time_limit:g} s (simulated): still armed in "
                            f"{link.state.mode_name} at t = {session.t:.1f} s")
        if not session.running:
            raise SitlError("the bridge stopped serving")
    session.check()
    _settle(session, LOG_FLUSH)


MONITOR_PORT_OFFSET = 2   # SERIAL1 of SITL (tcp 5762 + 10 N): MAVLink, free while a ground station has SERIAL0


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


def run(cfg: Config) -> Result:
    """The whole run (module doc).  SitlError/ArduPilotError/MixerError/MissionError/ParameterError
    before anything starts; after that a Result, with ``error`` set when the flight did not end well."""
    binary, items, mixer, start = prepare(cfg)
    t0 = time.monotonic()
    say = cfg.say
    u: Unpacked = unpack(cfg.fmu)
    work = Path(tempfile.mkdtemp(prefix="tailsitter-sitl-"))
    tcp, udp = ports(cfg.instance)
    bridge: Bridge | None = None
    ap: ArduPilot | None = None
    link: Link | None = None
    session: Session | None = None
    error: str | None = None
    log: Path | None = None
    flight_wall = math.nan
    flight_end: float | None = None
    monitor: _Monitor | None = None
    bridge_status: Status | None = None
    try:
        every = max(1, int(round(1200.0 / cfg.record_rate)))
        bridge = Bridge(u, cfg.loop_library, mixer, start, wind_table(cfg.environment), port=udp, record_every=every)
        state_ref: list[VehicleState | None] = [None]
        session = Session(bridge, lambda: state_ref[0], cfg.on_rows, packet_timeout=cfg.packet_timeout,
                          first_packet_timeout=cfg.startup_timeout, commands=[it.command for it in items])
        if not cfg.attach:
            parms = cfg.defaults or (data_file(DEFAULT_PARM),)
            ap = ArduPilot(binary, work, tuple(Path(p).resolve() for p in parms), cfg.instance, cfg.speedup, cfg.home)
            ap.start()
            say(f"ArduPlane SITL {binary} started (instance {cfg.instance}: MAVLink tcp:127.0.0.1:{tcp}, "
                f"JSON physics udp:{udp})")
        session.start()
        alive = ap.alive if ap is not None else (lambda: True)

        if items:
            try:
                link = Link(tcp, lambda: session.t, alive, connect_timeout=cfg.startup_timeout, guard=session.guard)
                state_ref[0] = link.state
                _arm_and_fly(link, session, items, cfg)
                flight_end = session.t
                flight_wall = time.monotonic() - (session.started_wall or t0)
                if ap is not None:
                    _wait_log_written(work, ap.alive)
            except (LinkError, SessionError, SitlError) as e:
                error = _why(e, ap, session)
            if flight_end is None:
                flight_wall = time.monotonic() - (session.started_wall or t0)
        else:
            say("serving: connect your ground station to tcp:127.0.0.1:%d (ArduPilot waits for it); Ctrl-C ends"
                % tcp if not cfg.attach else f"serving ArduPilot's JSON packets on udp:{udp}; Ctrl-C ends")
            monitor = _Monitor(tcp + MONITOR_PORT_OFFSET, session, alive)
            monitor.start()
            while session.running:
                if ap is not None and not ap.alive():
                    break
                if session.idle.is_set():   # ArduPilot stopped sending (or never started): the session ends
                    if session.bridge.status.packets == 0:
                        error = f"ArduPilot sent no servo packet in {cfg.startup_timeout:g} s"
                    else:
                        say(f"ArduPilot sent no servo packet for {cfg.packet_timeout:g} s: done")
                    break
                time.sleep(0.1)
            if session.error:
                error = f"the bridge stopped: {session.error}"
    except KeyboardInterrupt:
        error = "interrupted"
    finally:
        if monitor is not None:
            monitor.stop()
            link = monitor.link
        if ap is not None:
            ap.stop()           # the bridge still answers while ArduPilot shuts down
        if link is not None:
            link.close()
        if session is not None:
            session.stop()
        if bridge is not None:
            bridge_status = bridge.status
            bridge.close()
        u.close()
        rows = session.rows() if session is not None else np.zeros((0, len(RECORD_COLUMNS)))
        if flight_end is not None and len(rows):
            rows = rows[rows[:, 0] <= flight_end + 1e-9]     # not the wait for ArduPilot's log to be written
        if cfg.out is not None and ap is not None:
            log = _keep_log(work, cfg.out.with_suffix(".bin"))
        shutil.rmtree(work, ignore_errors=True)
    texts = link.state.texts if link is not None else []
    if error is None and session is not None and session.crash is not None:
        error = f"the vehicle crashed at t = {session.crash.time:.2f} s: it {session.crash.reason}"
    if ap is not None and error is None and items and not ap.alive() and ap.proc and ap.proc.returncode not in (0, -15, -9):
        error = ap.died()
    wall = time.monotonic() - t0
    summary = summarise(rows, texts, flight_wall) if items and len(rows) else None
    if cfg.out is not None and len(rows):
        write_rows(rows, cfg.out)
    return Result(rows, summary, log, texts, wall, error, bridge_status)


def _why(e: Exception, ap: ArduPilot | None, session: Session | None) -> str:
    if session is not None and session.error is not None:
        return f"the bridge stopped: {session.error}"
    if session is not None and session.crash is not None:
        return f"the vehicle crashed at t = {session.crash.time:.2f} s: it {session.crash.reason}"
    if ap is not None and not ap.alive():
        return ap.died()
    return str(e)


def write_rows(rows: np.ndarray, path: Path) -> None:
    """The flight as a result CSV (session.RECORD_COLUMNS), atomically."""
    arr = np.empty(rows.shape[0], dtype=[(c, float) for c in RECORD_COLUMNS])
    for j, c in enumerate(RECORD_COLUMNS):
        arr[c] = rows[:, j]
    write_result(arr, path)


LOG_SETTLED = 1.0     # s of wall time the log file must keep its size to be written out
LOG_DRAIN_LIMIT = 60.0


def _wait_log_written(work: Path, alive) -> None:  # alive: () -> bool
    """After the flight, until ArduPilot has written its log out: its file writer drains its buffer
    (LOG_FILE_BUFSIZE) in real time while the simulation may have run several times faster; the newest
    logs/*.BIN keeps its size for LOG_SETTLED s (at most LOG_DRAIN_LIMIT s)."""
    logs = work / "logs"
    t_end = time.monotonic() + LOG_DRAIN_LIMIT
    last, since = -1, time.monotonic()
    while time.monotonic() < t_end and alive():
        files = sorted(logs.glob("*.BIN"), key=lambda q: q.stat().st_mtime) if logs.is_dir() else []
        size = files[-1].stat().st_size if files else 0
        if size != last:
            last, since = size, time.monotonic()
        elif time.monotonic() - since >= LOG_SETTLED:
            return
        time.sleep(0.1)


def _keep_log(work: Path, dest: Path) -> Path | None:
    """ArduPilot's newest DataFlash log of the run (logs/*.BIN) copied to ``dest`` atomically."""
    logs = sorted((work / "logs").glob("*.BIN"), key=lambda p: p.stat().st_mtime) if (work / "logs").is_dir() else []
    if not logs:
        return None
    src = logs[-1]
    atomic_write(dest, lambda tmp: shutil.copyfile(src, tmp))
    return dest


__all__ = ["Config", "Result", "SitlError", "ArduPilotError", "run", "prepare", "start_values", "write_rows",
           "data_file"]
