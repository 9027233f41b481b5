"""Reading input files with a message that names them; writing result files without ever leaving a
half-written one behind."""

from __future__ import annotations

import os
import secrets
import stat
import tempfile
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Iterator


class OutputPathError(OSError):
    """The output path cannot be written; the message names it."""


def read_text(path: str | Path, what: str, error: Callable[[str], Exception]) -> str:
    """The UTF-8 text of the input file ``path`` (``what``: "mixer file", ...); ``error(message)`` raised
    naming it and why when it cannot be read or is not UTF-8 text (the byte that is not)."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except OSError as e:
        raise error(f"cannot read {what} {str(p)!r}: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise error(f"{what} {str(p)!r} is not a text (UTF-8) file: byte {e.start} is "
                    f"0x{e.object[e.start]:02x}") from None


def check_writable(path: str | Path) -> Path:
    """Fail early (before any computation) if ``path`` cannot be created or replaced."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise OutputPathError(f"output path {str(p)!r} is a directory")
    if not parent.is_dir():
        raise OutputPathError(f"output directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"output directory {str(parent)!r} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"output file {str(p)!r} is not writable")
    # access() is not the whole truth (read-only mounts, /proc, root squash): try for real.
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=parent)
    except OSError as e:
        raise OutputPathError(f"cannot write in {str(parent)!r}: {e.strerror}") from None
    os.close(fd)
    os.unlink(probe)
    return p


def _create_beside(p: Path, suffix: str) -> tuple[int, Path]:
    """A new, empty file next to ``p`` with the mode ``p`` will end with: ``p``'s own mode if it
    exists, else 0o666 less the umask (what ``open(p, "w")`` would give).  mkstemp's 0o600 would
    otherwise be what the user's file ends with once renamed."""
    parent = p.parent if str(p.parent) else Path(".")
    try:
        mode = stat.S_IMODE(p.stat().st_mode)
    except OSError:
        mode = None
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = parent / f".{p.name}.{secrets.token_hex(6)}{suffix}"
        try:
            fd = os.open(tmp, flags, 0o666)   # the kernel applies the umask
        except FileExistsError:
            continue
        if mode is not None:
            try:
                os.chmod(tmp, mode)
            except OSError:
                pass
        return fd, tmp
    raise OutputPathError(f"cannot create a temporary file in {str(parent)!r}")


def _fsync_path(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_BINARY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def _replacing(path: str | Path, suffix: str) -> Iterator[tuple[int, Path, Path]]:
    """A temporary file beside ``path`` (fd, temp path, final path) that replaces ``path`` on success
    and is removed on any exception, leaving ``path`` as it was."""
    p = check_writable(path)
    fd, tmp = _create_beside(p, suffix)
    try:
        yield fd, tmp, p
        _fsync_path(tmp)
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


@contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` in one rename.

    On any exception the temporary file is removed and ``path`` is left as it was.
    """
    with _replacing(path, ".tmp") as (fd, _, _):
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` (e.g. a savefig) and move the result onto ``path`` atomically."""
    with _replacing(path, Path(path).suffix or ".tmp") as (fd, tmp, _):
        os.close(fd)
        write(tmp)


def try_lock(fh: IO) -> bool:
    """Take a non-blocking exclusive lock on an open file (held until it is closed).

    False if another process holds it.  ``fcntl.flock`` on POSIX, ``msvcrt.locking`` of the first
    byte on Windows.
    """
    if os.name == "nt":
        import msvcrt

        pos = fh.tell()
        fh.seek(0)
        try:
            msvcrt.locking(fh.fileno(), msvcrt.LK_NBLCK, 1)
            return True
        except OSError:
            return False
        finally:
            fh.seek(pos)
    import fcntl

    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
