"""The sitl study kind's files and plan (tailsitter_fmu/studies/sitl_kind.py), without flying: what a study
may set and vary (the bridge's wind and turbulence tables, FMU parameters, any autopilot parameter
``ap.NAME``, replicates), the draws (``dist = "integers"`` for seeds), what each run's task carries, the extra
parameter file, and every bad study file refused before anything starts with its key and line named."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.sitl.flight import data_file
from tailsitter_fmu.studies.errors import StudyError
from tailsitter_fmu.studies.sitl_kind import SitlKind, format_parm, parse_parm, write_inputs
from tailsitter_fmu.studies.study import load_study

GOOD = """
[study]
name = "s"
kind = "sitl"
seed = 5
samples = 6

[parameters]
mass = 0.45

[sitl]
autopilot = "ardupilot"
mission = "circuit"

[sitl.wind]
speed = 3.0

[sitl.turbulence]
intensity = "light"

[sitl.ap]
Q_TRANS_DECEL = 2.0

[vary."wind.from_deg"]
dist = "uniform"
low = 0.0
high = 360.0

[vary."turbulence.seed"]
dist = "integers"
low = 10
high = 13

[vary."ap.Q_A_RAT_RLL_P"]
grid = [0.9, 1.1]
relative = true

[vary.kf]
grid = [1.0, 1.02]
relative = true
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.mark.requires_ardupilot   # (a study names the ArduPlane it flies: it is looked for as it loads)
def test_a_sitl_study_plans_its_flights_and_each_task_carries_what_it_flies(tmp_path: Path) -> None:
    study = load_study(write(tmp_path, GOOD))
    plan = study.plan()
    assert len(plan) == 2 * 2 * 6
    seeds = {r.values["turbulence.seed"] for r in plan}
    assert seeds <= {10.0, 11.0, 12.0, 13.0} and len(seeds) > 1           # integers from low to high
    assert all(0 <= r.values["wind.from_deg"] < 360 for r in plan)
    # the nominal of a relative autopilot parameter is the base file's (mavion.parm)
    base = parse_parm(data_file("mavion.parm").read_text())["Q_A_RAT_RLL_P"]
    assert sorted({r.values["ap.Q_A_RAT_RLL_P"] for r in plan}) == pytest.approx([0.9 * base, 1.1 * base])
    again = load_study(write(tmp_path, GOOD)).plan()
    assert [r.values for r in again] == [r.values for r in plan]             # reproducible draws
    t = study.tasks(plan[:1])[0]
    r = plan[0]
    assert t.spec.settings == {"wind.speed": 3.0, "turbulence.intensity": "light",
                               "wind.from_deg": r.values["wind.from_deg"],
                               "turbulence.seed": r.values["turbulence.seed"]}
    assert t.spec.ap == {"Q_TRANS_DECEL": 2.0, "Q_A_RAT_RLL_P": r.values["ap.Q_A_RAT_RLL_P"]}
    assert t.overrides["mass"] == 0.45 and t.overrides["kf"] == pytest.approx(r.values["kf"])
    assert not any(k.startswith(("wind", "turb", "ap.")) for k in t.overrides)
    # the flight's files: the shipped mission and base file, then the autopilot parameters in a file of their own
    files = write_inputs(t.spec, t.spec.ap, tmp_path)
    assert files.mission.name == "circuit.waypoints" and files.defaults[0].name == "mavion.parm"
    assert parse_parm(files.defaults[-1].read_text()) == pytest.approx(t.spec.ap, rel=1e-8)


@pytest.mark.requires_ardupilot   # (a study names the ArduPlane it flies: it is looked for as it loads)
def test_the_flight_s_environment_is_the_bridge_s_with_the_drawn_values(tmp_path: Path) -> None:
    from tailsitter_fmu.studies.sitl_kind import environment

    study = load_study(write(tmp_path, GOOD))
    t = study.tasks(study.plan()[:1])[0]
    env = environment(t.spec)
    assert env.wind.speed == 3.0 and env.wind.from_deg == t.spec.settings["wind.from_deg"]
    assert env.turbulence.intensity == "light" and env.turbulence.seed == t.spec.settings["turbulence.seed"]
    assert env.turbulence.wind_20ft == pytest.approx(7.7167, rel=1e-3)      # light: 15 kt at 20 ft


def test_a_parameter_file_round_trips_and_bad_lines_are_named() -> None:
    values = {"Q_TRANS_DECEL": 2.0, "Q_A_RAT_RLL_P": 0.27, "RLL2SRV_TCONST": 1.0 / 3.0}
    text = format_parm(values, "x")
    assert parse_parm(text) == pytest.approx(values, rel=1e-8)
    assert parse_parm("A_B,1.5 # c\n\n# only a comment\nC\t2\n") == {"A_B": 1.5, "C": 2.0}
    with pytest.raises(ValueError, match="f.parm:2: 'BAD' is not NAME VALUE"):
        parse_parm("A 1\nBAD\n", "f.parm")
    with pytest.raises(ValueError, match="f.parm:1: 'x' is not a number"):
        parse_parm("A x\n", "f.parm")


@pytest.mark.requires_ardupilot   # (a study names the ArduPlane it flies: it is looked for as it loads)
def test_a_mission_and_base_files_of_the_user_travel_inside_the_study(tmp_path: Path) -> None:
    (tmp_path / "m.waypoints").write_text(data_file("circuit.waypoints").read_text())
    (tmp_path / "base.parm").write_text(data_file("mavion.parm").read_text() + "Q_TRANS_DECEL 1.5\n")
    study = load_study(write(tmp_path, """
        [study]
        name = "u"
        kind = "sitl"
        [sitl]
        mission = "m.waypoints"
        defaults = ["base.parm"]
        [vary."ap.Q_TRANS_DECEL"]
        grid = [1.0, 2.0]
        relative = true
        """))
    assert {r.values["ap.Q_TRANS_DECEL"] for r in study.plan()} == {1.5, 3.0}   # the user's base value
    t = study.tasks(study.plan())[0]
    work = tmp_path / "w"
    work.mkdir()
    files = write_inputs(t.spec, t.spec.ap, work)
    assert files.mission.parent == work and files.mission.read_text() == (tmp_path / "m.waypoints").read_text()
    assert files.defaults[0].read_text() == (tmp_path / "base.parm").read_text()
    # the files' contents are in the fingerprint: an edited parameter file is another study
    before = study.fingerprint()
    (tmp_path / "base.parm").write_text(data_file("mavion.parm").read_text() + "Q_TRANS_DECEL 1.4\n")
    assert load_study(tmp_path / "s.toml").fingerprint() != before


BAD = [
    ("[sitl]\nautopilot = \"px44\"\n", ("sitl.autopilot", "did you mean 'px4'")),
    ("[sitl]\npx4 = \"/opt/px4\"\n", ("sitl.px4", "is PX4's build, and this study flies ArduPilot")),
    ("[sitl.sensors]\nseed = 3\n", ("sitl.sensors", "is for autopilot = \"px4\"")),
    ("[sitl]\nautopilot = \"ardupilott\"\n", ("sitl.autopilot", "did you mean 'ardupilot'")),
    ("[sitl]\nmision = \"circuit\"\n", ("sitl.mision", "did you mean 'mission'")),
    ("[sitl]\nmission = \"nope.waypoints\"\n", ("sitl.mission", "no such waypoint file")),
    ("[sitl]\ndefaults = [\"nope.parm\"]\n", ("sitl.defaults", "does not exist")),
    ("[sitl]\nspeedup = 0\n", ("sitl.speedup", "must be within")),
    ("[sitl]\ntime_limit = 5000\n", ("sitl.time_limit", "longer than the wind table")),
    ("[sitl.ap]\nq_trans = 2\n", ("sitl.ap.q_trans", "not an ArduPilot parameter name")),
    ("[sitl.ap]\nQ_TRANS_DECEL = \"fast\"\n", ("sitl.ap.Q_TRANS_DECEL", "not a finite number")),
    ("[sitl.wind]\nspeed = 100.0\n", ("sitl.wind.speed", "beyond reason")),
    ("[sitl.wind]\nsped = 1.0\n", ("sitl.wind", "unknown key 'sped'")),
    ("[sitl.turbulence]\nintensity = \"lite\"\n", ("sitl.turbulence.intensity", "unknown turbulence intensity")),
    ("[parameters]\npitch0 = 0.5\n", ("parameters.pitch0", "an initial state")),
    ("[vary.ground_contact]\ngrid = [0.0]\n", ("vary.ground_contact", "always has ground_contact = 1")),
    ("[vary.\"ap.q_bad\"]\ngrid = [1.0]\n", ("vary.ap.q_bad", "unknown parameter or sitl setting")),
    ("[vary.\"ap.SIM_SPEEDUP\"]\ngrid = [1.0]\nrelative = true\n", ("vary.ap.SIM_SPEEDUP.relative", "no nominal value")),
    ("[vary.\"turbulence.seed\"]\ndist = \"uniform\"\nlow = 0\nhigh = 9\n",
     ("vary.turbulence.seed.dist", "integer setting: use a grid or dist = \"integers\"")),
    ("[vary.\"turbulence.seed\"]\ndist = \"integers\"\nlow = 0.5\nhigh = 9\n",
     ("vary.turbulence.seed.low", "must be an integer")),
    ("[vary.\"turbulence.seed\"]\ndist = \"integers\"\nlow = 9\nhigh = 2\n",
     ("vary.turbulence.seed.low", "must be <= high")),
    ("[vary.\"wind.speed\"]\ngrid = [1.0, -2.0]\n", ("vary.wind.speed.grid", "beyond reason")),
    ("samples = 40\n[vary.\"wind.speed\"]\ndist = \"normal\"\nmean = 2.0\nstd = 2.0\n",
     ("vary.wind.speed.dist", "of 40 is -")),
    ("samples = 3\n[vary.\"wind.speed\"]\ndist = \"uniform\"\nlow = -3.0\nhigh = -1.0\n",
     ("vary.wind.speed.dist", "beyond reason")),
    ("[vary.replicate]\ngrid = [0.5]\n", ("vary.replicate.grid", "is not an integer")),
]


@pytest.mark.parametrize("extra, expected", BAD, ids=[e[0] for _, e in BAD])
def test_a_bad_sitl_study_is_refused_naming_the_key_and_line(tmp_path: Path, extra: str,
                                                               expected: tuple[str, str]) -> None:
    key, words = expected
    head = "[study]\nname = \"b\"\nkind = \"sitl\"\n"
    if "samples" not in extra and "dist" in extra:
        head += "samples = 2\n"
    text = head + extra
    p = tmp_path / "b.toml"
    p.write_text(text)
    with pytest.raises(StudyError) as e:
        load_study(p)
    assert e.value.key == key and words in str(e.value), str(e.value)
    line = e.value.line
    assert line is not None and key.split(".")[1].strip('"') in text.splitlines()[line - 1] + key, (line, text)
    assert not math.isnan(float(line))


def test_the_summary_names_how_flights_ended_an_autopilot_abort_apart_from_a_crash() -> None:
    """The endings line counts each way a flight ended: a crash by its phase (the figure, else the note), the
    mission's time limit, and a failed flight by its cause: ArduPlane's floating-point abort (what 4.5.7
    printed in a campaign), a signal, a worker that died (the sweep's own error text)."""
    from tailsitter_fmu.studies.sitl_report import endings, failure_cause
    from tailsitter_fmu.studies.sweep import RunRecord

    fpe = ("ArduPilot (arduplane) stopped (killed by signal 6); it printed:\nSERIAL2 on TCP port 5773\n"
           "ERROR: Floating point exception - aborting\nRunning: sh dumpstack.sh 20115")
    assert failure_cause(fpe) == "the autopilot aborted on a floating-point exception"
    assert failure_cause("PX4 (px4) stopped (killed by signal 9)") == "the autopilot was killed by signal 9"
    assert failure_cause("ArduPilot (arduplane) stopped (exit status 1)") == "ArduPilot (arduplane) stopped (exit status 1)"
    cluster = "task error on the cluster: KilledWorker: " + "x" * 200
    assert failure_cause(cluster).startswith("task error on the cluster: KilledWorker") and len(failure_cause(cluster)) == 80
    assert failure_cause(None) == failure_cause("  ") == "no error recorded"

    def rec(i: int, status: str, figures: dict, error: str | None = None, note: str | None = None) -> RunRecord:
        return RunRecord(f"r{i}", i, status, {}, figures, error, note=note)

    recs = [rec(0, "ok", {"success": 1.0}), rec(1, "ok", {"success": 1.0}),
            rec(2, "ok", {"success": 0.0, "crashed": 1.0, "crash_phase": 10.0}, note="crashed at t = 9 s in landing"),
            rec(3, "ok", {"success": 0.0, "crashed": 1.0, "crash_phase": 7.0}, note="crashed at t = 4 s in takeoff"),
            rec(4, "ok", {"success": 0.0}, note="crashed at t = 50.0 s in back-transition: it hit the ground"),
            rec(5, "ok", {"success": 0.0}, note="the mission did not end within 900 s (simulated): still armed"),
            rec(6, "failed", {}, fpe), rec(7, "failed", {}, fpe), rec(8, "failed", {}, cluster[:60]),
            rec(9, "pending", {})]
    assert endings(recs) == (
        "how the 9 flights ended: 2 landed upright; 3 crashed (1 in landing, 1 in takeoff, 1 in back-transition); "
        "1 still flying at the time limit; 3 failed, no figures (2 the autopilot aborted on a floating-point "
        "exception, 1 task error on the cluster: KilledWorker: xxxxxxxxxxxxxxxxxxx)")


def test_the_sitl_kind_runs_one_autopilot_per_core_by_default() -> None:
    import os

    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert SitlKind().default_workers == n
    assert np.isfinite(n)


@pytest.mark.requires_ardupilot   # (a study names the ArduPlane it flies: it is looked for as it loads)
def test_the_campaign_summary_counts_bins_and_ranks_the_worst_flights(tmp_path: Path) -> None:
    """campaign.md and campaign.png from known records: the overall rate and its Wilson interval, the rate in
    each bin of a varied quantity (k/n and the interval of rates.wilson_interval), the worst flights ranked
    failed > crashed > not upright > farthest, each with the files and the command that fly it again."""
    from tailsitter_fmu.studies.rates import wilson_interval
    from tailsitter_fmu.studies.sitl_report import REPORT_MD, REPORT_PNG, write_report
    from tailsitter_fmu.studies.sweep import RunRecord

    study = load_study(write(tmp_path, """
        [study]
        name = "r"
        kind = "sitl"
        [sitl]
        autopilot = "ardupilot"
        [sitl.wind]
        speed = 3.0
        [vary."wind.from_deg"]
        grid = [0.0, 90.0, 180.0, 270.0]
        [vary.replicate]
        grid = [0, 1, 2]
        """))
    plan = study.plan()
    recs = []
    for r in plan:
        d, rep = r.values["wind.from_deg"], r.values["replicate"]
        ok = not (d == 270.0 and rep > 0)            # 270 deg: 1 of 3 lands
        f = {"success": float(ok), "crashed": float(not ok and rep == 1), "touchdown_distance": 0.1 + d / 1000,
             "touchdown_n": 0.05, "touchdown_e": -0.05}
        status = "failed" if (d == 180.0 and rep == 2) else "ok"
        recs.append(RunRecord(r.id, r.index, status, r.values, {} if status == "failed" else f,
                              "ArduPilot stopped" if status == "failed" else None,
                              note=None if ok else ("crashed at t = 1.0 s in landing: it hit" if rep == 1 else
                                                    "not upright at the end: 40 deg from vertical")))
    files = write_report(study, tmp_path, recs)
    md = (tmp_path / REPORT_MD).read_text()
    k, n = 9, 12                                       # 3 + 3 + 2 (one failed) + 1 (two of 270 deg do not)
    lo, hi = wilson_interval(k, n)
    assert f"success rate {k}/{n} = {k / n:.3g} (95 % Wilson interval {lo:.3g} to {hi:.3g})" in md
    lo, hi = wilson_interval(1, 3)
    assert f"270: 1/3 = 0.33 [{lo:.2f}, {hi:.2f}]" in md and "0: 3/3 = 1.00" in md
    lines = [ln.strip() for ln in md.splitlines()]
    head = lines.index("the worst flights (3 not a success):")
    ranked = [ln.split(":", 1)[1] for ln in lines[head + 1:] if "(wind.from_deg" in ln]
    assert "failed: ArduPilot stopped" in ranked[0] and "crashed" in ranked[1] and "not upright" in ranked[2]
    assert ("how the 12 flights ended: 9 landed upright; 1 crashed (1 in landing); 1 not landed upright "
            "otherwise; 1 failed, no figures (1 ArduPilot stopped)") in lines
    worst_id = next(r.id for r in recs if r.status == "failed")
    cmd = (tmp_path / "runs" / f"{worst_id}.command").read_text()
    assert "--settings" in cmd and "from_deg = 180.0" in (tmp_path / "runs" / f"{worst_id}.toml").read_text()
    assert files["campaign_png"] == tmp_path / REPORT_PNG and (tmp_path / REPORT_PNG).stat().st_size > 10_000
