"""Study files and the Python API: parsing, validation before anything runs, sampling, run ids.

No Dask here (tests/test_sweep.py runs studies on clusters).
"""

from __future__ import annotations

import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu import cli
from tailsitter_fmu.parameters import default_parameters
from tailsitter_fmu.studies.kinds import (KINDS, SCENARIO_COMMON, SCENARIO_EXTRA, SCENARIO_METRICS, FmuSpec,
                                          ScenarioSpec, TrimSpec)
from tailsitter_fmu.studies.study import DERIVED, Study, StudyError, Vary, load_study, run_id, study_from_dict

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "studies"
NOMINAL = default_parameters()


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


TRIM_HEAD = """[study]
name = "t"
kind = "trim"
[trim]
n = 10
"""


# --- the examples ------------------------------------------------------------------------------------

def _shipped_studies() -> list:
    """Every study file under examples/studies/; a sitl study names the autopilot build it flies, which is
    looked for as it loads (marked: skipped without that build, required in CI)."""
    import tomllib

    out = []
    for p in sorted(EXAMPLES.rglob("*.toml")):
        t = tomllib.loads(p.read_text())
        marks = []
        if t.get("study", {}).get("kind") == "sitl":
            marks = [pytest.mark.requires_px4 if t.get("sitl", {}).get("autopilot") == "px4"
                     else pytest.mark.requires_ardupilot]
        out.append(pytest.param(p, marks=marks, id=str(p.relative_to(EXAMPLES))))
    return out


@pytest.mark.parametrize("path", _shipped_studies())
def test_every_shipped_study_loads_and_plans(path: Path) -> None:
    """Every study file under examples/studies/ (the ones docs/sweeps.md and docs/sitl.md tell users to run)
    loads, and plans as many runs as it says."""
    st = load_study(path)
    plan = st.plan()
    assert len(plan) == st.n_runs > 0 and len({r.id for r in plan}) == len(plan)


@pytest.mark.requires_ardupilot   # (a sitl study looks for its ArduPlane as it loads)
def test_the_lean_limit_study_flies_the_wind_limit_study_s_directions() -> None:
    """lean_limit.toml's 4 and 5 m/s flights have wind_limit.toml's 8 directions (its 2500 row, docs/sitl.md)."""
    lean, limit = load_study(EXAMPLES / "mavion" / "lean_limit.toml"), load_study(EXAMPLES / "mavion" / "wind_limit.toml")
    dirs = {round(r.values["wind.from_deg"], 9) for r in lean.plan()}
    assert len(dirs) == 8 and dirs == {round(r.values["wind.from_deg"], 9) for r in limit.plan()}
    assert {r.values["ap.Q_ANGLE_MAX"] for r in lean.plan()} == {3000.0, 3500.0}


def test_examples_load_and_plan():
    cg = load_study(EXAMPLES / "cg_vs_elevon.toml")
    assert cg.kind == "trim" and cg.figures == ("peak_delta_deg", "max_speed")
    assert cg.varied == ("cg_shift", "xi_m") and not cg.is_random
    assert cg.n_runs == len(cg.plan()) == 49
    ht = load_study(EXAMPLES / "hold_trim.toml")
    assert ht.kind == "fmu" and ht.is_random and ht.n_runs == 4 * 6
    mc = load_study(EXAMPLES / "transition_monte_carlo.toml")
    assert mc.kind == "scenario" and mc.computation.name == "transition"
    assert set(mc.varied) == {"mass", "Jxx", "Jyy", "Jzz", "kf", "Cd0", "gust.speed"}
    plan = mc.plan()
    assert len(plan) == 100
    for v in ("mass", "Jxx", "Jyy", "Jzz", "kf", "Cd0"):  # +-20 % of the nominal
        x = np.array([r.values[v] for r in plan]) / NOMINAL[v]
        assert x.min() >= 0.8 and x.max() <= 1.2 and x.max() - x.min() > 0.3
    g = np.array([r.values["gust.speed"] for r in plan])
    assert g.min() >= 0.0 and g.max() <= 4.0
    tt = load_study(EXAMPLES / "transition_turbulence.toml")
    assert tt.kind == "scenario" and tt.varied == ("turbulence.scale", "turbulence.seed") and not tt.is_random
    assert tt.computation.settings == {"turbulence.intensity": "moderate", "turbulence.rise": 8.0}
    plan = tt.plan()
    assert len(plan) == 24 and {r.values["turbulence.seed"] for r in plan} == set(map(float, range(1, 9)))
    sc = KINDS["scenario"].scenario(tt.tasks(plan[:1])[0].spec)
    assert sc.turbulence.intensity == "moderate" and sc.turbulence.scale == 0.5 and sc.turbulence.seed == 1


