"""Running a study: in-process, on a local Dask cluster, or on an existing Dask scheduler.

The study (``study.py``) does not change with where it runs.  Each run is one Dask task
(``execute``) that gets a small ``Task`` and a handle on the FMU bytes, which are sent once per
worker (``client.scatter(..., broadcast=True)``); a worker extracts an FMU once (a process-wide
cache keyed by the FMU's sha256) and reuses it for all its runs.

Results directory::

    runs.jsonl     the journal: one header line, then one JSON line per finished run, appended and
                   fsync'd as runs complete; a study started again in the same directory resumes
                   from it (finished runs are not redone; a torn last line is dropped)
    results.csv    every run of the plan: id, varied values, figures, status, error (atomic)
    results.parquet  the same, if pyarrow is importable
    summary.png    the success rate with its interval; Monte Carlo: rate and figures against each
                   varied quantity; heat maps (2-D grids), lines (1-D grids)
    runs/<id>.csv  with keep_trajectories (fmu and scenario kinds): each run's trajectory in FMPy's
                   CSV layout, for ``tailsitter-viewer``; a sitl study keeps every failed flight's CSV and
                   the autopilot's log (runs/<id>.csv, runs/<id>.bin or PX4's .ulg), and every flight's with
                   keep_trajectories
    campaign.md, campaign.png  a sitl study's summary (studies/sitl_report.py)
"""

from __future__ import annotations

import atexit
import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..files import OutputPathError, atomic_open, check_writable, try_lock
from .errors import RunFailed
from .kinds import KINDS
from .study import Study, Task

JOURNAL = "runs.jsonl"
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
SUMMARY_PNG = "summary.png"
RUNS_DIR = "runs"
OWN_FILES = (JOURNAL, RESULTS_CSV, RESULTS_PARQUET, SUMMARY_PNG, RUNS_DIR)
JOURNAL_MAGIC = "tailsitter-sweep"
JOURNAL_VERSION = 1
STATUSES = ("ok", "failed", "pending")


class SweepError(RuntimeError):
    """The sweep cannot start (results directory of another study, locked, no scheduler, no FMU)."""


class SweepInterrupted(KeyboardInterrupt):
    """Interrupted (Ctrl-C); everything finished so far is in the journal."""

    def __init__(self, done: int, total: int, journal: Path):
        self.done, self.total, self.journal = done, total, journal
        super().__init__(f"interrupted: {done} of {total} runs are journaled in {journal}")


# --- the FMU on the workers -------------------------------------------------------------------------

@dataclass(frozen=True)
class FmuBlob:
    """The FMU's bytes and their sha256 (sent once per worker by ``client.scatter``)."""

    sha256: str
    data: bytes = field(repr=False)
    name: str = "TailSitter.fmu"
    controller: "FmuBlob | None" = None   # the controller FMU, for runs that fly through it

    @classmethod
    def from_path(cls, path: str | Path) -> "FmuBlob":
        p = Path(path)
        try:
            data = p.read_bytes()
        except OSError as e:
            raise SweepError(f"cannot read the FMU {str(p)!r}: {e.strerror}") from None
        return cls(hashlib.sha256(data).hexdigest(), data, p.name)


_CACHE: dict[str, Any] = {}  # sha256 -> Unpacked, per process
_EXTRACTIONS = 0  # how many FMUs this process has extracted (the tests check <= 1 per worker)
_TMPDIRS: list[str] = []


def _cleanup() -> None:
    for u in _CACHE.values():
        u.close()
    _CACHE.clear()
    for d in _TMPDIRS:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup)


def worker_fmu(blob: FmuBlob, count: bool = True):
    """The extracted FMU of ``blob`` in this process: extracted on first use, then reused (``count``:
    in the extraction count the records carry, that of the plant)."""
    global _EXTRACTIONS
    u = _CACHE.get(blob.sha256)
    if u is None:
        from ..simulation import unpack

        d = tempfile.mkdtemp(prefix="tailsitter-sweep-")
        _TMPDIRS.append(d)
        path = Path(d) / blob.name
        path.write_bytes(blob.data)  # kept: the controller's linearisation cache hashes it
        u = unpack(path)
        _CACHE[blob.sha256] = u
        _EXTRACTIONS += 1 if count else 0
    return u


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local-{os.getpid()}"


