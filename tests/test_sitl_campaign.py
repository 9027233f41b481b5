"""Campaigns of real ArduPlane SITL flights (the sitl study kind, tailsitter_fmu/studies/sitl_kind.py) on Dask:

* a small campaign (two flights of the circuit, two quantities drawn at random, two local workers) gives the figures of the same
  draws flown one by one in this process, within tolerances that a SITL flight's own run-to-run spread
  sets (below: SITL runs are not reproducible to the bit);
* two flights side by side never share a SITL instance or a core (these and the tests below fly a VTOL hop:
  what they test is the campaign's machinery, not the mission);
* a worker killed in mid-flight takes its ArduPlane with it, the flight is flown again or recorded as that
  flight's error, and an interrupted campaign resumes where it stopped (the journal) without flying a
  finished flight again;
* a flight that could not be flown keeps its CSV (python -m viewer reads it) and ArduPilot's log, and the
  summary says why and gives the command that flies it again.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
import uuid
from pathlib import Path

import pytest

from sitl_support import ROOT
from tailsitter_fmu.studies.study import load_study
from tailsitter_fmu.studies.sweep import journal_records, read_results, run_serial, run_study

pytestmark = pytest.mark.requires_ardupilot   # every campaign here flies the real ArduPlane SITL

# Tolerances between two flights of the same draw (the same settings, parameters and autopilot file). A SITL
# flight is not reproducible to the bit (ArduPlane's scheduler runs against the wall clock's jitter in
# lockstep; docs/sitl.md), so two flights of one draw differ as two flights of the same draw in one campaign
# do. Measured over repeated flights of one draw (docs/sitl.md, "The spread of one draw"; six replicates in
# 2 m/s and 40 in calm air): landed upright flights spread by about 0.03 m in the touchdown point, 0.02 m/s in
# touchdown speed, 1 deg in tilt, 0.05 m in drift, 0.1 m/s in the lowest circuit airspeed and 0.1-0.6 m in
# peak height. The tolerances are three to five times those spreads.
TOLERANCE = {"touchdown_distance": 0.25, "touchdown_speed": 0.1, "touchdown_tilt_deg": 3.0, "max_vtol_drift": 0.2,
             "min_circuit_airspeed": 0.5, "peak_height": 2.5}

CALM_PAIR = """
[study]
name = "{name}"
kind = "sitl"
seed = 3
samples = 2
figures = ["success", "touchdown_distance", "touchdown_speed", "touchdown_tilt_deg", "max_vtol_drift",
           "min_circuit_airspeed", "peak_height", "wall_time", "real_time_factor", "instance", "cpu"]

[sitl]
autopilot = "ardupilot"

[vary.mass]
dist = "uniform"
low = 1.0
high = 1.03
relative = true

[vary."ap.Q_TRANS_DECEL"]
dist = "uniform"
low = 1.8
high = 2.0
"""

# A VTOL hop (take-off to 8 m, land where it took off: about 40 s of flight against the circuit's 140 s)
# for the tests of the campaign's machinery, whose flights need not fly the circuit.
HOP = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t43.5650000\t1.4750000\t150.000000\t1
1\t0\t3\t84\t0\t0\t0\t0\t0\t0\t8.000000\t1
2\t0\t3\t85\t0\t0\t0\t0\t43.5650000\t1.4750000\t0.000000\t1
"""


def study_file(tmp_path: Path, text: str, name: str) -> Path:
    (tmp_path / "hop.waypoints").write_text(HOP)
    p = tmp_path / f"{name}.toml"
    p.write_text(textwrap.dedent(text).replace("{name}", name))
    return p


def test_a_campaign_on_two_workers_gives_the_figures_of_its_flights_flown_one_by_one(fmu_path: Path,
                                                                                     tmp_path: Path) -> None:
    study = load_study(study_file(tmp_path, CALM_PAIR, "pair"))
    res = run_study(study, tmp_path / "out", fmu=fmu_path, workers=2)
    assert res.n_ok == 2 and res.n_failed == 0, [(r.status, r.error, r.note) for r in res.records]
    # the two workers flew side by side: two processes, and never the same instance or core at once
    assert len({r.pid for r in res.records}) == 2
    alone = {r.id: r for r in run_serial(study, fmu=fmu_path)}
    for r in res.records:
        a = alone[r.id]
        assert a.status == "ok", a.error
        assert r.figures["success"] == a.figures["success"] == 1.0, (r.note, a.note)
        for k, tol in TOLERANCE.items():
            assert abs(r.figures[k] - a.figures[k]) <= tol, (r.values, k, r.figures[k], a.figures[k])
    # the summary: the rate with its interval, and each flight's command to fly it again
    md = (tmp_path / "out" / "campaign.md").read_text()
    assert "landed upright: success rate 2/2 = 1 (95 % Wilson interval 0.342 to 1)" in md
    assert (tmp_path / "out" / "campaign.png").stat().st_size > 10_000
    some = res.records[0].id
    cmd = (tmp_path / "out" / "runs" / f"{some}.command").read_text()
    assert f"--settings {tmp_path / 'out' / 'runs' / (some + '.toml')}" in cmd
    assert "mass = " in (tmp_path / "out" / "runs" / f"{some}.toml").read_text()
    assert "Q_TRANS_DECEL" in (tmp_path / "out" / "runs" / f"{some}.parm").read_text()
    # flying that command again is the same flight: it lands upright, where the campaign's did
    args = cmd.split()
    assert args[:3] == ["tailsitter-fmu", "sitl", "ardupilot"]
    p = subprocess.run([sys.executable, "-m", "tailsitter_fmu", *args[1:]], capture_output=True, text=True,
                       cwd=ROOT, timeout=600)
    assert p.returncode == 0 and "landed upright" in p.stdout, p.stdout + p.stderr


