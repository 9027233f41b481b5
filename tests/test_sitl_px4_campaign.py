"""Campaigns of real PX4 SITL flights (the sitl study kind with ``[sitl] autopilot = "px4"``,
tailsitter_fmu/studies/sitl_kind.py):

* a PX4 study's plan and files without flying: the shipped circuit.plan and mavion-px4.params, the autopilot
  parameters in a PX4 parameter file after them, relative variations from the PX4 file's values, the replay
  command of `tailsitter-fmu sitl px4`;
* a bad PX4 study file refused before anything starts, naming its key: a parameter name PX4's build does not
  have (fixed, varied or in a base file: with the closest one it has), a value outside its range, the other
  autopilot's binary, a mission PX4 would refuse, a record rate above PX4's frame rate;
* a small real campaign (calm air and a 2 m/s steady wind, on two workers) gives the figures of the same flights
  flown one by one through `tailsitter-fmu sitl px4` with the command its summary writes, within tolerances of
  a PX4 flight's own run-to-run spread; the autopilot parameter reached PX4 (its ULog).
"""

from __future__ import annotations

import math
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from px4_support import px4_instance
from sitl_support import ROOT
from tailsitter_fmu.sitl.flight import data_file
from tailsitter_fmu.sitl import px4_params
from tailsitter_fmu.studies.errors import StudyError
from tailsitter_fmu.studies.sitl_kind import ulog_parameters, write_inputs
from tailsitter_fmu.studies.study import load_study
from tailsitter_fmu.studies.sweep import run_study

pytestmark = pytest.mark.requires_px4

# Tolerances between two PX4 flights of one draw (the same settings and parameters). PX4 in lockstep is
# not reproducible to the bit either: the boot runs on the wall clock until its first answer (15 to 900
# frames, docs/sitl-px4.md), so each flight starts its mission at another moment of the sensor noise. The
# spread measured over repeated flights of the shipped mission (docs/sitl-px4.md, "Measured": five in
# still air, twelve in 3 m/s) is 0.3 m in the touchdown point, 0.5 m/s in touchdown speed (0.49-0.97 m/s in
# still air: PX4's landing descends at its limit, or slower), up to 20 deg of lean in wind, 0.2 m/s in the
# circuit's airspeed; the tolerances are about one and a half to five times those (the touchdown speed's
# range is itself that of the five flights).
TOLERANCE = {"touchdown_distance": 1.5, "touchdown_speed": 0.8, "touchdown_tilt_deg": 15.0, "max_vtol_drift": 2.0,
             "min_circuit_airspeed": 1.0, "peak_height": 5.0}
FIGURES = ["success", "touchdown_distance", "touchdown_speed", "touchdown_tilt_deg", "max_vtol_drift",
           "min_circuit_airspeed", "peak_height", "flight_time", "wall_time", "real_time_factor", "instance", "cpu"]

WIND_PAIR = f"""
[study]
name = "{{name}}"
kind = "sitl"
figures = {FIGURES!r}

[sitl]
autopilot = "px4"

[sitl.wind]
from_deg = 270.0

[sitl.ap]
MPC_TKO_RAMP_T = 1.1        # the file's 1.0, a little slower: it must reach PX4 (its ULog)

[vary."wind.speed"]
grid = [0.0, 2.0]
"""


def study_file(tmp_path: Path, text: str, name: str) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(textwrap.dedent(text).replace("{name}", name))
    return p


