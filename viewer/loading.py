"""Loading trajectories (FMPy CSV, structured .npy, or a real flight log: ArduPilot .bin, PX4 .ulg)
and trim envelopes, with clear errors.

A flight log is recognised by its first bytes and read by tailsitter_fmu.logs (docs/logs.md) into the
same columns as a result CSV: its time is the autopilot's clock since boot (an ArduPilot SITL log then
shares the SITL bridge's timeline), its flight modes become phases.

The same functions serve the command line (a path) and the browser upload (bytes): every problem
is raised as :class:`LoadError` whose message says what is wrong and where, never a traceback.
"""

from __future__ import annotations

import csv
import io
import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

REQUIRED = ("time", "pos_n", "pos_e", "pos_d", "quat_w", "quat_x", "quat_y", "quat_z")
ENVELOPE_REQUIRED = ("theta_deg", "airspeed", "omega", "delta_deg")
NPY_MAGIC = b"\x93NUMPY"
MAX_BYTES = 512 * 1024 * 1024


class LoadError(ValueError):
    """A file that cannot be shown; the message names the file and the problem."""


@dataclass
class Trajectory:
    """A recorded flight: ``time`` plus every recorded column (float arrays of equal length)."""

    name: str
    columns: dict[str, FloatArray]

    @property
    def time(self) -> FloatArray:
        return self.columns["time"]

    @property
    def n(self) -> int:
        return int(self.time.shape[0])

    @property
    def t0(self) -> float:
        return float(self.time[0])

    @property
    def t1(self) -> float:
        return float(self.time[-1])

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)

    def __getitem__(self, name: str) -> FloatArray:
        return self.columns[name]

    def positions_ned(self) -> FloatArray:
        return np.stack([self["pos_n"], self["pos_e"], self["pos_d"]], axis=-1)

    def quaternions(self) -> FloatArray:
        return np.stack([self["quat_w"], self["quat_x"], self["quat_y"], self["quat_z"]], axis=-1)

    def index_at(self, t: float) -> int:
        """Index of the last sample at or before ``t`` (clamped to the record)."""
        i = int(np.searchsorted(self.time, t, side="right")) - 1
        return min(max(i, 0), self.n - 1)

    def value_at(self, name: str, t: float) -> float:
        """Linear interpolation of one column at time ``t`` (nan if the column is absent)."""
        if name not in self.columns:
            return math.nan
        return float(np.interp(t, self.time, self.columns[name]))


@dataclass
class Envelope:
    """Trim points: one row per point, numeric columns plus a ``branch`` label per row."""

    name: str
    columns: dict[str, FloatArray]
    branch: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.columns["theta_deg"].shape[0])

    def has(self, name: str) -> bool:
        return name in self.columns

    def __getitem__(self, name: str) -> FloatArray:
        return self.columns[name]

    def branches(self) -> list[str]:
        out: list[str] = []
        for b in self.branch:
            if b not in out:
                out.append(b)
        return out

    def label(self, i: int) -> str:
        th = self["theta_deg"][i]
        v = self["airspeed"][i]
        return f"#{i}: theta {th:.1f} deg, V {v:.2f} m/s, branch {self.branch[i]}"


# --- reading -------------------------------------------------------------------------------------

def _read(path: str | Path) -> bytes:
    p = Path(path)
    try:
        if p.is_dir():
            raise LoadError(f"{str(p)!r} is a directory, not a file")
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise LoadError(f"{str(p)!r} is {size / 1e6:.0f} MB, larger than the {MAX_BYTES // 2**20} MB limit")
        return p.read_bytes()
    except FileNotFoundError:
        raise LoadError(f"{str(p)!r} does not exist") from None
    except OSError as e:
        raise LoadError(f"cannot read {str(p)!r}: {e.strerror}") from None