def test_two_flights_side_by_side_never_share_an_instance_or_a_core(fmu_path: Path, tmp_path: Path) -> None:
    from tailsitter_fmu.simulation import unpack
    from tailsitter_fmu.studies.kinds import KINDS

    study = load_study(study_file(tmp_path, """
        [study]
        name = "{name}"
        kind = "sitl"
        figures = ["success", "instance", "cpu", "wall_time"]
        [sitl]
        autopilot = "ardupilot"
        mission = "hop.waypoints"
        [vary.replicate]
        grid = [0, 1]
        """, "side"))
    tasks = study.tasks(study.plan())
    u = unpack(fmu_path)
    out: dict[int, tuple[float, float, object]] = {}
    go = threading.Barrier(2)

    def fly(k: int) -> None:
        go.wait()
        t0 = time.monotonic()
        res = KINDS["sitl"].evaluate(tasks[k], u)
        out[k] = (t0, time.monotonic(), res)

    threads = [threading.Thread(target=fly, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=900)
    u.close()
    (a0, a1, a), (b0, b1, b) = out[0], out[1]
    assert max(a0, b0) < min(a1, b1)                                     # they did fly at the same time
    assert a.figures["success"] == b.figures["success"] == 1.0, (a.note, b.note)
    assert a.figures["instance"] != b.figures["instance"]
    # a core each, or none for one of them when every other core was claimed (machine-wide: another flight of
    # the suite, or of another checkout, beside these two); never the same one
    cores = [c for c in (a.figures["cpu"], b.figures["cpu"]) if c >= 0]
    assert len(cores) == len(set(cores)), (a.figures["cpu"], b.figures["cpu"])


def _ours(tag: str) -> list[int]:
    """ArduPlane processes started under this test (they inherit its tag in their environment)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if (d / "comm").read_text().strip() != "arduplane":
                continue
            if f"TAILSITTER_TEST_TAG={tag}".encode() in (d / "environ").read_bytes().split(b"\0"):
                stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
                if stat[0] != "Z":
                    out.append(int(d.name))
        except OSError:
            continue
    return out


def _parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def _wait(what: str, cond, timeout: float):  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find the worker's ArduPlane")
def test_a_killed_worker_and_an_interrupted_campaign_lose_no_flight(fmu_path: Path, tmp_path: Path) -> None:
    study = study_file(tmp_path, """
        [study]
        name = "{name}"
        kind = "sitl"
        figures = ["success", "touchdown_distance", "wall_time"]
        [sitl]
        autopilot = "ardupilot"
        mission = "hop.waypoints"
        [vary.replicate]
        grid = [0, 1, 2, 3]
        """, "killed")
    out = tmp_path / "out"
    tag = uuid.uuid4().hex
    env = {**os.environ, "TAILSITTER_TEST_TAG": tag}
    cmd = [sys.executable, "-m", "tailsitter_fmu", "sweep", str(study), "--out", str(out), "--workers", "2",
           "--fmu", str(fmu_path), "--no-progress"]
    p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        # a worker in mid-flight is killed: its ArduPlane dies with it (it would wait for a reply forever)
        victim = _wait("a flying ArduPlane", lambda: _ours(tag), 300)[0]
        worker = _parent(victim)
        os.kill(worker, signal.SIGKILL)
        _wait("the killed worker's ArduPlane to end", lambda: victim not in _ours(tag), 30)
        # the campaign goes on; once a flight is journaled, the campaign is interrupted (Ctrl-C)
        _wait("a journaled flight", lambda: (out / "runs.jsonl").exists() and journal_records(out), 900)
        os.killpg(p.pid, signal.SIGINT)
        text, _ = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, text
    assert "interrupted:" in text and "journaled" in text, text
    _wait("every ArduPlane of the campaign to end", lambda: not _ours(tag), 30)
    done = {r.id for r in journal_records(out)}
    assert 1 <= len(done) < 4 or "interrupted: 4 of 4" in text
    # run again: only the flights not journaled are flown, then every flight of the plan has its record
    again = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"resuming killed: {len(done)} of 4 runs already" in again.stderr, again.stderr
    recs = journal_records(out)
    ids = [r.id for r in recs]
    assert sorted(set(ids)) == sorted(r.id for r in load_study(study).plan())
    assert len(ids) == 4 and set(ids[: len(done)]) == done                # nothing flown twice
    rows = read_results(out / "results.csv")
    assert all(r["status"] in ("ok", "failed") for r in rows)
    for r in recs:   # the killed worker's flight: flown again by another worker, or its recorded error
        assert r.status == "ok" or "task error on the cluster" in (r.error or ""), r.error
    assert not _ours(tag)


def test_a_flight_that_cannot_be_flown_keeps_its_files_and_says_why(fmu_path: Path, tmp_path: Path) -> None:
    from pymavlink import DFReader

    from tailsitter_fmu.simulation import read_result

    study = load_study(study_file(tmp_path, """
        [study]
        name = "{name}"
        kind = "sitl"
        [sitl]
        autopilot = "ardupilot"
        mission = "hop.waypoints"
        [vary."ap.Q_TRANS_DECL"]
        grid = [2.0]
        """, "typo"))
    res = run_study(study, tmp_path / "out", fmu=fmu_path, workers=0)
    (r,) = res.records
    assert r.status == "failed"
    assert "ArduPilot has no parameter 'Q_TRANS_DECL' (did you mean 'Q_TRANS_DECEL'?)" in r.error
    runs = tmp_path / "out" / "runs"
    rows = read_result(runs / f"{r.id}.csv")                 # the CSV python -m viewer plays
    assert rows["time"][-1] > 60 and "phase" in rows.dtype.names   # the whole hop: ArduPlane boots for 42 s
    log = DFReader.DFReader_binary(str(runs / f"{r.id}.bin"))
    assert log.recv_match(type=["PARM"]) is not None         # ArduPilot's own log
    md = (tmp_path / "out" / "campaign.md").read_text()
    assert f"python -m viewer {runs / (r.id + '.csv')}" in md and "fly again: tailsitter-fmu sitl ardupilot" in md
    assert json.loads((tmp_path / "out" / "runs.jsonl").read_text().splitlines()[1])["status"] == "failed"