def test_a_px4_study_flies_the_px4_files_with_its_parameters_after_them(tmp_path: Path) -> None:
    study = load_study(study_file(tmp_path, """
        [study]
        name = "{name}"
        kind = "sitl"
        [sitl]
        autopilot = "px4"
        [sitl.ap]
        WV_EN = 0
        [vary."ap.MC_PITCH_P"]
        grid = [0.9, 1.1]
        relative = true
        """, "plan"))
    spec = study.computation
    assert spec.autopilot == "px4" and spec.speedup == 0.0          # as fast as PX4 answers, as sitl px4 flies
    base = px4_params.parse(data_file("mavion-px4.params").read_text())["MC_PITCH_P"]
    plan = study.plan()
    assert sorted(r.values["ap.MC_PITCH_P"] for r in plan) == pytest.approx([0.9 * base, 1.1 * base])
    t = study.tasks(plan[:1])[0]
    work = tmp_path / "w"
    work.mkdir()
    files = write_inputs(t.spec, t.spec.ap, work)
    assert files.mission == data_file("circuit.plan") and files.defaults[0] == data_file("mavion-px4.params")
    extra = files.defaults[-1]
    assert extra.suffix == ".params" and len(files.defaults) == 2
    assert px4_params.parse(extra.read_text()) == pytest.approx({"WV_EN": 0.0, "MC_PITCH_P": 0.9 * base}, rel=1e-8)
    # what flies it again: `tailsitter-fmu sitl px4` with the same files, the extra one last, as fast as it answers
    out, cmd = study.kind_impl.replay(t, tmp_path / "runs", "r1")
    args = shlex.split(cmd)
    assert args[:5] == ["tailsitter-fmu", "sitl", "px4", "--mission", "circuit"]
    assert [args[i + 1] for i, a in enumerate(args) if a == "--defaults"] == [
        str(data_file("mavion-px4.params")), str(tmp_path / "runs" / "r1.params")]
    assert "--speedup" not in args and "--ardupilot" not in args
    assert px4_params.parse(out["r1.params"]) == pytest.approx(t.spec.ap, rel=1e-8)


def test_the_example_px4_study_plans_its_flights() -> None:
    study = load_study(ROOT / "examples" / "studies" / "mavion" / "px4_calm.toml")
    assert study.computation.autopilot == "px4" and study.n_runs == 3 * 10
    base = px4_params.parse(data_file("mavion-px4.params").read_text())["MC_PITCH_P"]
    assert sorted({r.values["ap.MC_PITCH_P"] for r in study.plan()}) == pytest.approx([0.8 * base, base, 1.2 * base])


def test_an_ardupilot_study_keeps_its_fingerprint() -> None:
    """A campaign flown before PX4 joined resumes: the new [sitl] px4 key at its default is not in the
    fingerprint (computed with the code of 209cd9c for examples/studies/mavion/calm.toml)."""
    study = load_study(ROOT / "examples" / "studies" / "mavion" / "calm.toml")
    assert study.fingerprint() == CALM_FINGERPRINT


CALM_FINGERPRINT = "b50994f2e7d88cf0"

HEAD = "[study]\nname = \"b\"\nkind = \"sitl\"\n[sitl]\nautopilot = \"px4\"\n"
BAD = [
    ("[sitl.ap]\nMPC_THR_HOVR = 0.7\n", ("sitl.ap.MPC_THR_HOVR", "PX4 has no parameter MPC_THR_HOVR (did you mean "
                                                                 "MPC_THR_HOVER?)")),
    ("[sitl.ap]\nMPC_THR_HOVER = 1.5\n", ("sitl.ap.MPC_THR_HOVER", "outside PX4's range")),
    ("[sitl.ap]\nwv_en = 0\n", ("sitl.ap.wv_en", "not a PX4 parameter name")),
    ("[vary.\"ap.FW_PR_PP\"]\ngrid = [0.2]\n", ("vary.ap.FW_PR_PP", "PX4 has no parameter FW_PR_PP (did you mean "
                                                                    "FW_PR_P?)")),
    ("[vary.\"ap.WV_EN\"]\ngrid = [0.5]\n", ("vary.ap.WV_EN.grid", "an integer")),
    ("[vary.\"ap.MPC_THR_HOVER\"]\ngrid = [0.5, 1.2]\n", ("vary.ap.MPC_THR_HOVER.grid", "1.2 is outside PX4's range")),
    ("defaults = [\"bad.params\"]\n", ("sitl.defaults", "PX4 has no parameter MC_PITCHP (did you mean MC_PITCH_P?)")),
    ("ardupilot = \"/opt/arduplane\"\n", ("sitl.ardupilot", "this study flies PX4")),
    ("px4 = \"/nonexistent/px4\"\n", ("sitl.px4", "no such file or directory")),
    ("record_rate = 500\n", ("sitl.record_rate", "at most PX4's frame rate, 250 Hz")),
    ("speedup = -1\n", ("sitl.speedup", "0 as fast as PX4 answers")),
    ("mission = \"noland.waypoints\"\n", ("sitl.mission", "no landing item")),
]


