"""Errors of the study layer, and where in the study file a key is (file:line in every message)."""

from __future__ import annotations

import difflib
import re
from collections.abc import Sequence


class StudyError(ValueError):
    """A study that cannot run as written; the message names the file, line and key."""

    def __init__(self, message: str, source: str | None = None, line: int | None = None, key: str | None = None):
        self.source, self.line, self.key, self.reason = source, line, key, message
        where = source or "<study>"
        if line is not None:
            where += f":{line}"
        super().__init__(f"{where}: {key + ': ' if key else ''}{message}")


class RunFailed(RuntimeError):
    """Raised inside a run for an outcome that is a failure of that run (recorded, not fatal); ``files``:
    what the run keeps all the same (suffix -> bytes, as Outcome.files: a failed flight's CSV and log)."""

    def __init__(self, message: str, files: dict[str, bytes] | None = None) -> None:
        super().__init__(message)
        self.files = dict(files or {})


def suggest(word: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


# --- locating keys in the TOML text (tomllib gives no positions for valid documents) --------------

_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")
_ASSIGN = re.compile(r"^\s*((?:[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*'))*)\s*=")
_KEYPART = re.compile(r"[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*'")


def _split_key(text: str) -> tuple[str, ...]:
    return tuple(p.strip("\"'") for p in _KEYPART.findall(text))


class Lines:
    """Best-effort map from a key path (("vary", "mass", "std")) to its line in the file."""

    def __init__(self, text: str | None):
        self.lines: dict[tuple[str, ...], int] = {}
        if not text:
            return
        table: tuple[str, ...] = ()
        for i, line in enumerate(text.splitlines(), start=1):
            m = _HEADER.match(line)
            if m:
                table = _split_key(m.group(1))
                for k in range(1, len(table) + 1):
                    self.lines.setdefault(table[:k], i)
                continue
            m = _ASSIGN.match(line)
            if m:
                path = table + _split_key(m.group(1))
                for k in range(len(table) + 1, len(path) + 1):
                    self.lines.setdefault(path[:k], i)

    def find(self, path: Sequence[str]) -> int | None:
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return None


class Err:
    """Builds StudyErrors with the file and line of a key path."""

    def __init__(self, source: str | None, lines: Lines):
        self.source, self._lines = source, lines

    def __call__(self, message: str, *path: str) -> StudyError:
        return StudyError(message, self.source, self._lines.find(path) if path else None,
                          ".".join(path) if path else None)