# --- one run -------------------------------------------------------------------------------------------

@dataclass
class RunRecord:
    """The outcome of one run, as journaled and tabulated."""

    id: str
    index: int
    status: str  # ok | failed | pending
    values: dict[str, float]
    figures: dict[str, float | None] = field(default_factory=dict)
    error: str | None = None
    worker: str = ""
    pid: int = 0
    extractions: int = 0
    elapsed: float = 0.0
    note: str | None = None  # a kind's line of text about the run (a sitl flight: how it crashed)

    def to_json(self) -> str:
        d = {"id": self.id, "index": self.index, "status": self.status, "values": self.values,
             "figures": self.figures, "error": self.error, "worker": self.worker, "pid": self.pid,
             "extractions": self.extractions, "elapsed_s": self.elapsed}
        if self.note is not None:
            d["note"] = self.note
        return json.dumps(d, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict) -> "RunRecord":
        return cls(id=d["id"], index=int(d["index"]), status=d["status"], values=dict(d["values"]),
                   figures=dict(d.get("figures") or {}), error=d.get("error"), worker=d.get("worker", ""),
                   pid=int(d.get("pid", 0)), extractions=int(d.get("extractions", 0)),
                   elapsed=float(d.get("elapsed_s", 0.0)), note=d.get("note"))


def _finite_or_none(x: Any) -> float | None:
    try:
        f = float(x)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def execute(task: Task, blob: FmuBlob | None = None) -> dict:
    """Run one task (on a worker or in-process).  Never raises: a failure is a record.

    Returns the record's fields plus ``trajectory`` (a structured array) when it was asked for.
    """
    t0 = time.perf_counter()
    impl = KINDS[task.kind]
    out: dict[str, Any] = {"id": task.id, "index": task.index, "figures": {f: None for f in task.figures},
                           "error": None, "trajectory": None, "note": None, "files": {}}
    try:
        fmu = worker_fmu(blob) if impl.needs_fmu else None
        if blob is not None and blob.controller is not None and impl.needs_controller(task.spec):
            res = impl.evaluate(task, fmu, worker_fmu(blob.controller, count=False))
        else:
            res = impl.evaluate(task, fmu)
        out["note"], out["files"] = res.note, dict(res.files)
        figs = {f: res.figures.get(f, float("nan")) for f in task.figures}
        missing = [f for f in task.figures if f not in res.figures]
        bad = [f for f, v in figs.items() if not (isinstance(v, float) and math.isfinite(v))
               and not (f in impl.optional_figures and (v is None or (isinstance(v, float) and math.isnan(v))))]
        out["figures"] = {f: _finite_or_none(v) for f, v in figs.items()}
        if missing:
            raise RunFailed(f"figure(s) {', '.join(missing)} not reported by the {task.kind} computation")
        if bad:
            why = "; ".join(f"{f} = {figs[f]!r}" + (f" ({res.reasons[f]})" if f in res.reasons else "") for f in bad)
            raise RunFailed(f"non-finite figure: {why}")
        out["status"] = "ok"
        out["trajectory"] = res.trajectory
    except Exception as e:  # noqa: BLE001 - every failure of a run is recorded with its message
        out["status"] = "failed"
        out["files"] = dict(getattr(e, "files", None) or out.get("files") or {})
        out["error"] = str(e) if isinstance(e, RunFailed) else f"{type(e).__name__}: {e}"
    out.update(worker=_worker_name(), pid=os.getpid(), extractions=_EXTRACTIONS,
               elapsed=time.perf_counter() - t0)
    return out


