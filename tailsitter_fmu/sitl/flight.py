"""A SITL flight from start to end, for either autopilot: what is checked before anything starts, the
order things start in, the unattended mission (upload, arm, fly until it disarms on the ground), and
what is kept.

``run(cfg)`` checks every input first (the autopilot's build, the mission, the mixer, the parameters,
the settings, the output path, the ports), then opens the bridge, starts the autopilot in a scratch
directory, and either flies ``cfg.mission`` unattended or serves until the autopilot stops or the user
interrupts.  Whatever happens, the autopilot is stopped, the bridge closed, the scratch directory
removed; the rows flown so far and the autopilot's own log are written (atomically) when there are any.

What is the same for ArduPilot and PX4 is here (and in session.py, summary.py, environment.py); what
differs (the protocol and its bridge, the mixer's outputs, the MAVLink dialect, the mission upload and
start, the process) is an :class:`Autopilot` (ardupilot_flight.py, px4_flight.py).
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from ..files import check_writable
from ..flight.phases import CODES, PHASES
from ..parameters import check as check_parameters
from ..parameters import default_parameters, standing_pos_d
from ..simulation import Unpacked, unpack, write_result
from . import affinity
from .ardupilot_flight import DEFAULT_PARM, Ardupilot  # noqa: F401 (DEFAULT_PARM: the API)
from .config import TIME_LIMIT, Config, Result, SitlError, data_file, keep_newest  # noqa: F401 (the module's API)
from .core import MAX_SPIN_US
from .environment import Environment
from .mavlink import Link, LinkError, VehicleState
from .mixer import Mixer
from .px4_flight import Px4Autopilot
from .session import RECORD_COLUMNS, Session, SessionError, phase_of
from .summary import summarise

AUTOPILOTS = ("ardupilot", "px4")
FORCED = {"actuator_dynamics": 1.0, "ground_contact": 1.0}   # the bridge's vehicle takes off from the ground
LOG_FLUSH = 3.0   # s (simulated) served after the disarm: the autopilot writes the rest of its log


class Process(Protocol):
    pid: int | None
    def alive(self) -> bool: ...
    def died(self) -> str: ...
    def stop(self) -> None: ...


class Autopilot(Protocol):
    """What one autopilot brings to a flight (ardupilot_flight.Ardupilot, px4_flight.Px4Autopilot)."""

    name: str              # "ArduPilot", "PX4"
    log_suffix: str        # its own log beside the CSV: ".bin", ".ulg"
    frame_rate: float      # physics frames per second (record_every = frame_rate / record_rate)
    waits_for: str         # what the session waits for from it ("servo packet", ...)
    process: Process | None

    def prepare(self, cfg: Config) -> None: ...                                   # find, check: before anything starts
    def mixer(self, cfg: Config) -> Mixer: ...
    def mission(self, cfg: Config) -> tuple[list, list[int]]: ...                 # (items to upload, commands by seq)
    def open_bridge(self, cfg: Config, u: Unpacked, mixer: Mixer, start: dict[str, float], record_every: int): ...
    def idle_reason(self, bridge: object, timeout: float) -> str | None: ...
    def start(self, cfg: Config, work: Path) -> None: ...
    def connect(self, cfg: Config, session: Session) -> Link: ...
    def fly(self, link: Link, session: Session, items: list, cfg: Config) -> None: ...   # until it flies the mission
    def serve(self, cfg: Config, session: Session) -> tuple[Link | None, Callable[[], None]]: ...  # without a mission
    def finish_log(self, work: Path) -> None: ...                                 # after the flight, still running
    def keep_log(self, work: Path, dest: Path) -> Path | None: ...


def autopilot_of(cfg: Config) -> Autopilot:
    if cfg.autopilot == "ardupilot":
        return Ardupilot()
    if cfg.autopilot == "px4":
        return Px4Autopilot()
    raise SitlError(f"autopilot {cfg.autopilot!r}: one of {', '.join(AUTOPILOTS)}")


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


def check_outputs(out: Path, inputs: Sequence, log_suffix: str = ".bin", who: str = "ArduPilot") -> None:
    """The result CSV ``out`` and the autopilot's log beside it (``out`` with ``log_suffix``) can be written,
    and neither is the log itself nor one of the run's ``inputs`` (paths or None): a run never writes
    over what it reads."""
    if out.suffix.lower() in (".bin", ".ulg"):
        raise SitlError(f"--out {str(out)!r}: {who}'s log is written beside the CSV as {out.stem}{log_suffix}; name "
                        "the CSV FILE.csv")
    log = out.with_suffix(log_suffix)
    check_writable(out)
    check_writable(log)
    written = {out.resolve(): out, log.resolve(): log}
    for p in inputs:
        if p is not None and Path(p).resolve() in written:
            w = written[Path(p).resolve()]
            raise SitlError(f"{'--out' if w == out else 'the log beside --out'} {str(w)!r} is one of the run's inputs "
                            f"({str(p)!r}): choose another --out")


def prepare(cfg: Config, ap: Autopilot | None = None) -> tuple[list, list[int], Mixer, dict[str, float]]:
    """Every check that needs nothing started: (mission items to upload, their commands, mixer, start values);
    ``ap``: the autopilot's side (default: cfg.autopilot's)."""
    ap = ap or autopilot_of(cfg)
    items, commands = ap.mission(cfg)
    mixer = ap.mixer(cfg)
    start = start_values(cfg)
    for d in cfg.defaults:
        if not Path(d).is_file():
            raise SitlError(f"{ap.name} parameter file {str(d)!r} does not exist")
    if cfg.out is not None:
        check_outputs(cfg.out, [cfg.mission, cfg.mixer, cfg.fmu, *cfg.defaults], ap.log_suffix, ap.name)
    if cfg.cpu is not None and cfg.cpu != "auto" and (isinstance(cfg.cpu, bool) or cfg.cpu not in affinity.cores()):
        allowed = ", ".join(map(str, affinity.cores())) or "pinning is not available here"
        raise SitlError(f"cpu {cfg.cpu!r} is not a core this process may run on (cores: {allowed})")
    if isinstance(cfg.spin_us, bool) or not isinstance(cfg.spin_us, int) or not 0 <= cfg.spin_us <= MAX_SPIN_US:
        raise SitlError(f"spin = {cfg.spin_us!r} us must be an integer from 0 to {MAX_SPIN_US}")
    ap.prepare(cfg)
    return items, commands, mixer, start


def _settle(session: Session, seconds: float) -> None:
    """Keep serving ``seconds`` of simulated time (at most 4 x that in wall time)."""
    t_end, wall_end = session.t + seconds, time.monotonic() + 4 * seconds
    while session.t < t_end and time.monotonic() < wall_end and session.running:
        time.sleep(0.01)


def fly_to_disarm(link: Link, session: Session, cfg: Config) -> None:
    """After the mission started: until the vehicle disarms (SitlError past the time limit, SessionError on
    a crash or a fault), then LOG_FLUSH s more for the autopilot's log."""
    t_end = session.t + cfg.time_limit
    phase = CODES["ground"]   # armed, standing on its tail
    while not link.wait(lambda s: not s.armed, "the vehicle to disarm", 1.0, wall_timeout=1.0, quiet=True):
        now = phase_of(link.state, session.commands)
        if now != phase:   # the flight as it goes (a second late at most): what the live view and its tests wait for
            cfg.say(f"t = {session.t:6.1f} s: {PHASES[now]}")
            phase = now
        session.check()
        if session.t > t_end:
            raise SitlError(f"{TIME_LIMIT} {cfg.time_limit:g} s (simulated): still armed in "
                            f"{link.state.mode_name} at t = {session.t:.1f} s")
        if not session.running:
            raise SitlError("the bridge stopped serving")
    session.check()
    _settle(session, LOG_FLUSH)


