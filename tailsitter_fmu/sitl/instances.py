"""SITL instance numbers that nothing else on this machine holds, so that several autopilots (several
tests, a campaign's workers, two users' runs) fly side by side without ever sharing a port.

An instance is claimed with an exclusive ``flock`` on a lock file in the system's temporary directory
(``tailsitter-sitl-<kind>-<N>.lock``: released by the kernel when the process ends, even by a crash) and
only once every port it uses is seen free.  A claim is held until :meth:`Claim.release` (or the end of the
process); the ports themselves are bound later by the bridge and the autopilot, so a process that does
not use this module can still take one in between: the run then fails naming the port, as it would
without the claim.
"""

from __future__ import annotations

import os
import socket
import sys
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

TCP, UDP = socket.SOCK_STREAM, socket.SOCK_DGRAM
Ports = Callable[[int], Iterable[tuple[int, int]]]   # instance -> (port, TCP or UDP), every one it binds


def port_free(port: int, kind: int, address: str = "127.0.0.1") -> bool:
    """Can ``port`` be bound (TCP with SO_REUSEADDR, as the autopilots bind it, so that a connection of a
    previous run in TIME_WAIT is no obstacle)?  Checked on ``address`` and on the wildcard address."""
    for addr in dict.fromkeys((address, "0.0.0.0")):
        with socket.socket(socket.AF_INET, kind) as s:
            if kind == TCP:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((addr, port))
            except OSError:
                return False
    return True


def lock_dir() -> Path:
    return Path(tempfile.gettempdir())


@dataclass
class Claim:
    """Instance ``number`` of ``kind``, held by this process until :meth:`release`."""

    kind: str
    number: int
    _fd: int | None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)   # (closing the descriptor drops the flock)
            self._fd = None

    def __enter__(self) -> "Claim":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


class NoFreeInstance(RuntimeError):
    """Every instance in the range is claimed or has a port in use."""


def _try_lock(path: Path) -> int | None:
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    if sys.platform == "win32":   # pragma: no cover - no flock there: the ports alone decide
        return fd
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def claim(kind: str, ports: Ports, first: int = 0, last: int = 100, avoid: Iterable[int] = ()) -> Claim:
    """The lowest instance from ``first`` to ``last`` that no other claim holds and whose ports are all
    free (NoFreeInstance naming the range otherwise).  ``avoid``: numbers not to take (e.g. the ones this
    process already holds)."""
    skip = set(avoid)
    for n in range(first, last + 1):
        if n in skip:
            continue
        fd = _try_lock(lock_dir() / f"tailsitter-sitl-{kind}-{n}.lock")
        if fd is None:
            continue
        if all(port_free(p, k) for p, k in ports(n)):
            return Claim(kind, n, fd)
        os.close(fd)
    raise NoFreeInstance(f"no free {kind} SITL instance from {first} to {last}: each is claimed by another run or "
                         "has a port in use")