def study_blob(study: Study, fmu: str | Path | None = None,
               controller_fmu: str | Path | None = None) -> FmuBlob | None:
    """The FMU(s) a study's runs need: the plant, and the controller FMU when they fly through it."""
    impl = study.kind_impl
    if not impl.needs_fmu:
        return None
    blob = FmuBlob.from_path(fmu if fmu is not None else default_fmu())
    if impl.needs_controller(study.computation):
        if controller_fmu is None:
            from ..fmu import FMUNotFound, controller_for

            try:
                controller_fmu = controller_for(fmu)
            except FMUNotFound as e:
                raise SweepError(str(e)) from None
        blob = dataclasses.replace(blob, controller=FmuBlob.from_path(controller_fmu))
    return blob


def run_serial(study: Study, fmu: str | Path | None = None, runs: Sequence | None = None,
               controller_fmu: str | Path | None = None) -> list[RunRecord]:
    """Every run (or ``runs``) of ``study`` in this process, in plan order; no files written."""
    study.validate()
    plan = study.plan() if runs is None else list(runs)
    blob = study_blob(study, fmu, controller_fmu)
    values = {r.id: r.values for r in plan}
    return [_record(execute(t, blob), values[t.id]) for t in study.tasks(plan)]


def _record(d: dict, values: dict[str, float]) -> RunRecord:
    return RunRecord(id=d["id"], index=d["index"], status=d["status"], values=values, figures=d["figures"],
                     error=d["error"], worker=d["worker"], pid=d["pid"], extractions=d["extractions"],
                     elapsed=d["elapsed"], note=d.get("note"))


def default_fmu(name: str = "TailSitter") -> Path:
    """The library's default FMU (``tailsitter_fmu.fmu.default_fmu``), failures as SweepError."""
    from ..fmu import FMUNotFound, default_fmu as dflt

    try:
        return dflt(name)
    except FMUNotFound as e:
        raise SweepError(str(e)) from None


# --- the journal -----------------------------------------------------------------------------------------

class Journal:
    """Append-only JSON lines, fsync'd per record, locked against a second writer."""

    def __init__(self, path: Path, records: dict[str, RunRecord], fh):
        self.path, self.records, self._fh = path, records, fh

    @classmethod
    def open(cls, out_dir: Path, header: dict, resume: bool | None) -> "Journal":
        path = out_dir / JOURNAL
        exists = path.exists()
        if resume is True and not exists:
            raise SweepError(f"nothing to resume: {str(path)!r} does not exist")
        fh = open(path, "a+b")
        if not try_lock(fh):
            fh.close()
            raise SweepError(f"another sweep is writing to {str(out_dir)!r} (its journal is locked)") from None
        try:
            fh.seek(0)
            raw = fh.read()
            records: dict[str, RunRecord] = {}
            if raw:
                records = cls._parse(path, raw, header, fh)
            else:
                fh.write((json.dumps(header) + "\n").encode())
                fh.flush()
                os.fsync(fh.fileno())
        except BaseException:
            fh.close()
            raise
        return cls(path, records, fh)

    @staticmethod
    def _parse(path: Path, raw: bytes, header: dict, fh) -> dict[str, RunRecord]:
        lines = raw.split(b"\n")
        complete = raw.endswith(b"\n")
        if not complete:  # a torn last write (crash mid-line): drop it
            keep = len(raw) - len(lines[-1])
            fh.truncate(keep)
            fh.flush()
            os.fsync(fh.fileno())
            lines = lines[:-1]
        lines = [ln for ln in lines if ln.strip()]
        if not lines:
            fh.write((json.dumps(header) + "\n").encode())
            fh.flush()
            return {}
        try:
            head = json.loads(lines[0])
        except ValueError:
            head = None
        if not isinstance(head, dict) or head.get("journal") != JOURNAL_MAGIC:
            raise SweepError(f"{str(path)!r} is not a sweep journal")
        if head.get("fingerprint") != header["fingerprint"]:
            raise SweepError(f"{str(path.parent)!r} holds runs of a different study or FMU (study "
                             f"{head.get('study')!r}, fingerprint {head.get('fingerprint')} != "
                             f"{header['fingerprint']}): the kind, computation, fixed parameters, figures or "
                             "FMU changed; use another --out")
        records: dict[str, RunRecord] = {}
        for i, ln in enumerate(lines[1:], start=2):
            try:
                rec = RunRecord.from_dict(json.loads(ln))
            except (ValueError, KeyError, TypeError) as e:
                raise SweepError(f"{path}:{i}: unreadable journal line ({e})") from None
            records[rec.id] = rec  # a later line (a retried run) supersedes an earlier one
        return records

    def append(self, rec: RunRecord) -> None:
        self._fh.write((rec.to_json() + "\n").encode())
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.records[rec.id] = rec

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def journal_records(out_dir: str | Path) -> list[RunRecord]:
    """Every record line of a results directory's journal, in the order written (duplicates kept)."""
    lines = (Path(out_dir) / JOURNAL).read_text(encoding="utf-8").splitlines()
    out = []
    for ln in lines[1:]:
        try:
            out.append(RunRecord.from_dict(json.loads(ln)))
        except ValueError:
            continue
    return out


