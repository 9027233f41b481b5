"""What an autopilot printed, for error messages: the last lines of its console file, a line repeated in a
row shown once with its count (ArduPilot prints "Loaded defaults from ..." once per file and restart)."""

from __future__ import annotations

from pathlib import Path


def collapse(lines: list[str]) -> list[str]:
    """Runs of the same line as one line, with `` (N times)`` when N > 1."""
    out: list[str] = []
    count = 0
    for i, ln in enumerate(lines):
        count += 1
        if i + 1 == len(lines) or lines[i + 1] != ln:
            out.append(ln if count == 1 else f"{ln} ({count} times)")
            count = 0
    return out


def tail_lines(path: Path, lines: int = 8) -> str:
    """The last ``lines`` distinct runs of lines of the file (empty when it cannot be read)."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(collapse([ln.rstrip() for ln in text.strip().splitlines()])[-lines:])
