"""What the tests of a command's ending share (tailsitter_fmu/cli/ending.py): a reader of its standard
output that leaves early, and Ctrl-C sent once the command says it is at work."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
READERS = ("before", "first-line")


def command(args: list[str], module: str = "tailsitter_fmu") -> list[str]:
    return [sys.executable, "-m", module, *args]


def env_for(buffered: bool) -> dict[str, str]:
    """This environment with standard output block-buffered in a pipe (a user's shell) or unbuffered
    (PYTHONUNBUFFERED=1, as some CI machines set it); the checkout importable from any directory."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if not buffered:
        env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def leave_early(args: list[str], reader: str | float, buffered: bool, cwd: Path,
                module: str = "tailsitter_fmu") -> tuple[int, str]:
    """Run ``python -m MODULE ARGS`` with its standard output to a pipe whose reader leaves: "before"
    the command can write (closed at once: the command has not even started Python), after the
    "first-line", or after a delay of ``reader`` seconds.  (exit status, standard error)."""
    proc = subprocess.Popen(command(args, module), cwd=cwd, env=env_for(buffered), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stderr is not None
    err: list[str] = []
    drain = threading.Thread(target=lambda: err.append(proc.stderr.read()), daemon=True)   # type: ignore[union-attr]
    drain.start()
    if reader == "first-line":
        proc.stdout.readline()
    elif not isinstance(reader, str):
        time.sleep(reader)
    proc.stdout.close()
    try:
        code = proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    drain.join(timeout=30)
    return code, "".join(err)


def interrupt_when(proc: subprocess.Popen, ready, timeout: float = 300.0) -> str:  # type: ignore[no-untyped-def]
    """Wait until ``ready(text so far)`` is true of what ``proc`` (started with stdout and stderr to one
    text pipe) has printed, then send it SIGINT, as Ctrl-C in a terminal does; what it printed, in all."""
    assert proc.stdout is not None
    seen: list[str] = []
    done = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        while True:
            c = proc.stdout.read(1)
            if not c:
                break
            seen.append(c)
            if c in "\n\r" and not done.is_set() and ready("".join(seen)):
                done.set()
        done.set()

    t = threading.Thread(target=read, daemon=True)
    t.start()
    if not done.wait(timeout):
        proc.kill()
        raise AssertionError(f"not ready within {timeout} s; it printed:\n{''.join(seen)}")
    if proc.poll() is not None:
        t.join(timeout=10)
        raise AssertionError(f"it ended (status {proc.returncode}) before it was interrupted:\n{''.join(seen)}")
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    t.join(timeout=30)
    return "".join(seen)
