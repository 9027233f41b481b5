"""ArduPilot DataFlash logs (.bin) as numpy tables: pymavlink's DFReader indexes the file (its
message formats and the offset of every message), numpy decodes all messages of one type at once.

A message is ``0xA3 0x95 <type>`` and its payload, laid out by the type's FMT entry; the format
characters are DFReader's (``FORMAT_TO_STRUCT``), with its scale factors (``c`` centi-units, ``L``
1e-7 degrees, ...).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .common import LogError

HEADER = b"\xa3\x95\x80"   # the first message of a DataFlash log: the FMT of FMT (type 128)
# DataFlash format character -> (numpy type, scale)
_NUMPY = {"a": ("<i2", (32,)), "b": ("i1", None), "B": ("u1", None), "g": ("<f2", None), "h": ("<i2", None),
          "H": ("<u2", None), "i": ("<i4", None), "I": ("<u4", None), "f": ("<f4", None), "n": ("S4", None),
          "N": ("S16", None), "Z": ("S64", None), "c": ("<i2", 0.01), "C": ("<u2", 0.01), "e": ("<i4", 0.01),
          "E": ("<u4", 0.01), "L": ("<i4", 1e-7), "d": ("<f8", None), "M": ("i1", None), "q": ("<i8", None),
          "Q": ("<u8", None)}


@contextlib.contextmanager
def _stderr_captured() -> Iterator[io.StringIO]:
    """Everything written to standard error meanwhile, Python's and C's alike (pymavlink's compiled
    indexer prints "bad header ..." straight to file descriptor 2), into the StringIO yielded (filled in
    when the block ends), not onto the user's terminal."""
    out = io.StringIO()
    sys.stderr.flush()
    fd = 2   # C's stderr, whatever Python's sys.stderr is (pytest's, an IDE's console)
    try:
        saved = os.dup(fd)
    except OSError:   # no file descriptor 2 (a GUI program on Windows)
        with contextlib.redirect_stderr(out):
            yield out
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            with contextlib.redirect_stderr(out):
                yield out
        finally:
            sys.stderr.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            out.write(tmp.read().decode("utf-8", "replace"))


class DataFlash:
    """An open .bin file: ``table(name)`` gives every message of a type as columns."""

    def __init__(self, path: str | Path) -> None:
        from pymavlink import DFReader

        self.path = str(path)
        p = Path(path)
        try:
            with p.open("rb") as fh:
                head = fh.read(3)
            size = p.stat().st_size
        except FileNotFoundError:
            raise LogError(f"{self.path}: no such file") from None
        except OSError as e:
            raise LogError(f"{self.path}: cannot read it: {e.strerror}") from None
        if head != HEADER:
            raise LogError(f"{self.path}: not an ArduPilot DataFlash log (.bin): it does not start with a FMT "
                           "message (bytes A3 95 80)")
        try:
            # DFReader reports damage on stderr and carries on: keep what it says for the error message
            with _stderr_captured() as err, contextlib.redirect_stdout(io.StringIO()):
                self._r = DFReader.DFReader_binary(self.path, zero_time_base=False)
        except Exception as e:  # DFReader raises whatever its parser meets in a corrupt file
            raise LogError(f"{self.path}: a corrupt DataFlash log ({type(e).__name__}: {e})") from None
        said = err.getvalue().strip()
        if said:   # "bad header 0x.. 0x.. at N": damaged bytes that DFReader skipped
            raise LogError(f"{self.path}: a damaged DataFlash log: {said.splitlines()[0]}"
                           + (f" (and {len(said.splitlines()) - 1} more)" if len(said.splitlines()) > 1 else ""))
        self._data = np.frombuffer(self._r.data_map, dtype=np.uint8) if size else np.zeros(0, np.uint8)
        self._check_contiguous()

    def _check_contiguous(self) -> None:
        """Every byte belongs to a message: DFReader resynchronises over damaged bytes (saying so on
        stderr, from C), this refuses them, naming where they are."""
        starts, ends = [], []
        for tid, offs in enumerate(self._r.offsets):
            if offs and tid in self._r.formats:
                o = np.asarray(offs, dtype=np.int64)
                starts.append(o)
                ends.append(o + self._r.formats[tid].len)
        if not starts:
            raise LogError(f"{self.path}: no message could be read")
        s, e = np.concatenate(starts), np.concatenate(ends)
        order = np.argsort(s, kind="stable")
        s, e = s[order], e[order]
        gap = np.flatnonzero(s[1:] != e[:-1])
        if gap.size:
            k = int(gap[0])
            raise LogError(f"{self.path}: a damaged DataFlash log: {int(s[k + 1] - e[k])} bytes at offset {int(e[k])} "
                           f"are no message ({gap.size} damaged place(s))")

    def close(self) -> None:
        self._data = np.zeros(0, np.uint8)
        with contextlib.suppress(Exception):
            self._r.close()

    def __enter__(self) -> "DataFlash":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def has(self, name: str) -> bool:
        tid = self._r.name_to_id.get(name)
        return tid is not None and len(self._r.offsets[tid]) > 0

    def table(self, name: str) -> dict[str, np.ndarray] | None:
        """Every message of type ``name`` (None if the log has none): column -> array, scaled as DFReader
        scales them; strings as bytes.  Messages cut short by the end of the file are dropped."""
        tid = self._r.name_to_id.get(name)
        if tid is None or not self._r.offsets[tid]:
            return None
        fmt = self._r.formats[tid]
        try:
            fields = [(c, *_NUMPY[ch][:1], *((_NUMPY[ch][1],) if ch == "a" else ())) for c, ch in
                      zip(fmt.columns, fmt.format)]
        except KeyError as e:
            raise LogError(f"{self.path}: message {name} has the unknown format character {e.args[0]!r}") from None
        dtype = np.dtype([(c, *rest) for c, *rest in fields])
        if dtype.itemsize != fmt.len - 3:
            raise LogError(f"{self.path}: message {name}: its format {fmt.format!r} is {dtype.itemsize} bytes, "
                           f"its FMT says {fmt.len - 3}")
        ofs = np.asarray(self._r.offsets[tid], dtype=np.int64) + 3
        ofs = ofs[ofs + dtype.itemsize <= self._data.size]
        raw = self._data[ofs[:, None] + np.arange(dtype.itemsize)].copy().view(dtype).reshape(-1)
        out: dict[str, np.ndarray] = {}
        for c, ch in zip(fmt.columns, fmt.format):
            scale = _NUMPY[ch][1] if ch != "a" else None
            v = raw[c]
            out[c] = v.astype(float) * scale if scale is not None else v
        return out

    def size(self) -> int:
        return int(os.path.getsize(self.path))