def _decode_text(data: bytes, name: str) -> str:
    if b"\x00" in data[:65536]:
        raise LoadError(f"{name}: this is a binary file, not a CSV (expected FMPy's CSV with a header line "
                        f"\"time\",\"pos_n\",..., a structured .npy array, an ArduPilot .bin or a PX4 .ulg log)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise LoadError(f"{name}: not a text file (invalid UTF-8 at byte {e.start}); expected a CSV "
                        f"with a header line") from None


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _parse_csv(text: str, name: str, text_columns: tuple[str, ...] = (),
               check_header: Callable[[dict[str, FloatArray]], None] | None = None,
               ) -> tuple[dict[str, FloatArray], dict[str, list[str]]]:
    """Parse a CSV with one header line into float columns (``text_columns`` are kept as strings)."""
    if not text.strip():
        raise LoadError(f"{name}: the file is empty")
    try:
        reader = csv.reader(io.StringIO(text))
        rows = [r for r in reader]
    except csv.Error as e:
        raise LoadError(f"{name}: not a valid CSV file ({e})") from None
    # keep the line number (1-based) of each non-blank row
    numbered = [(i + 1, r) for i, r in enumerate(rows) if r and any(c.strip() for c in r)]
    if not numbered:
        raise LoadError(f"{name}: the file is empty")
    _, header = numbered[0]
    names = [h.strip().strip('"').strip() for h in header]
    if len(names) < 2:
        raise LoadError(f"{name}: not a CSV table (the first line has a single field {names[0][:40]!r}; "
                        f"expected comma-separated column names)")
    if all(_is_number(h) for h in names if h):
        raise LoadError(f"{name}: the first line holds numbers, not column names; a header line "
                        f"(\"time\",\"pos_n\",...) is required")
    if any(not h for h in names):
        raise LoadError(f"{name}: the header has an empty column name (column {names.index('') + 1})")
    dup = sorted({h for h in names if names.count(h) > 1})
    if dup:
        raise LoadError(f"{name}: duplicate column name(s) in the header: {', '.join(dup)}")
    if check_header is not None:  # a foreign file is reported by its columns, before its rows
        check_header({h: np.zeros(0) for h in names})
    body = numbered[1:]
    if not body:
        raise LoadError(f"{name}: the file has a header but no data rows")
    k = len(names)
    num: dict[str, list[float]] = {h: [] for h in names if h not in text_columns}
    txt: dict[str, list[str]] = {h: [] for h in names if h in text_columns}
    for line, r in body:
        if len(r) != k:
            raise LoadError(f"{name}: line {line} has {len(r)} fields, the header has {k}")
        for h, cell in zip(names, r):
            c = cell.strip()
            if h in txt:
                txt[h].append(c.strip('"'))
                continue
            try:
                num[h].append(float(c))
            except ValueError:
                raise LoadError(f"{name}: line {line}, column {h!r}: {c[:40]!r} is not a number") from None
    return {h: np.asarray(v, dtype=np.float64) for h, v in num.items()}, txt


