"""How a command ends when its reader or its user stops it, the same for ``tailsitter-fmu`` and
``tailsitter-viewer`` (docs/usage.md, "Exit status").

- **The reader of standard output left** (``tailsitter-fmu export ... | head -1``, ``| true``): what it
  read is complete, so the command says nothing and ends with status 141, as a shell reports a command
  ended by SIGPIPE.  Python ignores SIGPIPE: a write into a pipe whose reader has gone raises
  BrokenPipeError.  Where it is raised depends on buffering and on when the reader leaves: inside the
  command when its text is written at once (``PYTHONUNBUFFERED``, a full buffer, ``flush=True``), or,
  when standard output is a block-buffered pipe and the report fits in the buffer, in the interpreter's
  last flush at exit, after the command has returned, where Python can only print "Exception ignored
  ... BrokenPipeError" and exit 120.  So the report is flushed here, inside the command, whichever way
  it ended (a return, ``--help``'s SystemExit, an error), and the broken pipe handled once.
- **Ctrl-C (SIGINT) while the command works**: one line ``interrupted`` on standard error (a command
  that stops its work itself says what it kept, and returns 130), no traceback, status 130 (128 + SIGINT, what shells expect); every file is
  written atomically (files.atomic_write), so nothing is left half-written.  A command that serves a
  finished result until Ctrl-C (the viewer; ``--live`` once the flight is written) ends with 0 when
  stopped so: that is its way of ending, not an interruption.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

SIGPIPE_STATUS = 141   # 128 + SIGPIPE (13)
SIGINT_STATUS = 130    # 128 + SIGINT (2)


def run_command(body: Callable[[], int]) -> int:
    """``body()``'s exit status, with standard output flushed before it is returned; 141 when the
    reader of standard output has gone, 130 on Ctrl-C (module doc)."""
    try:
        try:
            return body()
        except KeyboardInterrupt:
            _tell("interrupted")
            return SIGINT_STATUS
        finally:
            if sys.stdout is not None:
                sys.stdout.flush()   # here, not at the interpreter's exit, where a broken pipe is not ours to handle
    except BrokenPipeError:
        _quiet_stdout()
        return SIGPIPE_STATUS


def _tell(text: str) -> None:
    """``text`` on standard error, after what the command wrote on standard output (in one pipe too)."""
    try:
        if sys.stdout is not None:
            sys.stdout.flush()
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError, AttributeError):
        pass


def _quiet_stdout() -> None:
    """Point standard output at the null device, so that the interpreter's flush at exit does not fail
    again on the closed pipe with what is left in the buffer (the Python documentation's recipe for
    SIGPIPE, "Note on SIGPIPE" in the signal module)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass
