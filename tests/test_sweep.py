"""Running studies on Dask: every run accounted for, identical to serial, failures recorded,
the FMU extracted once per worker, resume after a partial run and after Ctrl-C, --scheduler.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tailsitter_fmu import cli
from tailsitter_fmu.studies.study import FmuSpec, Study, TrimSpec, Vary, load_study
from tailsitter_fmu.studies.sweep import (JOURNAL, SweepError, journal_records, read_results, run_serial, run_study)

ROOT = Path(__file__).resolve().parent.parent

# 4 pitch angles x 6 mass draws (std 60 %): draw 4 of seed 16 is a negative mass, which the FMU's
# parameter check refuses, so 4 of the 24 runs fail (the same draw at every grid point).
SMALL_TOML = """
[study]
name = "small"
kind = "fmu"
seed = 16
samples = 6
figures = ["final_drift", "max_rate", "terminal_speed"]

[fmu]
mode = "hold_trim"
duration = {duration}
step = 0.01
trim_for = "nominal"

[vary.theta_deg]
grid = [20.0, 40.0, 60.0, 80.0]

[vary.mass]
dist = "normal"
std = 0.6
relative = true
"""


def small_file(tmp_path: Path, duration: float = 1.0) -> Path:
    p = tmp_path / f"small_{duration:g}.toml"
    p.write_text(SMALL_TOML.format(duration=duration), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    import logging

    cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR)
    client = Client(cl)
    yield cl, client
    client.close()
    cl.close()


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Study:
    return load_study(small_file(tmp_path_factory.mktemp("study")))


@pytest.fixture(scope="module")
def reference(study, fmu_path):
    """The same runs, serially in this process."""
    return run_serial(study, fmu_path)


def same_outcome(records, reference) -> None:
    assert [r.id for r in records] == [r.id for r in reference]
    for a, b in zip(records, reference):
        assert (a.status, a.error) == (b.status, b.error), a.id
        assert a.values == b.values
        # bitwise: the same float (or None for a failed run's figures)
        assert {k: None if v is None else v.hex() for k, v in a.figures.items()} == \
               {k: None if v is None else v.hex() for k, v in b.figures.items()}, a.id


def csv_outcome(path: Path, study: Study) -> dict[str, tuple]:
    rows = read_results(path)
    return {r["id"]: (r["status"], tuple(float(r[f]) if r[f] else None for f in study.figures), r["error"] or None)
            for r in rows}


def test_reference_has_failures(reference, study):
    assert len(reference) == 24 and [r.id for r in reference] == [r.id for r in study.plan()]
    failed = [r for r in reference if r.status == "failed"]
    assert len(failed) == 4
    assert all("parameter 'mass'" in r.error and "must be > 0" in r.error for r in failed)
    assert all(r.figures == {f: None for f in study.figures} for r in failed)


def test_local_cluster_matches_serial(cluster, study, reference, fmu_path, tmp_path):
    cl, client = cluster
    res = run_study(study, tmp_path / "out", client=client, fmu=fmu_path)
    assert res.executed == 24 and res.reused == 0 and (res.n_ok, res.n_failed, res.n_pending) == (20, 4, 0)
    same_outcome(res.records, reference)
    # every run is in the journal exactly once, and in results.csv
    journaled = journal_records(tmp_path / "out")
    assert sorted(r.id for r in journaled) == sorted(r.id for r in study.plan())
    table = csv_outcome(tmp_path / "out" / "results.csv", study)
    assert table == {r.id: (r.status, tuple(r.figures[f] for f in study.figures), r.error) for r in reference}
    assert (tmp_path / "out" / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the runs went to the cluster's workers, each of which extracted the FMU once
    addresses = set(cl.scheduler_info["workers"])
    per_worker: dict[str, set[int]] = {}
    for r in res.records:
        assert r.worker in addresses
        per_worker.setdefault(r.worker, set()).add(r.extractions)
    assert all(max(n) <= 1 for n in per_worker.values()), per_worker
    assert all(r.extractions == 1 for r in res.records)


def test_resume_after_a_partial_run(cluster, study, reference, fmu_path, tmp_path):
    _, client = cluster
    out = tmp_path / "out"
    first = run_study(study, out, client=client, fmu=fmu_path, limit=10)
    assert (first.executed, first.n_pending) == (10, 14)
    assert sum(r["status"] == "pending" for r in read_results(out / "results.csv")) == 14
    second = run_study(study, out, client=client, fmu=fmu_path)
    assert (second.executed, second.reused, second.n_pending) == (14, 10, 0)
    third = run_study(study, out, client=client, fmu=fmu_path, resume=True)
    assert (third.executed, third.reused) == (0, 24)
    same_outcome(third.records, reference)
    ids = [r.id for r in journal_records(out)]
    assert len(ids) == len(set(ids)) == 24  # nothing that had finished was redone
    # retrying the failed runs redoes exactly those 4 (appended; the last line wins)
    fourth = run_study(study, out, client=client, fmu=fmu_path, retry_failed=True)
    assert (fourth.executed, fourth.reused, fourth.n_failed) == (4, 20, 4)
    assert len(journal_records(out)) == 28


def test_resume_after_ctrl_c(cluster, fmu_path, tmp_path):
    """Interrupt a CLI sweep (SIGINT) once a few runs are journaled, then run it again."""
    cl, _ = cluster
    toml = small_file(tmp_path, duration=10.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "tailsitter_fmu", "sweep", str(toml), "--out", str(out), "--fmu", str(fmu_path),
           "--scheduler", cl.scheduler_address, "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    journal = out / JOURNAL
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len(journal.read_bytes().splitlines()) >= 1 + 4:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, stderr)
    assert "interrupted" in stderr and "again to resume" in stderr
    done = {r.id for r in journal_records(out)}
    assert 4 <= len(done) < 24
    proc2 = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc2.returncode == 0, proc2.stderr
    assert "resuming small" in proc2.stderr
    m = re.search(r"(\d+) run now, (\d+) from the journal", proc2.stdout)
    assert m and (int(m.group(1)), int(m.group(2))) == (24 - len(done), len(done)), proc2.stdout
    ids = [r.id for r in journal_records(out)]
    assert len(ids) == len(set(ids)) == 24


def test_torn_journal_line_and_another_study(tmp_path, capsys):
    s = Study("tiny", "trim", TrimSpec(n=20), vary=(Vary.grid("xi_m", [0.5, 0.6, 0.7, 0.8]),))
    out = tmp_path / "out"
    run_study(s, out, workers=0, limit=2)
    with open(out / JOURNAL, "ab") as f:
        f.write(b'{"id": "3f2a", "index": 2, "sta')  # a crash in the middle of a write
    res = run_study(s, out, workers=0)
    assert (res.executed, res.reused, res.n_ok) == (2, 2, 4)
    lines = (out / JOURNAL).read_bytes().splitlines()
    assert len(lines) == 1 + 4 and all(json.loads(ln) for ln in lines)
    other = Study("tiny", "trim", TrimSpec(n=20), vary=s.vary, figures=("max_speed",))
    with pytest.raises(SweepError, match="different study"):
        run_study(other, out, workers=0)
    toml = tmp_path / "other.toml"
    toml.write_text('[study]\nname = "tiny"\nkind = "trim"\nfigures = ["max_speed"]\n[trim]\nn = 20\n'
                    '[vary.xi_m]\ngrid = [0.5, 0.6, 0.7, 0.8]\n')
    assert cli.main(["sweep", str(toml), "--out", str(out), "--workers", "0"]) == 2
    assert "different study" in capsys.readouterr().err


def test_cli_local_cluster_keeps_trajectories(study, reference, fmu_path, tmp_path, capsys):
    """The default: a LocalCluster of 2 worker processes, started by the command."""
    out = tmp_path / "out"
    rc = cli.main(["sweep", str(small_file(tmp_path)), "--out", str(out), "--fmu", str(fmu_path),
                   "--keep-trajectories", "--no-progress"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert csv_outcome(out / "results.csv", study) == {
        r.id: (r.status, tuple(r.figures[f] for f in study.figures), r.error) for r in reference}
    ok = [r.id for r in reference if r.status == "ok"]
    assert sorted(p.stem for p in (out / "runs").glob("*.csv")) == sorted(ok)
    m = re.search(r"open one with: tailsitter-viewer (\S+\.csv)", printed)
    assert m and Path(m.group(1)).exists()
    from tailsitter_fmu.simulation import read_result
    from viewer.loading import load_trajectory

    traj = read_result(out / "runs" / f"{ok[0]}.csv")
    assert traj["time"][-1] == pytest.approx(1.0) and "pos_n" in traj.dtype.names and "delta1" in traj.dtype.names
    assert len(load_trajectory(out / "runs" / f"{ok[0]}.csv").time) == traj.size
    workers = {r["worker"] for r in read_results(out / "results.csv")}
    assert len(workers) <= 2 and all(w.startswith("tcp://") for w in workers)


def test_cli_scheduler_option(cluster, study, reference, fmu_path, tmp_path, capsys):
    """--scheduler: the same study on an existing cluster, no other change."""
    cl, _ = cluster
    out = tmp_path / "out"
    rc = cli.main(["sweep", str(small_file(tmp_path)), "--out", str(out), "--fmu", str(fmu_path),
                   "--scheduler", cl.scheduler_address, "--no-progress"])
    assert rc == 0, capsys.readouterr()
    assert csv_outcome(out / "results.csv", study) == {
        r.id: (r.status, tuple(r.figures[f] for f in study.figures), r.error) for r in reference}
    workers = {r["worker"] for r in read_results(out / "results.csv")}
    assert workers <= set(cl.scheduler_info["workers"])


def test_cli_scheduler_unreachable(tmp_path, capsys, fmu_path):
    rc = cli.main(["sweep", str(small_file(tmp_path)), "--out", str(tmp_path / "out"), "--fmu", str(fmu_path),
                   "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "2"])
    assert rc == 2
    assert "cannot connect to the Dask scheduler" in capsys.readouterr().err
