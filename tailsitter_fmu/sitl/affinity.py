"""Keeping a lockstep pair on one core: ArduPilot's process and the bridge's thread pinned to the same CPU, so
that each one's packet finds the core awake (the other just went to sleep on it) instead of waking a halted core.

On a virtual machine whose idle cores halt, waking one for each of the 2 x 1,200 packets per simulated second
costs more than the physics (bench/README.md, issue 28): pinned together, the two take turns on one core that
never idles.  Cores are claimed like SITL instances (instances.claim: a lock file per core), so that flights
side by side on one machine take different cores; when every core is claimed, a flight is not pinned.
Linux only (``os.sched_setaffinity``); elsewhere :func:`claim_core` returns None and nothing is pinned.
"""

from __future__ import annotations

import os
from pathlib import Path

from .instances import Claim, NoFreeInstance, claim

__all__ = ["Claim", "available", "cores", "claim_core", "pin_thread", "pin_process"]

KIND = "core"


def available() -> bool:
    return hasattr(os, "sched_setaffinity") and hasattr(os, "sched_getaffinity")


def cores() -> list[int]:
    """The CPUs this process may run on."""
    return sorted(os.sched_getaffinity(0)) if available() else []


def claim_core(kind: str = KIND) -> Claim | None:
    """A core this process may run on that no other flight on this machine holds (the core is
    ``Claim.number``; release the claim after the flight), or None (every one is held, or no pinning here).
    ``kind``: the lock files' name (tests use their own)."""
    cs = cores()
    if not cs:
        return None
    others = [c for c in range(cs[0], cs[-1] + 1) if c not in set(cs)]
    try:
        return claim(kind, lambda n: [], first=cs[0], last=cs[-1], avoid=others)
    except NoFreeInstance:
        return None


def pin_thread(tid: int, cpu: int) -> None:
    """Thread ``tid`` (a native thread id, or a process id for its main thread) to ``cpu``."""
    os.sched_setaffinity(tid, {cpu})


def pin_process(pid: int, cpu: int) -> None:
    """Every thread of process ``pid`` to ``cpu``: the main thread first, so that threads it starts meanwhile
    inherit the mask, then each thread listed in /proc."""
    pin_thread(pid, cpu)
    task = Path(f"/proc/{pid}/task")
    for t in task.iterdir() if task.is_dir() else ():
        try:
            pin_thread(int(t.name), cpu)
        except (ProcessLookupError, ValueError):
            continue
