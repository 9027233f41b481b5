"""A flight's CSV (a result of this project: FMPy's layout, one header row of quoted column names, one
row of numbers per sample) read into columns, with errors that say what is wrong and where: the
file, the line, the column, the value.  ``simulation.read_result`` reads the same files for the rest
of the project; its errors are numpy's and FMPy's (``list index out of range``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .catalog import IdentificationError


def _fields(line: str) -> list[str]:
    return line.split(",") if '"' not in line else next(csv.reader([line]), [])


def read_columns(path: str | Path) -> dict[str, np.ndarray]:
    """{column name: float array} of a CSV with a header row; blank lines are skipped."""
    p = Path(path)
    src = repr(str(p))
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise IdentificationError(f"cannot read the CSV {src}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise IdentificationError(f"{src} is not a text (UTF-8) CSV file: byte {e.start} is "
                                  f"0x{e.object[e.start]:02x}") from None
    numbered = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip()]
    if not numbered:
        raise IdentificationError(f"{src}: the file is empty (no header, no rows)")
    names = [h.strip().strip('"').strip() for h in _fields(numbered[0][1])]
    if "" in names:
        raise IdentificationError(f"{src}: line {numbered[0][0]}: the header has an empty column name (column "
                                  f"{names.index('') + 1})")
    dup = sorted({h for h in names if names.count(h) > 1})
    if dup:
        raise IdentificationError(f"{src}: line {numbered[0][0]}: column(s) {', '.join(dup)} appear more than once")
    if len(numbered) == 1:
        raise IdentificationError(f"{src}: the file has a header but no data rows")
    k = len(names)
    rows: list[list[float]] = []
    for lineno, line in numbered[1:]:
        rec = _fields(line)
        if len(rec) != k:
            raise IdentificationError(f"{src}: line {lineno} has {len(rec)} fields, the header has {k}")
        try:
            rows.append([float(c) for c in rec])
        except ValueError:
            j = next(j for j, c in enumerate(rec) if not _is_number(c))
            raise IdentificationError(f"{src}: line {lineno}, column {names[j]!r}: {rec[j].strip()[:40]!r} is not a "
                                      "number") from None
    a = np.array(rows, dtype=float)
    return {h: a[:, j].copy() for j, h in enumerate(names)}


def _is_number(c: str) -> bool:
    try:
        float(c)
    except ValueError:
        return False
    return True
