"""What the autopilots' processes share (ardupilot.py, px4.py): a child that dies with the thread that
started it, so that no autopilot outlives a killed command or a campaign's killed worker."""

from __future__ import annotations

import signal
import sys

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