# --- execution back ends ---------------------------------------------------------------------------------

def _run_inprocess(tasks: Sequence[Task], blob: FmuBlob | None) -> Iterator[dict]:
    for t in tasks:
        yield execute(t, blob)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int = 2, client: Any = None,
                connect_timeout: float = 15.0) -> Iterator[Any]:
    """A Dask client: ``client`` as given, one connected to ``scheduler``, or a new LocalCluster."""
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            c = Client(scheduler, timeout=f"{connect_timeout}s")
        except (OSError, TimeoutError) as e:
            raise SweepError(f"cannot connect to the Dask scheduler {scheduler!r}: {e}") from None
        try:
            yield c
        finally:
            c.close()
        return
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def _ensure_package(client: Any, log: Callable[[str], None]) -> None:
    """Upload this package (zipped) to workers that cannot import it (a foreign cluster)."""

    def probe() -> bool:
        try:
            import tailsitter_fmu.studies.sweep  # noqa: F401
        except ImportError:
            return False
        return True

    ok = client.run(probe)
    if all(ok.values()):
        return
    import zipfile

    pkg = Path(__file__).resolve().parent
    tmp = Path(tempfile.mkdtemp(prefix="tailsitter-pkg-"))
    try:
        z = tmp / "tailsitter_fmu.zip"
        with zipfile.ZipFile(z, "w") as zf:
            for f in sorted(pkg.rglob("*")):
                if f.is_file() and "__pycache__" not in f.parts:
                    zf.write(f, Path("tailsitter_fmu") / f.relative_to(pkg))
        missing = [w for w, v in ok.items() if not v]
        log(f"uploading tailsitter_fmu to {len(missing)} worker(s) that cannot import it")
        client.upload_file(str(z))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run_dask(client: Any, tasks: Sequence[Task], blob: FmuBlob | None, fingerprint: str,
              log: Callable[[str], None]) -> Iterator[dict]:
    from distributed import as_completed

    _ensure_package(client, log)
    handle = client.scatter(blob, broadcast=True) if blob is not None else None
    nthreads = max(1, sum(client.nthreads().values()))
    window = max(64, 8 * nthreads)  # tasks in flight: bounded, so huge studies do not flood the scheduler
    todo = list(reversed(tasks))
    by_key: dict[str, Task] = {}

    def submit():
        t = todo.pop()
        key = f"tailsitter-run-{fingerprint}-{t.id}"
        by_key[key] = t
        return client.submit(execute, t, handle, key=key, pure=False, retries=0)

    futures = [submit() for _ in range(min(window, len(todo)))]
    ac = as_completed(futures)
    try:
        for fut in ac:
            t = by_key.pop(fut.key)
            try:
                d = fut.result()
            except Exception as e:  # the worker died, or the task could not be deserialised
                d = {"id": t.id, "index": t.index, "status": "failed", "figures": {f: None for f in t.figures},
                     "trajectory": None, "note": None, "files": {},
                     "error": f"task error on the cluster: {type(e).__name__}: {e}", "worker": "", "pid": 0,
                     "extractions": 0, "elapsed": 0.0}
            fut.release()
            if todo:
                ac.add(submit())
            yield d
    except BaseException:
        for f in list(ac.futures):
            f.cancel()
        raise