def test_dry_run_prints_the_plan(capsys):
    assert cli.main(["sweep", str(EXAMPLES / "cg_vs_elevon.toml"), "--out", "/nonexistent/x", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "49 runs" in out and "cg_shift" in out


# --- sampling and ids ----------------------------------------------------------------------------------

def test_grid_is_full_factorial_in_order():
    s = Study("g", "trim", TrimSpec(n=5), vary=(Vary.grid("xi_m", [0.5, 0.6]), Vary.grid("kf", [4e-6, 5e-6, 6e-6])))
    plan = s.validate().plan()
    assert [(r.values["xi_m"], r.values["kf"]) for r in plan] == [
        (0.5, 4e-6), (0.5, 5e-6), (0.5, 6e-6), (0.6, 4e-6), (0.6, 5e-6), (0.6, 6e-6)]
    assert [r.index for r in plan] == list(range(6)) and all(r.sample is None for r in plan)
    assert len({r.id for r in plan}) == 6


def test_draws_reproducible_from_seed_and_stable_under_extension():
    def study(seed=3, samples=50, extra=()):
        return Study("r", "trim", TrimSpec(n=5), seed=seed, samples=samples,
                     vary=(Vary.normal("mass", std=0.05, relative=True), *extra)).validate()

    a, b = study().plan(), study().plan()
    assert [r.id for r in a] == [r.id for r in b] and [r.values for r in a] == [r.values for r in b]
    assert [r.values for r in study(seed=4).plan()] != [r.values for r in a]
    # more samples: the first draws are the same runs (resume reuses them)
    assert [r.id for r in study(samples=80).plan()[:50]] == [r.id for r in a]
    # another varied quantity does not change this one's draws
    m2 = [r.values["mass"] for r in study(extra=(Vary.uniform("kf", 0.9, 1.1, relative=True),)).plan()]
    assert m2 == [r.values["mass"] for r in a]
    m = np.array(m2) / NOMINAL["mass"]
    assert abs(m.mean() - 1.0) < 0.03 and 0.03 < m.std() < 0.07


def test_distributions_and_relative():
    n = 4000
    u = Vary.uniform("kf", 0.8, 1.2, relative=True).draw(NOMINAL["kf"], 1, n) / NOMINAL["kf"]
    assert u.min() >= 0.8 and u.max() <= 1.2
    ln = Vary.lognormal("Cd0", mean=0.1, std=0.02).draw(0.1, 1, n)
    assert ln.min() > 0 and abs(ln.mean() - 0.1) < 0.002 and abs(ln.std() - 0.02) < 0.002
    nr = Vary.normal("Cd0", std=0.01).draw(0.1, 1, n)  # mean defaults to the nominal
    assert abs(nr.mean() - 0.1) < 0.001
    g = Vary.grid("mass", [0.9, 1.1], relative=True).points(NOMINAL["mass"])
    assert g == [0.9 * NOMINAL["mass"], 1.1 * NOMINAL["mass"]]


def test_run_id_is_a_hash_of_the_values():
    assert run_id({"a": 1.0, "b": 2.0}) == run_id({"b": 2.0, "a": 1.0})
    assert run_id({"a": 1.0}) != run_id({"a": 1.0 + 2**-40})
    assert re.fullmatch(r"[0-9a-f]{16}", run_id({"mass": 0.5}))


def test_cg_shift_moves_every_arm():
    s = Study("c", "trim", TrimSpec(n=5), vary=(Vary.grid("cg_shift", [0.01]),)).validate()
    (t,) = s.tasks(s.plan())
    for k in DERIVED["cg_shift"].moves:
        assert t.overrides[k] == pytest.approx(NOMINAL[k] - 0.01)


def test_settings_of_the_computation_can_vary():
    s = Study("f", "fmu", FmuSpec(duration=1.0), vary=(Vary.grid("theta_deg", [20.0, 40.0]),)).validate()
    assert [t.spec.theta_deg for t in s.tasks(s.plan())] == [20.0, 40.0]
    assert all("theta_deg" not in t.overrides for t in s.tasks(s.plan()))


# --- validation: API ------------------------------------------------------------------------------------

@pytest.mark.parametrize("vary, match", [
    (Vary.grid("mas", [0.4]), r"unknown parameter 'mas' \(did you mean 'mass'\?\)"),
    (Vary.grid("mass", []), "empty grid"),
    (Vary.uniform("mass", 0.5, 0.4), "low = 0.5 must be < high = 0.4"),
    (Vary.uniform("mass", 0.5, 0.5), "must be < high"),
    (Vary.normal("mass", std=0.0), "std = 0.0 must be > 0"),
    (Vary.normal("mass", std=-1.0), "must be > 0"),
    (Vary("mass", dist="gaussian", std=0.1), r"unknown distribution 'gaussian'"),
    (Vary.grid("mass", [0.4, math.nan]), "not a finite number"),
    (Vary.normal("mass", std=math.nan), "not a finite number"),
    (Vary.grid("mass", [0.4, 0.4]), "appears twice"),
    (Vary.grid("Jxy", [1.0], relative=True), "nominal value of 'Jxy' is 0"),
    (Vary.grid("mass", [0.4, -0.1]), r"grid point mass = -0.1 is a vehicle the FMU rejects: parameter 'mass'"),
    (Vary.grid("Cla", [6.0, -10.0]), r"grid point Cla = -10 .* Phi .* not positive definite"),
    (Vary.uniform("mass", -2.0, -1.0), r"centre of the distributions \(mass = -1.5\) .* rejects"),
    (Vary.normal("solver", std=0.5), "integer parameter"),
])
def test_api_validation(vary, match):
    s = Study("bad", "trim", TrimSpec(n=5), vary=(vary,), samples=None if vary.is_grid else 10)
    with pytest.raises(StudyError, match=match):
        s.validate()


def test_api_validation_of_the_study():
    with pytest.raises(StudyError, match=r"unknown kind 'trimm' \(did you mean 'trim'\?\)"):
        Study("k", "trimm").validate()
    with pytest.raises(StudyError, match=r"unknown figure 'max_sped' .*did you mean 'max_speed'"):
        Study("f", "trim", figures=("max_sped",)).validate()
    with pytest.raises(StudyError, match="samples .* is required"):
        Study("s", "trim", vary=(Vary.normal("mass", std=0.01),)).validate()
    with pytest.raises(StudyError, match="only meaningful with a random"):
        Study("s", "trim", vary=(Vary.grid("mass", [0.4]),), samples=5).validate()
    with pytest.raises(StudyError, match="nominal vehicle is rejected: parameter 'mass'"):
        Study("m", "trim", parameters={"mass": -1.0}).validate()
    with pytest.raises(StudyError, match="Phi .* not positive definite"):
        Study("p", "trim", parameters={"Cd0": -0.5}).validate()
    with pytest.raises(StudyError, match="reversed range"):
        Study("r", "trim", TrimSpec(theta_min_deg=50, theta_max_deg=10)).validate()
    with pytest.raises(StudyError, match="unknown mode 'hold'"):
        Study("m", "fmu", FmuSpec(mode="hold")).validate()
    with pytest.raises(StudyError, match="not a whole number of steps"):
        Study("m", "fmu", FmuSpec(duration=1.005, step=0.01)).validate()
    with pytest.raises(StudyError, match="moves ac_offset"):
        Study("c", "trim", vary=(Vary.grid("cg_shift", [0.0]), Vary.grid("ac_offset", [-0.02]))).validate()


# --- validation: files (file:line:key) and the CLI (exit 2, nothing written) ------------------------------

TURB_HEAD = """[study]
name = "t"
kind = "scenario"
[scenario]
name = "hover"
[scenario.turbulence]
intensity = "light"
"""

BAD_FILES = [
    ("unknown parameter", TRIM_HEAD + "[vary.mas]\ngrid = [0.4, 0.5]\n", 6,
     r"vary\.mas: unknown parameter 'mas' \(did you mean 'mass'\?\)"),
    ("empty grid", TRIM_HEAD + "[vary.mass]\ngrid = []\n", 7, r"vary\.mass\.grid: empty grid"),
    ("empty range", TRIM_HEAD + "[vary.mass]\ngrid = {low = 0.4, high = 0.4, n = 3}\n", 7, "empty range"),
    ("bad distribution", TRIM_HEAD.replace("kind", "samples = 3\nkind") + "[vary.mass]\ndist = \"gauss\"\nstd = 0.1\n", 8,
     r"vary\.mass\.dist: unknown distribution 'gauss'"),
    ("nan", TRIM_HEAD + "[vary.mass]\ngrid = [0.4, nan]\n", 7, "nan is not a finite number"),
    ("low >= high", TRIM_HEAD.replace("kind", "samples = 4\nkind") + "[vary.kf]\ndist = \"uniform\"\nlow = 2\nhigh = 1\n",
     9, r"vary\.kf\.low: low = 2.0 must be < high = 1.0"),
    ("std <= 0", TRIM_HEAD.replace("kind", "samples = 4\nkind") + "[vary.kf]\ndist = \"normal\"\nstd = 0\n", 9,
     r"std = 0.0 must be > 0"),
    ("unknown key", TRIM_HEAD.replace("kind", "samples = 4\nkind") + "[vary.kf]\ndist = \"normal\"\nsigma = 1\n", 9,
     r"unknown key 'sigma'"),
    ("unknown figure", TRIM_HEAD.replace("kind = \"trim\"", "kind = \"trim\"\nfigures = [\"speed\"]"), 4,
     r"study\.figures: unknown figure 'speed'"),
    ("unknown kind", "[study]\nname = \"x\"\nkind = \"trimm\"\n", 3, r"unknown kind 'trimm' \(did you mean 'trim'\?\)"),
    ("indefinite Phi", TRIM_HEAD + "[vary.Cla]\ngrid = [6.0, -20.0]\n", 6, "not positive definite"),
    ("mass <= 0 for every sample", TRIM_HEAD + "[parameters]\nmass = -0.4\n", 7, "nominal vehicle is rejected"),
    ("toml syntax", TRIM_HEAD + "[vary.mass\ngrid = [1]\n", 6, "not valid TOML"),
    ("unknown table", TRIM_HEAD + "[varry.mass]\ngrid = [1]\n", 6, r"unknown table \[varry\] \(did you mean 'vary'\?\)"),
    ("unknown scenario", "[study]\nname = \"s\"\nkind = \"scenario\"\n[scenario]\nname = \"transit\"\n", 5,
     r"unknown scenario 'transit'"),
    ("unknown scenario setting", "[study]\nname = \"s\"\nkind = \"scenario\"\n[scenario]\nname = \"hover\"\n"
     "[scenario.gust]\nsped = 1.0\n", 7, r"unknown scenario setting 'gust.sped' \(did you mean 'gust.speed'\?\)"),
    ("varied unknown scenario setting", "[study]\nname = \"s\"\nkind = \"scenario\"\n[scenario]\nname = \"hover\"\n"
     "[vary.\"gust.sped\"]\ngrid = [1.0]\n", 6, r"unknown parameter or scenario setting 'gust.sped'"),
    ("misspelt turbulence intensity", TURB_HEAD.replace('"light"', '"lihgt"'), 7,
     r"intensity = 'lihgt': unknown turbulence intensity \(did you mean 'light'\?\)"),
    ("seed from a distribution", TURB_HEAD.replace("kind", "samples = 3\nkind") + "[vary.\"turbulence.seed\"]\n"
     "dist = \"uniform\"\nlow = 0\nhigh = 100\n", 10, r"'turbulence.seed' is an integer setting: use a grid"),
    ("seed not an integer", TURB_HEAD + "[vary.\"turbulence.seed\"]\ngrid = [1, 2.5]\n", 9,
     r"'turbulence.seed' is an integer setting; 2.5 is not an integer"),
    ("seed of no turbulence", "[study]\nname = \"s\"\nkind = \"scenario\"\n[scenario]\nname = \"hover\"\n"
     "[vary.\"turbulence.seed\"]\ngrid = [1, 2]\n", 7, r"turbulence.seed = 1.0: \[turbulence\] has no intensity"),
    ("turbulence beyond severe", TURB_HEAD + "[vary.\"turbulence.scale\"]\ngrid = [1.0, 4.0]\n", 9,
     r"turbulence.scale = 4.0: \[turbulence\] scale = 4 is beyond reason"),
    ("weathervane not a boolean", TURB_HEAD + "[scenario.controller]\nweathervane = \"yes\"\n", 9,
     r"\[controller\] weathervane = 'yes' must be true or false"),
]


@pytest.mark.parametrize("label, text, line, match", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_study_files(tmp_path, label, text, line, match):
    p = write(tmp_path, text)
    with pytest.raises(StudyError, match=match) as e:
        load_study(p)
    assert str(e.value).startswith(f"{p}:{line}: "), str(e.value)
    assert e.value.line == line


@pytest.mark.parametrize("label, text, line, match", BAD_FILES[:6] + BAD_FILES[10:12],
                         ids=[b[0] for b in BAD_FILES[:6] + BAD_FILES[10:12]])
def test_cli_rejects_bad_study_before_anything(tmp_path, capsys, label, text, line, match):
    p = write(tmp_path, text)
    out = tmp_path / "results"
    assert cli.main(["sweep", str(p), "--out", str(out), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {p}:{line}: ") and re.search(match, err), err
    assert not out.exists()


def test_cli_user_errors(tmp_path, capsys):
    assert cli.main(["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "cannot read the study file" in capsys.readouterr().err
    p = write(tmp_path, TRIM_HEAD)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    assert cli.main(["sweep", str(p), "--out", str(tmp_path / "busy"), "--workers", "0"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert cli.main(["sweep", str(p), "--out", str(tmp_path / "o2"), "--workers", "0", "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()
    assert cli.main(["sweep", str(p), "--out", str(tmp_path / "o3"), "--keep-trajectories"]) == 2
    assert "no trajectories" in capsys.readouterr().err


def test_nested_vary_table_is_a_dotted_name(tmp_path):
    text = ("[study]\nname = \"s\"\nkind = \"scenario\"\n[scenario]\nname = \"hover\"\n"
            "[vary.gust.speed]\ngrid = [1.0, 2.0]\n")
    s = load_study(write(tmp_path, text))
    assert s.varied == ("gust.speed",)
    assert [t.spec.settings for t in s.tasks(s.plan())] == [{"gust.speed": 1.0}, {"gust.speed": 2.0}]


def test_from_dict_is_the_api():
    s = study_from_dict({"study": {"name": "x", "kind": "trim"}, "vary": {"xi_m": {"grid": [0.5, 0.7]}}}).validate()
    assert s == Study("x", "trim", vary=(Vary.grid("xi_m", [0.5, 0.7]),))


# --- the scenario kind is wired to the scenarios module ---------------------------------------------------

def test_scenario_metric_names_follow_the_runner():
    """The figure names per scenario kind are those scenarios.compute_metrics assigns."""
    from tailsitter_fmu.flight import scenarios

    from tailsitter_fmu.flight import metrics

    src = inspect.getsource(scenarios.compute_metrics) + inspect.getsource(metrics.mission_metrics)
    assigned = set(re.findall(r'm\["(\w+)"\]\s*=', src)) | set(re.findall(r'"(\w+)":', src.split("m: dict")[1].split("}")[0]))
    ours = set(SCENARIO_COMMON) | {m for ms in SCENARIO_METRICS.values() for m in ms}
    assert ours == assigned
    assert set(SCENARIO_METRICS) == set(scenarios.KINDS)


def test_scenario_kind_runs_through_the_real_runner(fmu_path):
    """One short hover scenario, in-process: figures from the runner plus success/peak figures."""
    from tailsitter_fmu.studies.sweep import run_serial

    kind = KINDS["scenario"]
    figs = ("success", "max_position_error", "peak_elevon_deg", "peak_omega") + SCENARIO_METRICS["hover"]
    s = Study("h", "scenario", ScenarioSpec(name="hover", settings={"hover.duration": 1.0, "gust.speed": 1.0}),
              vary=(Vary.grid("mass", [0.438]),), figures=figs).validate()
    assert set(figs) <= set(kind.available_figures(s.computation))
    (rec,) = run_serial(s, fmu_path)
    assert rec.status == "ok", rec.error
    assert rec.figures["success"] == 1.0 and 0 < rec.figures["peak_omega"] <= NOMINAL["omega_max"]
    assert all(rec.figures[f] is not None for f in figs)


def test_scenario_kind_varies_the_turbulence_seed_and_fixes_strings_and_booleans(fmu_path):
    """A short hover in light turbulence, two seeds: two different flights (the seed reaches the runner),
    with the intensity (a string) and the heading law switch (a boolean) set by the study."""
    from tailsitter_fmu.studies.sweep import run_serial

    spec = ScenarioSpec(name="hover", settings={"hover.duration": 3.0, "gust.speed": 0.0, "turbulence.rise": 0.5,
                                                "turbulence.intensity": "light", "controller.weathervane": False})
    s = Study("t", "scenario", spec, vary=(Vary.grid("turbulence.seed", [1.0, 2.0]),),
              figures=("success", "max_position_error")).validate()
    a, b = run_serial(s, fmu_path)
    assert a.status == b.status == "ok", (a.error, b.error)
    assert a.figures["max_position_error"] != b.figures["max_position_error"]
    task = s.tasks(s.plan())[1]
    sc = KINDS["scenario"].scenario(task.spec)
    assert sc.turbulence.seed == 2 and sc.turbulence.intensity == "light" and not sc.controller.weathervane


def test_fmu_kind_deadstick_reaches_the_terminal_speed_of_lemma_III_1(fmu_path):
    """The fmu kind end to end: a dead-stick fall from hover ends at sqrt(2 m g / (rho S Cd0))."""
    from tailsitter_fmu.flight.scenarios import terminal_speed
    from tailsitter_fmu.studies.sweep import run_serial

    s = Study("ds", "fmu", FmuSpec(mode="deadstick", theta_deg=90.0, duration=30.0),
              vary=(Vary.grid("mass", [0.438, 0.5]),), figures=("terminal_speed", "attitude_change_deg")).validate()
    for rec in run_serial(s, fmu_path):
        assert rec.status == "ok", rec.error
        expected = terminal_speed({**NOMINAL, "mass": rec.values["mass"]})
        assert rec.figures["terminal_speed"] == pytest.approx(expected, rel=1e-4)
        assert rec.figures["attitude_change_deg"] == pytest.approx(180.0, abs=0.01)  # nose down