def run(cfg: Config) -> Result:
    """The whole run (module doc).  SitlError, ArduPilotError, Px4Error, MixerError, MissionError,
    ParameterError before anything starts; after that a Result, with ``error`` set when the flight did
    not end well."""
    ap = autopilot_of(cfg)
    items, commands, mixer, start = prepare(cfg, ap)
    t0 = time.monotonic()
    u: Unpacked = unpack(cfg.fmu)
    work = Path(tempfile.mkdtemp(prefix="tailsitter-sitl-"))
    bridge = None
    link: Link | None = None
    session: Session | None = None
    error: str | None = None
    log: Path | None = None
    flight_wall = math.nan
    stop_serving: Callable[[], None] = lambda: None  # noqa: E731
    bridge_status = None
    core: affinity.Claim | None = None
    cpu: int | None = None
    interrupted = False
    flight_end: float | None = None
    try:
        every = max(1, int(round(ap.frame_rate / cfg.record_rate)))
        bridge = ap.open_bridge(cfg, u, mixer, start, every)
        state_ref: list[VehicleState | None] = [None]
        session = Session(bridge, lambda: state_ref[0], cfg.on_rows, packet_timeout=cfg.packet_timeout,
                          first_packet_timeout=cfg.startup_timeout, commands=commands, who=ap.name,
                          waits_for=ap.waits_for, idle_reason=lambda t: ap.idle_reason(bridge, t))
        if not cfg.attach:
            if cfg.cpu == "auto":
                core = affinity.claim_core()
            cpu = core.number if core is not None else cfg.cpu if isinstance(cfg.cpu, int) else None
            ap.start(cfg, work)
            pid = ap.process.pid if ap.process is not None else None
            if cpu is not None and pid is not None:
                affinity.pin_process(pid, cpu)
        session.start()
        if cpu is not None and session.thread_id is not None:
            affinity.pin_thread(session.thread_id, cpu)
        if items:
            try:
                link = ap.connect(cfg, session)
                state_ref[0] = link.state
                ap.fly(link, session, items, cfg)
                fly_to_disarm(link, session, cfg)
                flight_end = session.end_feed()   # (the live view ends with the CSV)
                flight_wall = time.monotonic() - (session.started_wall or t0)
                ap.finish_log(work)   # (ArduPilot writes its log out in real time)
            except (LinkError, SessionError, SitlError) as e:
                error = _why(e, ap, session)
            if flight_end is None:
                flight_wall = time.monotonic() - (session.started_wall or t0)
        else:
            link, stop_serving = ap.serve(cfg, session)
            alive = ap.process.alive if ap.process is not None else (lambda: True)
            while session.running:
                if not alive():
                    break
                if session.idle.is_set():   # the autopilot stopped sending (or never started): the session ends
                    if session.bridge.status.packets == 0:
                        error = session.idle_message()
                    else:
                        cfg.say(f"{session.idle_message()}: done")
                    break
                time.sleep(0.1)
            if session.error:
                error = f"the bridge stopped: {session.error}"
    except KeyboardInterrupt:
        error, interrupted = "interrupted", True
    finally:
        stop_serving()
        if session is not None:
            session.keep_up(None)       # (PX4 stops its telemetry as it shuts down)
        if ap.process is not None:
            ap.process.stop()           # the bridge still answers while the autopilot shuts down
        if link is not None:
            link.close()
        if session is not None:
            session.stop()
        if bridge is not None:
            bridge_status = bridge.status
            bridge.close()
        u.close()
        if core is not None:
            core.release()
        rows = session.rows() if session is not None else np.zeros((0, len(RECORD_COLUMNS)))
        if flight_end is not None and len(rows):
            rows = rows[rows[:, 0] <= flight_end + 1e-9]     # not the wait for the autopilot's log
        log_dest = cfg.out.with_suffix(ap.log_suffix) if cfg.out is not None else cfg.log
        if log_dest is not None and ap.process is not None:
            log = ap.keep_log(work, log_dest)
        shutil.rmtree(work, ignore_errors=True)
    texts = link.state.texts if link is not None else []
    if error is None and session is not None and session.crash is not None:
        error = f"the vehicle crashed at t = {session.crash.time:.2f} s: it {session.crash.reason}"
    proc = ap.process
    if proc is not None and error is None and items and not proc.alive() and _died_badly(proc):
        error = proc.died()
    wall = time.monotonic() - t0
    summary = summarise(rows, texts, flight_wall) if items and len(rows) else None
    if cfg.out is not None and len(rows):
        write_rows(rows, cfg.out)
    late = session.late_chunks if session is not None else 0
    return Result(rows, summary, log, texts, wall, error, bridge_status, cpu, interrupted, late)


def _died_badly(proc: Process) -> bool:
    code = getattr(getattr(proc, "proc", None), "returncode", None)
    return code not in (0, -15, -9, None)


def _why(e: Exception, ap: Autopilot, session: Session | None) -> str:
    if session is not None and session.error is not None:
        return f"the bridge stopped: {session.error}"
    if session is not None and session.crash is not None:
        return f"the vehicle crashed at t = {session.crash.time:.2f} s: it {session.crash.reason}"
    if ap.process is not None and not ap.process.alive():
        return ap.process.died()
    return str(e)


def write_rows(rows: np.ndarray, path: Path) -> None:
    """The flight as a result CSV (session.RECORD_COLUMNS), atomically."""
    arr = np.empty(rows.shape[0], dtype=[(c, float) for c in RECORD_COLUMNS])
    for j, c in enumerate(RECORD_COLUMNS):
        arr[c] = rows[:, j]
    write_result(arr, path)


__all__ = ["Config", "Result", "SitlError", "run", "prepare", "start_values", "write_rows", "data_file",
           "check_outputs", "keep_newest", "AUTOPILOTS"]