# --- results ---------------------------------------------------------------------------------------------

@dataclass
class SweepResult:
    study: Study
    out_dir: Path
    records: list[RunRecord]  # plan order; status "pending" for runs not done yet
    executed: int  # runs executed by this call
    reused: int  # runs taken from the journal
    elapsed: float
    files: dict[str, Path]

    def count(self, status: str) -> int:
        return sum(1 for r in self.records if r.status == status)

    @property
    def n_ok(self) -> int:
        return self.count("ok")

    @property
    def n_failed(self) -> int:
        return self.count("failed")

    @property
    def n_pending(self) -> int:
        return self.count("pending")

    def figure(self, name: str) -> list[float | None]:
        return [r.figures.get(name) for r in self.records]

    def by_id(self) -> dict[str, RunRecord]:
        return {r.id: r for r in self.records}


def results_columns(study: Study) -> list[str]:
    cols = ["index", "id", "status"]
    if study.is_random:
        cols.append("sample")
    notes = ["note"] if study.kind_impl.notes else []
    return cols + list(study.varied) + list(study.figures) + notes + ["error", "elapsed_s", "worker"]


def results_rows(study: Study, records: Sequence[RunRecord], samples: dict[str, int | None]) -> list[dict]:
    rows = []
    for r in records:
        row: dict[str, Any] = {"index": r.index, "id": r.id, "status": r.status}
        if study.is_random:
            row["sample"] = samples.get(r.id)
        for k in study.varied:
            row[k] = r.values.get(k)
        for f in study.figures:
            row[f] = r.figures.get(f)
        row.update(note=r.note, error=r.error, elapsed_s=r.elapsed if r.status != "pending" else None,
                   worker=r.worker)
        rows.append(row)
    return rows


def write_results_csv(path: Path, study: Study, rows: Sequence[dict]) -> None:
    cols = results_columns(study)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else repr(row[k]) if isinstance(row[k], float) else row[k])
                    for k in cols})
    with atomic_open(path, "w", encoding="utf-8", newline="") as f:
        f.write(buf.getvalue())