@pytest.mark.parametrize("extra, expected", BAD, ids=[e[0] for _, e in BAD])
def test_a_bad_px4_study_is_refused_naming_the_key(tmp_path: Path, extra: str, expected: tuple[str, str]) -> None:
    key, words = expected
    (tmp_path / "bad.params").write_text("MC_PITCH_P 6\nMC_PITCHP 6\n")
    wp = data_file("circuit.waypoints").read_text().splitlines()
    (tmp_path / "noland.waypoints").write_text("\n".join(ln for ln in wp if "\t85\t" not in ln and "\t21\t" not in ln)
                                              + "\n")
    text = HEAD.replace("[sitl]", "samples = 2\n[sitl]") if "dist" in extra else HEAD
    text += extra
    p = tmp_path / "b.toml"
    p.write_text(text)
    with pytest.raises(StudyError) as e:
        load_study(p)
    assert e.value.key == key and words in str(e.value), (key, str(e.value))
    line = e.value.line
    assert line is not None and key.split(".")[-1] in text.splitlines()[line - 1] + key


def test_the_sensors_table_is_px4_s(tmp_path: Path) -> None:
    """[sitl.sensors] reaches a PX4 flight's environment (an ArduPilot study refuses it: test_sitl_study.py)."""
    p = tmp_path / "a.toml"
    p.write_text(HEAD + "[sitl.sensors]\nseed = 3\n")
    from tailsitter_fmu.studies.sitl_kind import environment

    assert environment(load_study(p).computation).sensors.seed == 3


def test_a_px4_campaign_on_two_workers_gives_the_figures_of_its_flights_flown_one_by_one(
        fmu_path: Path, tmp_path: Path) -> None:
    study = load_study(study_file(tmp_path, WIND_PAIR, "wind"))
    out = tmp_path / "out"
    res = run_study(study, out, fmu=fmu_path, workers=2)
    assert res.n_ok == 2 and res.n_failed == 0, [(r.status, r.error, r.note) for r in res.records]
    assert len({r.pid for r in res.records}) == 2
    for r in res.records:
        f = r.figures
        assert f["success"] == 1.0, (r.values, r.note)
        assert 1 <= f["instance"] <= 40                      # PX4's instances 1..MAX_INSTANCE
        assert f["min_circuit_airspeed"] > 10.0 and f["touchdown_distance"] < 3.0, f
    md = (out / "campaign.md").read_text()
    assert "landed upright: success rate 2/2 = 1" in md
    # each flight flown again, one by one, with the command the summary wrote for it (on an instance of this
    # test's): the same figures within a PX4 flight's spread, and the autopilot parameter in PX4's ULog
    for k, r in enumerate(res.records):
        cmd = (out / "runs" / f"{r.id}.command").read_text().split()
        assert cmd[:3] == ["tailsitter-fmu", "sitl", "px4"] and "--speedup" not in cmd
        assert "MPC_TKO_RAMP_T 1.1" in (out / "runs" / f"{r.id}.params").read_text()
        assert f"speed = {r.values['wind.speed']!r}" in (out / "runs" / f"{r.id}.toml").read_text()
        p = subprocess.run([sys.executable, "-m", "tailsitter_fmu", *cmd[1:], "-I", str(px4_instance(20 + k)),
                            "--fmu", str(fmu_path)], capture_output=True, text=True, cwd=ROOT, timeout=900)
        assert p.returncode == 0 and "landed upright" in p.stdout, p.stdout + p.stderr
        again = out / "runs" / f"{r.id}-again.csv"
        logged = ulog_parameters(again.with_suffix(".ulg"))
        assert logged["MPC_TKO_RAMP_T"] == pytest.approx(1.1, rel=1e-6)
        figs = figures_of(again)
        assert figs["success"] == 1.0, figs
        for name, tol in TOLERANCE.items():
            assert abs(r.figures[name] - figs[name]) <= tol, (r.values, name, r.figures[name], figs[name])


