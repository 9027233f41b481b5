"""The ArduPlane SITL process: where its binary is, how it is started, its ports, how it is stopped.

ArduPlane built for the ``sitl`` board (``./waf configure --board sitl && ./waf plane``) runs as
``arduplane --model JSON:<bridge address> --speedup S --defaults a.parm,b.parm -I N --home
LAT,LON,ALT,HDG -w`` in a scratch directory (it writes eeprom.bin, logs/ and terrain/ there).  It
waits for a MAVLink client on TCP 5760 + 10 N before it runs, then sends its servo packets to UDP
9002 + 10 N of the bridge.  While it waits for a reply it ignores SIGTERM: :meth:`ArduPilot.stop`
sends SIGTERM, gives it a moment, then SIGKILLs its whole process group, so nothing is left behind.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .process import die_with_parent

ENV_BINARY = "TAILSITTER_ARDUPLANE"  # the user's ArduPlane SITL binary, when --ardupilot is not given
# where this project's machines keep the ArduPlane V4.5.7 SITL build (tests and CI use it): shared/ardupilot/
# beside the checkout
SHARED_BINARY = Path(__file__).resolve().parents[2].parent / "shared" / "ardupilot" / "arduplane"
MAVLINK_PORT = 5760
JSON_PORT = 9002
PORTS_PER_INSTANCE = 10


class ArduPilotError(RuntimeError):
    """ArduPilot cannot be found, started, or stopped responding; the message says which and why."""


def find_binary(path: str | Path | None = None) -> Path:
    """The ArduPlane SITL binary: ``path``, else $TAILSITTER_ARDUPLANE, else ``arduplane`` on PATH,
    else the shared build beside this checkout (ArduPilotError naming where it looked)."""
    tried: list[str] = []
    for cand, why in ((path, "--ardupilot"), (os.environ.get(ENV_BINARY), f"${ENV_BINARY}")):
        if cand:
            p = Path(cand).expanduser()
            if p.is_dir():
                for sub in ("arduplane", "build/sitl/bin/arduplane"):
                    if (p / sub).is_file():
                        p = p / sub
                        break
                else:
                    raise ArduPilotError(f"{why} = {str(cand)!r} is a directory without arduplane or "
                                         "build/sitl/bin/arduplane (give the ArduPlane SITL binary, or an ArduPilot "
                                         "checkout where ./waf plane has built it)")
            if not p.is_file():
                raise ArduPilotError(f"{why} = {str(cand)!r}: no such file (give the ArduPlane SITL binary, e.g. "
                                     "ardupilot/build/sitl/bin/arduplane)")
            if not os.access(p, os.X_OK):
                raise ArduPilotError(f"{why} = {str(p)!r} is not executable")
            return p.resolve()
    on_path = shutil.which("arduplane")
    if on_path:
        return Path(on_path).resolve()
    tried.append("arduplane on PATH")
    if SHARED_BINARY.is_file() and os.access(SHARED_BINARY, os.X_OK):
        return SHARED_BINARY
    tried.append(str(SHARED_BINARY))
    raise ArduPilotError("no ArduPlane SITL binary found (looked at " + ", ".join(tried) + "): build ArduPilot's "
                         "ArduPlane for SITL (./waf configure --board sitl && ./waf plane) and pass --ardupilot "
                         f"build/sitl/bin/arduplane, or set ${ENV_BINARY}")


def collapse_repeats(lines: list[str]) -> list[str]:
    """``lines`` with each run of identical lines as one, followed by ``(N times)`` when N > 1."""
    out: list[str] = []
    run = 0
    for i, line in enumerate(lines):
        run += 1
        if i + 1 == len(lines) or lines[i + 1] != line:
            out.append(line if run == 1 else f"{line} ({run} times)")
            run = 0
    return out


@dataclass(frozen=True)
class Home:
    lat: float = 43.565   # deg (Toulouse, ISAE-SUPAERO: the MAVion's home)
    lon: float = 1.475    # deg
    alt: float = 150.0    # m above mean sea level
    heading: float = 0.0  # deg

    def arg(self) -> str:
        return f"{self.lat:.7f},{self.lon:.7f},{self.alt:g},{self.heading:g}"


def ports(instance: int) -> tuple[int, int]:
    """(MAVLink TCP port, JSON UDP port) of SITL instance ``-I instance``."""
    return MAVLINK_PORT + PORTS_PER_INSTANCE * instance, JSON_PORT + PORTS_PER_INSTANCE * instance


RC_IN_PORT = 5501   # UDP: SITL's RC input, bound at start


def bound_ports(instance: int) -> list[tuple[int, int]]:
    """Every port instance ``instance`` and its bridge bind: TCP 5760, 5762, 5763 (SERIAL0-2) and UDP 5501
    (RC input), 9002 (the bridge's JSON port), each + 10 N (instances.claim checks them free)."""
    from .instances import TCP, UDP

    k = PORTS_PER_INSTANCE * instance
    return [(MAVLINK_PORT + k, TCP), (MAVLINK_PORT + 2 + k, TCP), (MAVLINK_PORT + 3 + k, TCP), (RC_IN_PORT + k, UDP),
            (JSON_PORT + k, UDP)]


@dataclass
class ArduPilot:
    """One ArduPlane SITL process (start it with :meth:`start`; always :meth:`stop` it)."""

    binary: Path
    workdir: Path
    defaults: tuple[Path, ...]
    instance: int = 0
    speedup: float = 100.0
    home: Home = field(default_factory=Home)
    bridge_address: str = "127.0.0.1"
    proc: subprocess.Popen | None = None

    @property
    def mavlink_port(self) -> int:
        return ports(self.instance)[0]

    @property
    def json_port(self) -> int:
        return ports(self.instance)[1]

    @property
    def console(self) -> Path:
        return self.workdir / "arduplane.log"

    def command(self) -> list[str]:
        return [str(self.binary), "--model", f"JSON:{self.bridge_address}", "--speedup", f"{self.speedup:g}",
                "--defaults", ",".join(str(d) for d in self.defaults), "-I", str(self.instance),
                "--home", self.home.arg(), "-w"]

    def start(self) -> None:
        self.workdir.mkdir(parents=True, exist_ok=True)
        out = open(self.console, "wb")
        try:
            self.proc = subprocess.Popen(self.command(), cwd=self.workdir, stdin=subprocess.DEVNULL, stdout=out,
                                         stderr=subprocess.STDOUT, start_new_session=sys.platform != "win32",
                                         preexec_fn=die_with_parent())
        except OSError as e:
            raise ArduPilotError(f"cannot start {self.binary}: {e.strerror}") from None
        finally:
            out.close()

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def tail(self, lines: int = 8) -> str:
        """The last lines ArduPilot printed (for error messages), a line repeated in a row shown once with
        its count (ArduPilot prints "Loaded defaults from ..." once per parameter file, every time it reads
        them)."""
        try:
            text = self.console.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(collapse_repeats(text.strip().splitlines())[-lines:])

    def died(self) -> str:
        """Why the process is gone (its exit status and last output)."""
        code = self.proc.returncode if self.proc is not None else None
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"
        tail = self.tail()
        return f"ArduPilot ({self.binary.name}) stopped ({how})" + (f"; it printed:\n{tail}" if tail else "")

    def _signal(self, hard: bool) -> None:
        """SIGTERM (SIGKILL when ``hard``) to the process group (terminate/kill on Windows)."""
        p = self.proc
        assert p is not None
        try:
            if sys.platform == "win32" and hard:
                p.kill()
            elif sys.platform == "win32":
                p.terminate()
            else:
                os.killpg(p.pid, signal.SIGKILL if hard else signal.SIGTERM)
        except ProcessLookupError:
            pass

    def stop(self, grace: float = 1.0) -> None:
        """SIGTERM, then (after ``grace`` s) SIGKILL of the process group; waits for it."""
        p = self.proc
        if p is None or p.poll() is not None:
            return
        self._signal(hard=False)
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.02)
        if p.poll() is None:
            self._signal(hard=True)
        p.wait(timeout=10)
