"""A static wind-tunnel campaign: the CSV format of docs/identification.md, read and checked.

One row per measurement, SI units, body axes as the FMU's: ``airspeed`` (m/s), ``alpha_deg``,
``beta_deg`` (the air velocity in body axes is ``u = V cos(alpha) cos(beta), v = V sin(beta),
w = V sin(alpha) cos(beta)``, the FMU's own ``alpha``, ``beta``), ``omega1``, ``omega2`` (rad/s),
``delta1``, ``delta2`` (rad), and the measured ``F_x, F_y, F_z`` (N, aerodynamic + propulsive, no
gravity) and ``M_x, M_y, M_z`` (N.m about the centre of mass).  Lines starting with ``#`` are
comments; other columns are ignored.  Zero airspeed (static thrust) is allowed.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import bounds
from .catalog import IdentificationError
from .regressors import Flow

CONDITIONS: tuple[str, ...] = ("airspeed", "alpha_deg", "beta_deg", "omega1", "omega2", "delta1", "delta2")
WRENCH: tuple[str, ...] = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")
COLUMNS: tuple[str, ...] = CONDITIONS + WRENCH
MAX_AIRSPEED = bounds.SPEED.limit   # m/s: the FMU's wind limit; far beyond it the incompressible model means nothing


@dataclass(frozen=True)
class Campaign:
    """The rows of a campaign: conditions (N, 7) and the measured wrench (N, 6)."""

    source: str
    conditions: np.ndarray
    wrench: np.ndarray
    lines: np.ndarray       # the file's line number of each row (for messages)

    @property
    def n(self) -> int:
        return int(self.wrench.shape[0])

    def column(self, name: str) -> np.ndarray:
        return self.conditions[:, CONDITIONS.index(name)]

    def air_velocity(self) -> np.ndarray:
        return air_velocity(self.conditions)

    def flow(self) -> Flow:
        c = self.conditions
        return Flow(self.air_velocity(), np.zeros((self.n, 3)), c[:, 3:5].copy(), c[:, 5:7].copy())


def air_velocity(conditions: np.ndarray) -> np.ndarray:
    """(N, 3) body-axis air velocity of conditions (N, 7): u = V cos(alpha) cos(beta), v = V sin(beta),
    w = V sin(alpha) cos(beta)."""
    V = conditions[:, 0]
    a, b = np.radians(conditions[:, 1]), np.radians(conditions[:, 2])
    return np.stack([V * np.cos(a) * np.cos(b), V * np.sin(b), V * np.sin(a) * np.cos(b)], axis=1)


def from_arrays(conditions: np.ndarray, wrench: np.ndarray, source: str = "<arrays>") -> Campaign:
    conditions = np.asarray(conditions, dtype=float)
    wrench = np.asarray(wrench, dtype=float)
    n = conditions.shape[0]
    if conditions.shape != (n, len(CONDITIONS)) or wrench.shape != (n, len(WRENCH)):
        raise IdentificationError(f"{source}: conditions must be (N, {len(CONDITIONS)}) and the wrench (N, 6), got "
                                  f"{conditions.shape} and {wrench.shape}")
    camp = Campaign(source, conditions, wrench, np.arange(2, n + 2))
    _check(camp)
    return camp


def _check(camp: Campaign) -> None:
    if camp.n == 0:
        raise IdentificationError(f"{camp.source}: no measurement rows")
    values = np.hstack([camp.conditions, camp.wrench])
    for k, j in np.argwhere(~np.isfinite(values))[:1]:
        raise IdentificationError(f"{camp.source}: line {camp.lines[k]}: {COLUMNS[j]} = {values[k, j]!r} is not finite")
    V = camp.column("airspeed")
    for k in np.nonzero(~(V >= 0.0) | (V > MAX_AIRSPEED))[0][:1]:
        raise IdentificationError(f"{camp.source}: line {camp.lines[k]}: airspeed = {V[k]:g} m/s must be in "
                                  f"[0, {MAX_AIRSPEED:g}]")
    out = np.stack([bounds.beyond(values[:, j], bounds.CAMPAIGN[c]) if c in bounds.CAMPAIGN
                    else np.zeros(camp.n, dtype=bool) for j, c in enumerate(COLUMNS)], axis=1)
    for k, j in np.argwhere(out)[:1]:       # the first row beyond a bound, its first such column
        c = COLUMNS[j]
        raise IdentificationError(f"{camp.source}: line {camp.lines[k]}: "
                                  f"{bounds.describe(c, float(values[k, j]), bounds.CAMPAIGN[c])}")


def write_csv(camp_conditions: np.ndarray, wrench: np.ndarray, header: str = "") -> str:
    """The CSV text of a campaign (shortest round-trip numbers), with ``header`` as # comment lines."""
    buf = io.StringIO()
    for line in header.splitlines():
        buf.write(f"# {line}\n" if line else "#\n")
    buf.write(",".join(COLUMNS) + "\n")
    for row in np.hstack([camp_conditions, wrench]):
        buf.write(",".join(repr(float(x)) for x in row) + "\n")
    return buf.getvalue()


def _fields(line: str) -> list[str]:
    """The fields of one line (a quoted field does not run on into the next line: line numbers stay true)."""
    return next(csv.reader([line]), [])


def read(path: str | Path) -> Campaign:
    """Read and check a campaign CSV; IdentificationError names the file, line and column of a problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise IdentificationError(f"cannot read {str(p)!r}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise IdentificationError(f"{str(p)!r} is not a text (UTF-8) CSV file: byte {e.start} is "
                                  f"0x{e.object[e.start]:02x}") from None
    src = str(p)
    numbered = [(i + 1, line) for i, line in enumerate(text.splitlines())
                if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise IdentificationError(f"{src}: the file is empty: no header and no rows")
    header = [h.strip() for h in _fields(numbered[0][1])]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise IdentificationError(f"{src}: line {numbered[0][0]}: missing column(s) {', '.join(missing)} (a campaign "
                                  f"needs {', '.join(COLUMNS)}; docs/identification.md)")
    dup = sorted({h for h in header if header.count(h) > 1 and h in COLUMNS})
    if dup:
        raise IdentificationError(f"{src}: line {numbered[0][0]}: column(s) {', '.join(dup)} appear more than once")
    if len(numbered) == 1:
        raise IdentificationError(f"{src}: the file has a header but no measurement rows")
    idx = [header.index(c) for c in COLUMNS]
    rows, lines = [], []
    for lineno, line in numbered[1:]:
        rec = _fields(line)
        if len(rec) != len(header):
            raise IdentificationError(f"{src}: line {lineno} has {len(rec)} fields, the header has {len(header)}")
        vals = []
        for c, k in zip(COLUMNS, idx):
            try:
                x = float(rec[k])
            except ValueError:
                raise IdentificationError(f"{src}: line {lineno}, column {c!r}: {rec[k].strip()[:40]!r} is not a "
                                          "number") from None
            if not math.isfinite(x):
                raise IdentificationError(f"{src}: line {lineno}, column {c!r}: {x!r} is not finite")
            vals.append(x)
        rows.append(vals)
        lines.append(lineno)
    a = np.array(rows)
    camp = Campaign(src, a[:, :len(CONDITIONS)], a[:, len(CONDITIONS):], np.array(lines))
    _check(camp)
    return camp