def figures_of(csv: Path) -> dict[str, float]:
    """The campaign's figures (sitl_kind.flight_figures) of a flight the command wrote as ``csv``."""
    from tailsitter_fmu.simulation import read_result
    from tailsitter_fmu.sitl import mission as missions
    from tailsitter_fmu.sitl.config import Result
    from tailsitter_fmu.sitl.core import Home
    from tailsitter_fmu.sitl.session import RECORD_COLUMNS
    from tailsitter_fmu.sitl.summary import summarise
    from tailsitter_fmu.studies.sitl_kind import flight_figures, landing_point

    r = read_result(csv)
    rows = np.stack([r[c] for c in RECORD_COLUMNS], axis=1)
    home = Home()
    landing = landing_point(missions.load(data_file("circuit.plan")), home.lat, home.lon)
    res = Result(rows, summarise(rows, [], math.nan), None, [], math.nan)
    return flight_figures(res, landing, 0, None)[0]


def test_a_flight_that_is_not_a_success_keeps_its_csv_and_ulog_and_a_draw_out_of_range_is_refused(
        fmu_path: Path, tmp_path: Path) -> None:
    """A mission cut short by the time limit is a completed flight that is not a success: its CSV and PX4's ULog
    are kept (runs/<id>.csv, .ulg) and the summary points at both; a distribution of an autopilot parameter
    that draws outside PX4's range is refused with the study file, naming the key, before any flight."""
    study = load_study(study_file(tmp_path, """
        [study]
        name = "{name}"
        kind = "sitl"
        figures = ["success", "crashed", "wall_time", "instance"]
        [sitl]
        autopilot = "px4"
        time_limit = 30.0
        """, "short"))
    out = tmp_path / "out"
    res = run_study(study, out, fmu=fmu_path, workers=1)
    (r,) = res.records
    assert r.status == "ok" and r.figures["success"] == 0.0 and r.figures["crashed"] == 0.0, (r.error, r.note)
    assert r.note.startswith("the mission did not end within 30 s"), r.note
    csv, ulg = out / "runs" / f"{r.id}.csv", out / "runs" / f"{r.id}.ulg"
    from tailsitter_fmu.simulation import read_result

    t = read_result(csv)["time"]
    assert 30.0 < t[-1] - t[0] < 60.0                           # the flight up to the limit (and PX4's boot)
    assert ulog_parameters(ulg)["MC_PITCH_P"] == pytest.approx(
        px4_params.parse(data_file("mavion-px4.params").read_text())["MC_PITCH_P"])
    md = (out / "campaign.md").read_text()
    assert f"python -m viewer {csv}" in md and f"PX4's log: {ulg}" in md

    with pytest.raises(StudyError) as e:      # a draw PX4 would refuse: the study's error, before any flight
        load_study(study_file(tmp_path, """
        [study]
        name = "{name}"
        kind = "sitl"
        samples = 1
        [sitl]
        autopilot = "px4"
        [vary."ap.MPC_THR_HOVER"]
        dist = "uniform"
        low = 0.9
        high = 1.0
        """, "drawn"))
    assert e.value.key == "vary.ap.MPC_THR_HOVER.dist" and "outside PX4's range 0.1 to 0.8" in str(e.value), e.value
    assert not (tmp_path / "out2").exists()
