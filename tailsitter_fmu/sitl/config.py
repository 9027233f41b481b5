"""What a SITL run is given and what it returns (flight.py runs it; ardupilot_flight.py and px4_flight.py
are the autopilots' sides of it)."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..files import atomic_write
from .ardupilot import Home
from .environment import Environment
from .summary import Summary


class SitlError(RuntimeError):
    """A SITL run that cannot start or did not finish; the message says why."""


# how the error of a mission cut short by its time limit begins (flight.py raises it; a campaign records such
# a flight as completed and not a success, and its summary counts it apart)
TIME_LIMIT = "the mission did not end within"


def say_now(text: str) -> None:
    """A line of the run's progress, on standard output at once (also into a pipe: ``| tee flight.txt``, a
    test waiting for it), not when the buffer fills or the run ends."""
    print(text, flush=True)


def data_file(name: str) -> Path:
    return Path(__file__).resolve().parent / "data" / name


@dataclass
class Config:
    fmu: Path
    loop_library: Path
    autopilot: str = "ardupilot"             # ardupilot | px4
    ardupilot: Path | None = None            # ArduPlane's binary (None: find_binary's search)
    px4: Path | None = None                  # PX4's build (None: px4.find_build's search)
    attach: bool = False                     # serve an autopilot started by the user
    defaults: tuple[Path, ...] = ()          # the autopilot's parameter files (empty: the MAVion's)
    mixer: Path | None = None
    mission: Path | None = None              # an unattended flight of this mission file
    out: Path | None = None                  # the result CSV; the autopilot's log beside it (.bin, .ulg)
    log: Path | None = None                  # without out: the autopilot's log copied here (no CSV written)
    environment: Environment = field(default_factory=Environment)
    params: dict[str, float] = field(default_factory=dict)   # FMU parameter overrides
    instance: int = 0
    speedup: float = 100.0                   # ArduPilot's --speedup; PX4's bridge: simulated s per wall s at most
                                             # (0: as fast as PX4 answers)
    home: Home = field(default_factory=Home)
    record_rate: float = 100.0               # Hz
    time_limit: float = 900.0                # s of simulated time for the whole mission
    startup_timeout: float = 60.0            # s (wall) for the autopilot's first packet
    packet_timeout: float = 10.0             # s (wall) without a packet: the autopilot stopped
    ready_timeout: float = 180.0             # s (simulated) for the pre-arm checks
    on_rows: Callable[[np.ndarray], None] | None = None
    say: Callable[[str], None] = say_now
    spin_us: int = 0                         # us the bridge spins for each packet before it blocks (bench/README.md)
    cpu: int | str | None = "auto"           # the autopilot and the bridge's thread on one core (affinity.py): "auto" a
                                             # free core claimed for the flight, N that core, None not pinned


@dataclass
class Result:
    rows: np.ndarray                          # RECORD_COLUMNS
    summary: Summary | None
    log: Path | None                          # the autopilot's log (.bin, .ulg), kept beside the CSV
    texts: list[tuple[float, str]]
    wall: float
    error: str | None = None
    bridge: object | None = None              # the bridge's counters at the end (packets, time per part)
    cpu: int | None = None                    # the core the autopilot and the bridge were pinned to (None: not pinned)
    interrupted: bool = False                 # Ctrl-C ended it (error is "interrupted")
    late_labels: int = 0                      # chunks of rows whose phase came from telemetry still late (Session)



def keep_newest(files: list[Path], dest: Path) -> Path | None:
    """The newest of ``files`` copied to ``dest`` atomically (None when there is none)."""
    if not files:
        return None
    src = max(files, key=lambda p: p.stat().st_mtime)
    atomic_write(dest, lambda tmp: shutil.copyfile(src, tmp))
    return dest