def _from_npy(data: bytes, name: str) -> dict[str, FloatArray]:
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except Exception as e:  # numpy raises several types for corrupt headers
        raise LoadError(f"{name}: a corrupt .npy file ({e})") from None
    if arr.dtype.names is None:
        raise LoadError(f"{name}: a .npy trajectory must be a structured array with named fields "
                        f"(FMPy's simulate_fmu result); this one is a plain {arr.dtype} array of shape {arr.shape}")
    arr = np.atleast_1d(arr)
    if arr.ndim != 1:
        raise LoadError(f"{name}: a .npy trajectory must be one-dimensional, got shape {arr.shape}")
    out: dict[str, FloatArray] = {}
    for f in arr.dtype.names:
        try:
            out[f] = np.asarray(arr[f], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            continue  # non-numeric field: not shown
    if arr.shape[0] == 0:
        raise LoadError(f"{name}: the .npy array holds no samples")
    return out


def _check_trajectory_columns(cols: dict[str, FloatArray], name: str) -> None:
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        hint = ""
        if all(c in cols for c in ENVELOPE_REQUIRED):
            hint = " This looks like a trim envelope: load it with --envelope or the envelope upload button."
        elif len(missing) == len(REQUIRED):
            hint = f" It has columns {', '.join(list(cols)[:8])}{'...' if len(cols) > 8 else ''}: not a tail-sitter trajectory."
        raise LoadError(f"{name}: missing required column(s) {', '.join(missing)} "
                        f"(a trajectory needs {', '.join(REQUIRED)}).{hint}")


def _check_trajectory(cols: dict[str, FloatArray], name: str) -> Trajectory:
    _check_trajectory_columns(cols, name)
    t = cols["time"]
    for c in REQUIRED:
        bad = np.flatnonzero(~np.isfinite(cols[c]))
        if bad.size:
            i = int(bad[0])
            raise LoadError(f"{name}: column {c!r} has {bad.size} non-finite value(s) (NaN/inf), first at data row "
                            f"{i + 1} (line {i + 2}, time {t[i]:.6g}); the simulation probably diverged")
    d = np.diff(t)
    if d.size and np.any(d < 0):
        i = int(np.flatnonzero(d < 0)[0])
        raise LoadError(f"{name}: time goes backwards at data row {i + 2} ({t[i]:.6g} -> {t[i + 1]:.6g})")
    qn = np.sqrt(cols["quat_w"] ** 2 + cols["quat_x"] ** 2 + cols["quat_y"] ** 2 + cols["quat_z"] ** 2)
    if np.any(qn < 1e-6):
        i = int(np.flatnonzero(qn < 1e-6)[0])
        raise LoadError(f"{name}: the attitude quaternion is zero at data row {i + 1} (time {t[i]:.6g})")
    return Trajectory(name=name, columns=cols)


def trajectory_from_array(arr: np.ndarray, name: str) -> Trajectory:
    """A structured array (FMPy's result layout, a scenario's rows) as a checked :class:`Trajectory`."""
    if arr.dtype.names is None:
        raise LoadError(f"{name}: a trajectory array must be structured (named fields), got {arr.dtype}")
    arr = np.atleast_1d(arr)
    if arr.shape[0] == 0:
        raise LoadError(f"{name}: the array holds no samples")
    cols = {f: np.asarray(arr[f], dtype=np.float64).reshape(-1) for f in arr.dtype.names
            if np.issubdtype(arr.dtype[f], np.number)}
    return _check_trajectory(cols, name)


def _from_log(path: str | Path, name: str) -> Trajectory:
    from tailsitter_fmu.logs import LogError, read_log

    try:
        cols = read_log(path)
    except LogError as e:
        raise LoadError(str(e).replace(str(path), name)) from None
    return _check_trajectory(cols, name)


def _log_bytes(data: bytes, name: str) -> Trajectory:
    """A flight log uploaded as bytes: its readers need a file, so it goes through a private temp file."""
    with tempfile.TemporaryDirectory(prefix="viewer-log-") as d:
        tmp = Path(d) / "flight.log"
        tmp.write_bytes(data)
        return _from_log(tmp, name)


def parse_trajectory(data: bytes, name: str) -> Trajectory:
    """Parse trajectory bytes (FMPy CSV, structured .npy, ArduPilot .bin or PX4 .ulg) into a
    :class:`Trajectory`."""
    from tailsitter_fmu.logs import log_kind

    if len(data) == 0:
        raise LoadError(f"{name}: the file is empty")
    if log_kind(data[:8]) is not None:
        return _log_bytes(data, name)
    if data.startswith(NPY_MAGIC):
        return _check_trajectory(_from_npy(data, name), name)
    cols, _ = _parse_csv(_decode_text(data, name), name,
                         check_header=lambda c: _check_trajectory_columns(c, name))
    return _check_trajectory(cols, name)


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a trajectory file from disk (a flight log straight from its file)."""
    from tailsitter_fmu.logs import log_kind

    p = Path(path)
    try:
        with p.open("rb") as f:
            head = f.read(8)
    except OSError:
        head = b""   # _read names the problem
    if log_kind(head) is not None:
        _read_size_check(p)
        return _from_log(p, p.name)
    return parse_trajectory(_read(path), p.name)


def _read_size_check(p: Path) -> None:
    size = p.stat().st_size
    if size > MAX_BYTES:
        raise LoadError(f"{str(p)!r} is {size / 1e6:.0f} MB, larger than the {MAX_BYTES // 2**20} MB limit")


def _check_envelope_columns(cols: dict[str, FloatArray], name: str) -> None:
    missing = [c for c in ENVELOPE_REQUIRED if c not in cols]
    if missing:
        hint = " This looks like a trajectory: pass it as the RESULT file." if "pos_n" in cols else ""
        raise LoadError(f"{name}: missing envelope column(s) {', '.join(missing)} "
                        f"(an envelope needs {', '.join(ENVELOPE_REQUIRED)}).{hint}")


def parse_envelope(data: bytes, name: str) -> Envelope:
    """Parse a trim-envelope CSV as written by ``python -m tailsitter_fmu trim``.

    The project's own reader (tailsitter_fmu.envelope_plot.load_envelope_csv) validates the file when
    it is available; otherwise a tolerant reader here needs theta_deg, airspeed, omega, delta_deg.
    """
    if len(data) == 0:
        raise LoadError(f"{name}: the file is empty")
    if data.startswith(NPY_MAGIC):
        raise LoadError(f"{name}: an envelope must be a CSV file, this is a .npy array")
    text = _decode_text(data, name)
    first = text.lstrip().splitlines()[0] if text.strip() else ""
    if "pos_n" in first and "theta_deg" not in first:
        raise LoadError(f"{name}: this is a trajectory, not a trim envelope: pass it as the RESULT file")
    try:
        from tailsitter_fmu.envelope_plot import EnvelopeFileError, load_envelope_csv
    except ImportError:
        return _parse_envelope_tolerant(text, name)
    with tempfile.TemporaryDirectory(prefix="viewer-envelope-") as d:
        tmp = Path(d) / "envelope.csv"
        tmp.write_bytes(data)
        try:
            e = load_envelope_csv(tmp)
        except EnvelopeFileError as err:
            msg = str(err).replace(repr(str(tmp)), repr(name)).replace(str(tmp), name)
            raise LoadError(msg) from None
    n = len(e)
    cols = {"theta_deg": np.asarray(e.alpha_deg, dtype=np.float64),  # level flight, no wind: theta = alpha
            "alpha_deg": np.asarray(e.alpha_deg, dtype=np.float64),
            "airspeed": np.asarray(e.airspeed, dtype=np.float64), "omega": np.asarray(e.omega, dtype=np.float64),
            "delta_deg": np.asarray(e.delta_deg, dtype=np.float64), "thrust": np.asarray(e.thrust, dtype=np.float64),
            "within_limits": np.asarray(e.within_limits, dtype=np.float64)}
    branch = [str(int(b)) for b in e.branch]
    order = np.lexsort((cols["theta_deg"], np.array([int(b) for b in branch])))
    if n == 0:
        raise LoadError(f"{name}: the envelope holds no trim point")
    return Envelope(name=name, columns={k: v[order] for k, v in cols.items()}, branch=[branch[i] for i in order])


def _parse_envelope_tolerant(text: str, name: str) -> Envelope:
    cols, txt = _parse_csv(text, name, text_columns=("branch",), check_header=lambda c: _check_envelope_columns(c, name))
    n = cols["theta_deg"].shape[0]
    keep = np.ones(n, dtype=bool)
    for c in ENVELOPE_REQUIRED:
        keep &= np.isfinite(cols[c])
    if not keep.any():
        raise LoadError(f"{name}: no envelope row has finite theta_deg, airspeed, omega and delta_deg")
    branch = txt.get("branch", ["0"] * n)
    branch = [b if b else "0" for b in branch]
    # normalise numeric branch labels ("1.0" -> "1")
    branch = [str(int(float(b))) if _is_number(b) and float(b).is_integer() else b for b in branch]
    order = np.lexsort((cols["theta_deg"], np.array([branch.index(b) for b in branch])))
    order = order[keep[order]]
    return Envelope(name=name, columns={k: v[order] for k, v in cols.items()}, branch=[branch[i] for i in order])


def load_envelope(path: str | Path) -> Envelope:
    """Read a trim envelope from disk."""
    return parse_envelope(_read(path), Path(path).name)
