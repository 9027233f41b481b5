"""What the autopilots' processes share (ardupilot.py, px4.py): a child that dies with the thread that
started it, so that no autopilot outlives a killed command or a campaign's killed worker; its console and
why it ended; signals to its process group."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from .console import tail_lines

PR_SET_PDEATHSIG = 1


def die_with_parent():  # type: ignore[no-untyped-def]
    """Linux: a function for Popen's preexec_fn that makes the child get SIGKILL when the thread that started
    it ends (prctl PR_SET_PDEATHSIG): ArduPlane, which ignores SIGTERM while it waits for a reply and would wait
    for one forever, and PX4, which ignores it while it waits for a simulator, never outlive a process that was killed (a campaign's Dask worker, a killed command).
    None elsewhere (and where libc is not glibc's libc.so.6).  libc is looked up here, in the parent: the child
    only makes the call."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    return lambda: prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


class AutopilotProcess:
    """The process part of ardupilot.ArduPilot and px4.Px4 (dataclasses with ``proc`` and ``console``):
    ``label`` names it in messages ("ArduPilot (arduplane)")."""

    proc: subprocess.Popen | None
    label: str

    @property
    def console(self) -> Path:
        raise NotImplementedError

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def tail(self, lines: int = 8) -> str:
        """The last lines it printed (for error messages), a line repeated in a row once with its count."""
        return tail_lines(self.console, lines)

    def died(self) -> str:
        """Why the process is gone (its exit status and last output)."""
        code = self.proc.returncode if self.proc is not None else None
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"
        tail = self.tail()
        return f"{self.label} stopped ({how})" + (f"; it printed:\n{tail}" if tail else "")

    def signal_group(self, hard: bool) -> None:
        """SIGTERM (SIGKILL when ``hard``) to the process group (terminate/kill on Windows)."""
        p = self.proc
        assert p is not None
        try:
            if sys.platform == "win32":
                p.kill() if hard else p.terminate()
            else:
                os.killpg(p.pid, signal.SIGKILL if hard else signal.SIGTERM)
        except ProcessLookupError:
            pass
