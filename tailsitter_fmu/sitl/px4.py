"""The PX4 SITL process: where its build is, how it is started with the MAVion's parameters, its ports,
and how it is stopped.

A ``px4_sitl_default`` build (``make px4_sitl_default`` in PX4-Autopilot: ``build/px4_sitl_default/bin/px4``
and its ROMFS ``build/px4_sitl_default/etc``) runs as

    PX4_SYS_AUTOSTART=10042 PX4_SIMULATOR=mavlink PX4_PARAM_<NAME>=<value> ... \\
        px4 -d -s etc/init.d-posix/rcS -i N -w <scratch>/rootfs <romfs>

in a scratch directory.  Airframe 10042 ("SIH Tailsitter Duo": two rotors, two elevons, MAV_TYPE 19) with
``PX4_SIMULATOR=mavlink`` talks to an outside simulator through simulator_mavlink; the MAVion's own
parameters (data/mavion-px4.params) go in as PX4_PARAM_ variables, which PX4's startup script applies
after the saved parameters and before the airframe's defaults, so they win (docs/sitl-px4.md).  Every
PX4 command (``param``, ``commander``...) runs through a link ``px4-<module>`` to the binary beside it; the
bridge makes those links in the scratch directory (a build copied without its links still runs).

PX4 connects to TCP 4560 + N (the bridge listens there) and blocks its start-up until the first
HIL_SENSOR; its MAVLink links are UDP 18570 + N (ground station, sending to 14550), 14580 + N (onboard,
sending to 14540 + N, or 14549 for every N above 9: the bridge's link listens on 14540 + N and speaks first,
to 14580 + N, so that PX4 answers there), 14280 + N and 13030 + N.  It stops with
``px4-shutdown --instance N`` while the bridge keeps stepping it; SIGTERM does nothing while it still
waits for a simulator, so :meth:`Px4.stop` ends with SIGKILL of its process group, and removes the
lock and socket files PX4 leaves in the temporary directory.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .process import AutopilotProcess, die_with_parent
from .instances import TCP, UDP

ENV_BUILD = "TAILSITTER_PX4"   # the user's PX4 SITL build, when --px4 is not given
# where this project's machines keep the PX4 v1.16.0 px4_sitl_default build (tests and CI use it)
SHARED_BUILD = Path(__file__).resolve().parents[2].parent / "shared" / "px4"
AIRFRAME = 10042               # SIH Tailsitter Duo, run with simulator_mavlink
SIM_PORT = 4560
GCS_PORT = 18570
ONBOARD_PORT = 14580
ONBOARD_REMOTE = 14540
EXTRA_PORTS = (14280, 13030)   # PX4's payload and gimbal MAVLink links
MAX_INSTANCE = 40              # (PX4's ports of instance N + 1 ... do not overlap another's below this)
QGC_PORT = 14550               # where every PX4's ground-station link sends until a ground station speaks to it
# instance 10's onboard remote port 14540 + 10 is QGC_PORT: the bridge listening there would take every PX4's
# ground-station telemetry (and QGroundControl's port), so instance 10 is not used (docs/sitl-px4.md)
UNUSABLE_INSTANCES = frozenset({QGC_PORT - ONBOARD_REMOTE})


class Px4Error(RuntimeError):
    """PX4 cannot be found, started, or stopped responding; the message says which and why."""


@dataclass(frozen=True)
class Build:
    binary: Path               # bin/px4
    romfs: Path                # etc/ (init.d-posix/rcS, airframes, ...)
    modules: tuple[str, ...]   # the px4-<module> commands of bin/


def _build_at(p: Path, why: str) -> Build | None:
    """The build whose binary or folder ``p`` is (None when ``p`` is a folder without one)."""
    cands = [p] if p.is_file() else [p / "bin" / "px4", p / "build" / "px4_sitl_default" / "bin" / "px4"]
    for b in cands:
        if not b.is_file():
            continue
        if not os.access(b, os.X_OK):
            raise Px4Error(f"{why} = {str(b)!r} is not executable")
        romfs = b.parent.parent / "etc"
        if not (romfs / "init.d-posix" / "rcS").is_file():
            raise Px4Error(f"{why}: {str(b)!r} has no ROMFS beside it ({romfs}/init.d-posix/rcS): give the PX4 "
                           "checkout's build/px4_sitl_default, or its bin/px4")
        modules = tuple(sorted(f.name for f in b.parent.iterdir() if f.name.startswith("px4-")
                               and f.name != "px4-alias.sh"))
        return Build(b.resolve(), romfs.resolve(), modules)
    return None


def find_build(path: str | Path | None = None) -> Build:
    """The PX4 SITL build: ``path`` (the binary, a build folder with bin/px4 and etc/, or a PX4 checkout
    where make px4_sitl_default has built it), else $TAILSITTER_PX4, else the shared build beside this
    checkout (Px4Error naming where it looked)."""
    for cand, why in ((path, "--px4"), (os.environ.get(ENV_BUILD), f"${ENV_BUILD}")):
        if cand:
            p = Path(cand).expanduser()
            if not p.exists():
                raise Px4Error(f"{why} = {str(cand)!r}: no such file or directory (give PX4's "
                               "build/px4_sitl_default, or its bin/px4)")
            b = _build_at(p, why)
            if b is None:
                raise Px4Error(f"{why} = {str(cand)!r} is a directory without bin/px4 or "
                               "build/px4_sitl_default/bin/px4 (build PX4 with make px4_sitl_default)")
            return b
    b = _build_at(SHARED_BUILD, "the shared build") if SHARED_BUILD.is_dir() else None
    if b is not None:
        return b
    raise Px4Error(f"no PX4 SITL build found (looked at --px4, ${ENV_BUILD}, {SHARED_BUILD}): build PX4 v1.16 "
                   "(git clone --recursive -b v1.16.0 https://github.com/PX4/PX4-Autopilot; make px4_sitl_default) "
                   f"and pass --px4 PX4-Autopilot/build/px4_sitl_default, or set ${ENV_BUILD}")


def bound_ports(instance: int) -> list[tuple[int, int]]:
    """Every port instance ``instance`` and its bridge bind (instances.claim checks them free)."""
    n = instance
    return [(SIM_PORT + n, TCP), (GCS_PORT + n, UDP), (ONBOARD_PORT + n, UDP), (ONBOARD_REMOTE + n, UDP),
            *((p + n, UDP) for p in EXTRA_PORTS)]


def lock_files(instance: int) -> list[Path]:
    tmp = Path(tempfile.gettempdir())
    return [tmp / f"px4_lock-{instance}", tmp / f"px4-sock-{instance}"]


def params_env(params: Mapping[str, float | int]) -> dict[str, str]:
    """PX4_PARAM_<NAME>=<value> for each parameter (integers written as integers)."""
    out = {}
    for k, v in params.items():
        out[f"PX4_PARAM_{k}"] = str(int(v)) if float(v).is_integer() and abs(v) < 2 ** 31 else repr(float(v))
    return out


@dataclass
class Px4(AutopilotProcess):
    """One PX4 SITL process (start it with :meth:`start`; always :meth:`stop` it)."""

    build: Build
    workdir: Path
    instance: int = 0
    params: dict[str, float] = field(default_factory=dict)
    airframe: int = AIRFRAME
    proc: subprocess.Popen | None = None

    @property
    def sim_port(self) -> int:
        return SIM_PORT + self.instance

    @property
    def link_port(self) -> int:
        """Where PX4's onboard MAVLink link sends (the bridge's MAVLink link listens here)."""
        return ONBOARD_REMOTE + self.instance

    @property
    def sysid(self) -> int:
        return self.instance + 1

    @property
    def console(self) -> Path:
        return self.workdir / "px4.log"

    @property
    def label(self) -> str:
        return f"PX4 ({self.build.binary.name})"

    @property
    def rootfs(self) -> Path:
        return self.workdir / "rootfs"

    def _bin(self) -> Path:
        """A bin/ of this run: px4 and every px4-<module> as links to it, and px4-alias.sh."""
        d = self.workdir / "bin"
        d.mkdir(parents=True, exist_ok=True)
        (d / "px4").symlink_to(self.build.binary)
        for m in self.build.modules:
            (d / m).symlink_to("px4")
        alias = self.build.binary.parent / "px4-alias.sh"
        if alias.is_file():
            shutil.copyfile(alias, d / "px4-alias.sh")
        return d

    def command(self, bin_dir: Path) -> list[str]:
        return [str(bin_dir / "px4"), "-d", "-s", "etc/init.d-posix/rcS", "-i", str(self.instance), "-w",
                str(self.rootfs), str(self.build.romfs)]

    def environment(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith(("PX4_", "ROS_"))}
        env.update(PX4_SYS_AUTOSTART=str(self.airframe), PX4_SIMULATOR="mavlink", PX4_SIM_MODEL="none_mavion")
        env.update(params_env(self.params))
        return env

    def start(self) -> None:
        self.workdir.mkdir(parents=True, exist_ok=True)
        for f in lock_files(self.instance):   # a killed PX4's leftovers (this instance is claimed: not another's)
            f.unlink(missing_ok=True)
        bin_dir = self._bin()
        out = open(self.console, "wb")
        try:
            self.proc = subprocess.Popen(self.command(bin_dir), cwd=self.workdir, stdin=subprocess.DEVNULL, stdout=out,
                                         stderr=subprocess.STDOUT, env=self.environment(),
                                         start_new_session=sys.platform != "win32", preexec_fn=die_with_parent())
        except OSError as e:
            raise Px4Error(f"cannot start {self.build.binary}: {e.strerror}") from None
        finally:
            out.close()

    def shutdown(self) -> None:
        """Ask PX4 to shut down (px4-shutdown through its socket; the simulator must keep stepping)."""
        if not self.alive():
            return
        cmd = [str(self.workdir / "bin" / "px4-shutdown")] + (["--instance", str(self.instance)] if self.instance else [])
        try:
            subprocess.run(cmd, cwd=self.rootfs, stdin=subprocess.DEVNULL, capture_output=True, timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            pass

    def stop(self, grace: float = 3.0) -> None:
        """px4-shutdown, then (after ``grace`` s) SIGKILL of the process group; waits for it; removes
        the lock and socket files."""
        p = self.proc
        if p is not None and p.poll() is None:
            self.shutdown()
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline and p.poll() is None:
                time.sleep(0.02)
            if p.poll() is None:
                self.signal_group(hard=True)
            p.wait(timeout=10)
        if p is not None:
            for f in lock_files(self.instance):
                f.unlink(missing_ok=True)