def write_results_parquet(path: Path, study: Study, rows: Sequence[dict]) -> bool:
    """results.parquet, only if pyarrow is importable (it is not a dependency)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = results_columns(study)
    table = pa.table({c: [row.get(c) for row in rows] for c in cols})
    from ..files import atomic_write

    atomic_write(path, lambda tmp: pq.write_table(table, str(tmp)))
    return True


def read_results(path: str | Path) -> list[dict[str, str]]:
    """results.csv as a list of rows (strings; empty for missing)."""
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


# --- the driver ------------------------------------------------------------------------------------------

def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"output path {str(out)!r} exists and is not a directory")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in OWN_FILES and not p.name.startswith("."))
        if foreign and not (out / JOURNAL).exists():
            raise OutputPathError(f"output directory {str(out)!r} is not empty ({', '.join(foreign[:3])}"
                                  f"{', ...' if len(foreign) > 3 else ''}) and holds no sweep journal; "
                                  "choose a new or empty directory")
    else:
        parent = out.parent if str(out.parent) else Path(".")
        if not parent.is_dir():
            raise OutputPathError(f"directory {str(parent)!r} (parent of the output directory) does not exist")
        try:
            out.mkdir()
        except OSError as e:
            raise OutputPathError(f"cannot create the output directory {str(out)!r}: {e.strerror}") from None
    check_writable(out / RESULTS_CSV)


def run_study(study: Study, out_dir: str | Path, *, fmu: str | Path | None = None,
              controller_fmu: str | Path | None = None, scheduler: str | None = None,
              workers: int = 2, client: Any = None, resume: bool | None = None, retry_failed: bool = False,
              keep_trajectories: bool = False, limit: int | None = None, progress: bool = False,
              plot: bool = True, connect_timeout: float = 15.0, log: Callable[[str], None] | None = None
              ) -> SweepResult:
    """Run ``study`` and write its results directory; see the module doc.

    Where: ``client`` (a ``distributed.Client``), else ``scheduler`` (an address), else a new
    LocalCluster of ``workers`` processes (one thread each); ``workers = 0`` runs in this process.
    ``resume``: None = resume automatically from a journal in ``out_dir`` (of the same study),
    True = there must be one, False = there must not be one.  ``retry_failed``: redo the runs
    the journal has as failed.  ``limit``: run at most this many of the pending runs.
    """
    log = log or (lambda s: None)
    t_start = time.perf_counter()
    study.validate()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise SweepError(f"workers = {workers!r} must be an integer >= 0")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 0):
        raise SweepError(f"limit = {limit!r} must be an integer >= 0")
    plan = study.plan()
    impl = study.kind_impl
    blob = study_blob(study, fmu, controller_fmu)
    extra = (blob.sha256 + (f"+{blob.controller.sha256}" if blob.controller else "")) if blob else ""
    fingerprint = study.fingerprint(extra=extra)
    out = Path(out_dir)
    if resume is False and (out / JOURNAL).exists():
        raise SweepError(f"{str(out)!r} already holds a sweep journal (resume it, or use another directory)")
    if resume is True and not (out / JOURNAL).exists():
        raise SweepError(f"nothing to resume: {str(out / JOURNAL)!r} does not exist")
    _prepare_out(out)
    header = {"journal": JOURNAL_MAGIC, "version": JOURNAL_VERSION, "study": study.name, "kind": study.kind,
              "fingerprint": fingerprint, "fmu_sha256": blob.sha256 if blob else None, "n_runs": len(plan),
              "source": study.source, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    journal = Journal.open(out, header, resume)
    try:
        done = journal.records
        planned = {r.id for r in plan}
        redo = {"failed"} if retry_failed else set()
        pending = [r for r in plan if r.id not in done or done[r.id].status in redo]
        reused = sum(1 for r in plan if r.id in done and done[r.id].status not in redo)
        retried = sum(1 for r in pending if r.id in done)
        if done:
            log(f"resuming {study.name}: {sum(1 for i in done if i in planned)} of {len(plan)} runs already in "
                f"{journal.path}" + (f"; retrying {retried} failed" if retried else ""))
        if limit is not None:
            pending = pending[:limit]
        tasks = study.tasks(pending, keep_trajectories)
        values = {r.id: r.values for r in plan}
        if (keep_trajectories and impl.trajectories) or impl.notes:
            (out / RUNS_DIR).mkdir(exist_ok=True)
        executed = 0
        bar = _bar(len(tasks), study.name, progress)
        try:
            with contextlib.ExitStack() as stack:
                if tasks and not (workers == 0 and scheduler is None and client is None):
                    c = stack.enter_context(dask_client(scheduler, workers, client, connect_timeout))
                    stream = _run_dask(c, tasks, blob, fingerprint, log)
                else:
                    stream = _run_inprocess(tasks, blob)
                for d in stream:
                    traj = d.pop("trajectory", None)
                    if traj is not None:
                        from ..simulation import write_result

                        write_result(traj, out / RUNS_DIR / f"{d['id']}.csv")
                    for suffix, data in (d.pop("files", None) or {}).items():   # before the journal line
                        _write_bytes(out / RUNS_DIR / f"{d['id']}{suffix}", data)
                    journal.append(_record(d, values[d["id"]]))
                    executed += 1
                    if bar is not None:
                        bar.update(1)
        except KeyboardInterrupt:
            raise SweepInterrupted(sum(1 for i in journal.records if i in planned), len(plan), journal.path) from None
        finally:
            if bar is not None:
                bar.close()
        records = [journal.records.get(r.id) or RunRecord(r.id, r.index, "pending", r.values) for r in plan]
        for rec, r in zip(records, plan):  # plan order and plan index (a journal may come from an older plan)
            rec.index = r.index
    finally:
        journal.close()
    files = write_outputs(study, out, records, {r.id: r.sample for r in plan}, plot=plot)
    return SweepResult(study, out, records, executed, reused, time.perf_counter() - t_start, files)


def _write_bytes(path: Path, data: bytes) -> None:
    from ..files import atomic_write

    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def write_outputs(study: Study, out: Path, records: Sequence[RunRecord], samples: dict[str, int | None],
                  plot: bool = True) -> dict[str, Path]:
    rows = results_rows(study, records, samples)
    files = {"journal": out / JOURNAL, "csv": out / RESULTS_CSV}
    write_results_csv(out / RESULTS_CSV, study, rows)
    if write_results_parquet(out / RESULTS_PARQUET, study, rows):
        files["parquet"] = out / RESULTS_PARQUET
    if plot:
        from .plot import write_summary_png

        write_summary_png(study, records, out / SUMMARY_PNG)
        files["summary"] = out / SUMMARY_PNG
    if (out / RUNS_DIR).is_dir():
        files["runs"] = out / RUNS_DIR
    if study.kind == "sitl":
        from .sitl_report import write_report

        files.update(write_report(study, out, records, plot=plot))
    return files


def _bar(total: int, name: str, enabled: bool):
    if not enabled or total == 0:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="run", desc=name, file=sys.stderr, dynamic_ncols=True)


def summary_text(res: SweepResult, max_failures: int = 5) -> str:
    s = res.study
    lines = [f"study {s.name} ({s.kind}): {len(res.records)} runs: {res.n_ok} ok, {res.n_failed} failed"
             + (f", {res.n_pending} pending" if res.n_pending else "")
             + f" ({res.executed} run now, {res.reused} from the journal) in {res.elapsed:.1f} s"]
    from .rates import success_rate

    lines.append("  " + success_rate(res.records, s.figures).text())
    if s.kind == "sitl":
        from .sitl_report import report_lines

        lines += ["  " + ln for ln in report_lines(s, res.records, res.out_dir)[1:]]   # (the rate is above)
    ok = [r for r in res.records if r.status == "ok"]
    for f in s.figures:
        v = [r.figures[f] for r in ok if r.figures.get(f) is not None]
        if v:
            lines.append(f"  {f}: min {min(v):.6g}, mean {sum(v) / len(v):.6g}, max {max(v):.6g}")
    failed = [r for r in res.records if r.status == "failed"] if s.kind != "sitl" else []   # (listed above)
    for r in failed[:max_failures]:
        desc = ", ".join(f"{k} = {x:.6g}" for k, x in r.values.items())
        lines.append(f"  failed {r.id} ({desc}): {r.error}")
    if len(failed) > max_failures:
        lines.append(f"  ... and {len(failed) - max_failures} more failed runs (see {res.files['csv']})")
    lines.append("wrote " + ", ".join(str(p) for k, p in res.files.items() if k != "runs"))
    if "runs" in res.files and s.kind != "sitl":
        some = next((r.id for r in res.records if (res.files["runs"] / f"{r.id}.csv").exists()), "<id>")
        lines.append(f"trajectories in {res.files['runs']}/; open one with: tailsitter-viewer "
                     f"{res.files['runs'] / (some + '.csv')}")
    if res.n_pending:
        lines.append("run the same command again to do the pending runs (finished runs are not redone)")
    return "\n".join(lines)


__all__ = ["run_study", "run_serial", "execute", "SweepResult", "RunRecord", "SweepError", "SweepInterrupted",
           "FmuBlob", "dask_client", "journal_records", "read_results", "summary_text", "JOURNAL", "RESULTS_CSV",
           "SUMMARY_PNG", "RUNS_DIR"]
