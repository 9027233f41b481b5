"""Scenario files: built-ins and the documented example load; typos and impossible requests get a
clear error naming the problem BEFORE any simulation (no FMU instance, exit 2, no output file)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tailsitter_fmu import linearize, simulation
from tailsitter_fmu.flight import runner, scenarios
from tailsitter_fmu.cli import main
from tailsitter_fmu.flight.scenarios import ScenarioError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def no_fmu(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Any attempt to instantiate or unpack the FMU is recorded and fails the test."""
    calls: list[str] = []

    def refuse(*a, **k):
        calls.append("Instance")
        raise AssertionError("an FMU instance was created before validation finished")

    def refuse_unpack(*a, **k):
        calls.append("unpack")
        raise AssertionError("the FMU was unpacked before validation finished")

    for mod in (runner, linearize, simulation):
        monkeypatch.setattr(mod, "Instance", refuse, raising=False)
    monkeypatch.setattr(runner, "unpack", refuse_unpack)
    return calls


BASE = '[scenario]\nkind = "transition"\n'
BAD: dict[str, tuple[str, str]] = {
    # name: (file text, a piece of the expected message)
    "unknown key": (BASE + "[transition]\ncruise_sped = 12.0\n", "unknown key 'cruise_sped' in [transition] (did you mean 'cruise_speed'?)"),
    "misspelt kind": ('[scenario]\nkind = "transiton"\n', "unknown scenario kind 'transiton' (did you mean 'transition'?)"),
    "unknown table": (BASE + "[gusts]\nspeed = 3.0\n", "unknown table [gusts] (did you mean 'gust'?)"),
    "table of another kind": (BASE + "[turn]\nspeed = 12.0\n", "table [turn] does not apply to kind = 'transition'"),
    "unknown parameter": (BASE + "[parameters]\nmas = 0.5\n", "unknown parameter 'mas'"),
    "invalid parameter": (BASE + "[parameters]\nmass = -0.5\n", "'mass' = -0.5 must be > 0"),
    "initial state in parameters": (BASE + "[parameters]\npitch0 = 0.1\n", "pitch0 is set by the scenario"),
    "beyond the envelope": (BASE + "[transition]\ncruise_speed = 45.0\n", "cruise_speed = 45 m/s is beyond the phi-trim envelope"),
    "negative duration": (BASE + "[transition]\ncruise_time = -1.0\n", "cruise_time = -1 must be >= 0"),
    "zero ramp": (BASE + "[transition]\naccel_time = 0.0\n", "accel_time = 0 must be > 0"),
    "step zero": ('[scenario]\nkind = "hover"\nstep = 0.0\n', "step = 0 must be > 0"),
    "step negative": ('[scenario]\nkind = "hover"\nstep = -0.01\n', "step = -0.01 must be > 0"),
    "step too coarse": ('[scenario]\nkind = "hover"\nstep = 0.5\n', "too coarse"),
    "gust beyond reason": ('[scenario]\nkind = "hover"\n[gust]\nspeed = 40.0\n', "[gust] speed = 40 m/s is beyond reason"),
    "NaN": (BASE + "[transition]\ncruise_speed = nan\n", "cruise_speed = nan is not a finite number"),
    "infinite": ('[scenario]\nkind = "hover"\n[hover]\nduration = inf\n', "duration = inf is not a finite number"),
    "string for a number": (BASE + '[transition]\ncruise_speed = "fast"\n', "cruise_speed = 'fast' is not a number"),
    "no kind": ("[scenario]\nstep = 0.01\n", "has no kind"),
    "no scenario table": ("[transition]\ncruise_speed = 12.0\n", "missing table [scenario]"),
    "bank too steep": ('[scenario]\nkind = "turn"\n[turn]\nturn_rate_deg = 80.0\n', "needs a bank of"),
    "tail gust in hover": ('[scenario]\nkind = "hover"\n[gust]\nspeed = 5.0\nfrom_deg = 180.0\n',
                           "the air would come from behind at 4.92 m/s (more than 2 m/s): the controller flies with the "
                           "belly into the wind only, and its heading law cannot turn it there in time"),
    "tail gust, heading law off": ('[scenario]\nkind = "hover"\n[gust]\nspeed = 5.0\nfrom_deg = 180.0\n[controller]\n'
                                   'weathervane = false\n', "the air would come from behind at 5.00 m/s (more than 2 m/s): "
                                   "this controller flies with the belly into the wind only and its heading law is off"),
    "steady tail wind rising too fast": ('[scenario]\nkind = "hover"\n[wind]\nspeed = 5.0\nfrom_deg = 180.0\nrise = 2.0\n',
                                         "its heading law cannot turn it there in time"),
    "steady wind beyond reason": ('[scenario]\nkind = "hover"\n[wind]\nspeed = 12.0\n', "[wind] speed = 12 m/s is beyond reason"),
    "steady wind and gust": ('[scenario]\nkind = "hover"\n[wind]\nspeed = 6.0\n', "[gust] speed + [wind] speed = 11 m/s"),
    "steady wind negative rise": ('[scenario]\nkind = "hover"\n[wind]\nspeed = 3.0\nrise = -1.0\n', "[wind] rise = -1 must be >= 0"),
    "unknown controller key": ('[scenario]\nkind = "hover"\n[controller]\nweathervain = true\n',
                               "unknown key 'weathervain' in [controller] (did you mean 'weathervane'?)"),
    "weathervane not a boolean": ('[scenario]\nkind = "hover"\n[controller]\nweathervane = 1\n',
                                  "[controller] weathervane = 1 must be true or false"),
    "heading law hysteresis": ('[scenario]\nkind = "hover"\n[controller]\nrelease_speed = 2.0\n',
                               "[controller] release_speed = 2 m/s must be below engage_speed = 1 m/s"),
    "heading law negative rate": ('[scenario]\nkind = "hover"\n[controller]\nmax_rate_deg = -5.0\n',
                                  "[controller] max_rate_deg = -5 must be > 0"),
    "unknown turbulence table key": (BASE + '[turbulence]\nintensty = "light"\n',
                                     "unknown key 'intensty' in [turbulence] (did you mean 'intensity'?)"),
    "unknown turbulence intensity": (BASE + '[turbulence]\nintensity = "moderat"\n',
                                     "[turbulence] intensity = 'moderat': unknown turbulence intensity (did you mean 'moderate'?)"),
    "turbulence intensity not a string": (BASE + '[turbulence]\nintensity = 3\n', "[turbulence] intensity = 3 must be a string"),
    "negative turbulence": (BASE + '[turbulence]\nwind_20ft = -1.0\n', "[turbulence] wind_20ft = -1.0 must be >= 0"),
    "NaN turbulence": (BASE + '[turbulence]\nwind_20ft = nan\n', "[turbulence] wind_20ft = nan is not a finite number"),
    "negative turbulence scale": (BASE + '[turbulence]\nintensity = "light"\nscale = -1.0\n', "[turbulence] scale = -1.0 must be >= 0"),
    "turbulence beyond severe": (BASE + '[turbulence]\nintensity = "severe"\nscale = 1.5\n', "beyond the handbook's severe intensity"),
    "turbulence without intensity": (BASE + '[turbulence]\nseed = 3\n', "[turbulence] has no intensity"),
    "turbulence seed not an integer": (BASE + '[turbulence]\nintensity = "light"\nseed = 1.5\n',
                                       "[turbulence] seed = 1.5 must be an integer >= 0"),
    "turbulence negative seed": (BASE + '[turbulence]\nintensity = "light"\nseed = -2\n', "seed = -2 must be an integer >= 0"),
    "turbulence exceedance not a curve": (BASE + '[turbulence]\nwind_20ft = 5.0\nexceedance = 0.5\n',
                                          "exceedance = 0.5 is not a curve of MIL-F-8785C Fig. 7"),
    "turbulence none with numbers": (BASE + '[turbulence]\nintensity = "none"\nwind_20ft = 5.0\n', "turns the turbulence off"),
    "turbulence aloft without exceedance": ('[scenario]\nkind = "deadstick"\naltitude = 1000.0\n[turbulence]\nwind_20ft = 5.0\n',
                                            "the flight reaches 3281 ft above the ground, where the Dryden intensity comes "
                                            "from the medium/high-altitude curves: give exceedance"),
    "too long": ('[scenario]\nkind = "hover"\n[hover]\nduration = 1e6\n', "total duration"),
    "bad TOML": ('[scenario\nkind = "hover"\n', "is not valid TOML"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_file_python_api(case: str, tmp_path: Path, no_fmu: list[str]) -> None:
    text, expected = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as e:
        scenarios.run(scenarios.load(path), fmu=tmp_path / "never-opened.fmu")
    assert expected in str(e.value)
    assert str(path) in str(e.value) or case == "bad TOML" or "bad.toml" in str(e.value)
    assert no_fmu == []


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_file_cli_exit_2_no_output(case: str, tmp_path: Path, no_fmu: list[str], capsys) -> None:
    text, expected = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "result.csv"
    assert main(["simulate", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and expected in err and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == [path]
    assert no_fmu == []


@pytest.mark.parametrize("argv,expected", [
    (["hoover"], "unknown scenario 'hoover' (did you mean 'hover'?)"),
    (["hover", "--step", "0"], "step = 0 must be > 0"),
    (["hover", "--step", "-1"], "step = -1 must be > 0"),
    (["hover", "--step", "nan"], "is not a finite number"),
    (["hover", "--set", "bogus=1"], "unknown parameter 'bogus'"),
    (["hover", "--set", "mass=-1"], "must be > 0"),
    (["transition", "--set", "kf=1e-6"], "cannot hover within its actuator limits: phi-trim at pitch 90 deg needs omega = 1514"),
    (["transition", "--set", "delta_max=0.2"], "cruise_speed = 12 m/s: the level-flight trim (phi-trim) at this speed is outside"),
    (["missing.toml"], "cannot read scenario file"),
    (["hover", "--params", "/nonexistent/params.toml"], "cannot read parameter file"),
])
def test_bad_command_line(argv: list[str], expected: str, tmp_path: Path, no_fmu: list[str], capsys) -> None:
    out = tmp_path / "result.csv"
    assert main(["simulate", *argv, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert expected in err, err
    assert not out.exists()
    assert no_fmu == []


def test_unwritable_output_fails_before_flying(tmp_path: Path, no_fmu: list[str], capsys) -> None:
    assert main(["simulate", "hover", "--out", str(tmp_path / "no" / "such" / "dir.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert no_fmu == []


@pytest.mark.parametrize("name", scenarios.KINDS)
def test_builtin_scenarios_load_and_validate(name: str) -> None:
    sc = scenarios.load(name)
    assert sc.kind == name and sc.step == 0.01
    p, table = scenarios.validate(sc)
    assert table.v_max > 30
    assert (scenarios.SCENARIO_DIR / f"{name}.toml").is_file()


def test_defaults_and_overrides() -> None:
    sc = scenarios.from_dict({"scenario": {"kind": "hover"}})
    assert sc.gust.speed == 5.0 and sc.spec.duration == 20.0  # the hover default is the gust case
    sc = scenarios.from_dict({"scenario": {"kind": "transition"}, "transition": {"cruise_speed": 15},
                              "parameters": {"mass": 0.45}})
    assert sc.spec.cruise_speed == 15.0 and sc.gust.speed == 0.0
    assert sc.params()["mass"] == 0.45
    assert sc.with_step(0.005).step == 0.005


def test_docs_example_is_a_valid_scenario(tmp_path: Path) -> None:
    """The scenario file shown in docs/control.md is accepted as written."""
    text = (ROOT / "docs" / "control.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", text, flags=re.S)
    assert blocks, "docs/control.md has no ```toml example"
    for i, b in enumerate(blocks):
        p = tmp_path / f"example{i}.toml"
        p.write_text(b)
        scenarios.validate(scenarios.load(p))


def test_simulate_help_lists_every_builtin_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    """`simulate --help` names the built-in scenarios from the built-in files themselves (mission was
    missing from a hand-kept list), and every name it lists loads."""
    files = sorted(p.stem for p in scenarios.SCENARIO_DIR.glob("*.toml"))
    assert sorted(scenarios.builtin_names()) == files and "mission" in files
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    listed = re.search(r"SCENARIO (\S+(?: \| \S+)+)", text)
    assert listed, text
    names = listed.group(1).split(" | ")
    assert names[-1] == "path/to/file.toml" and names[:-1] == list(scenarios.builtin_names()), names
    for n in names[:-1]:
        assert scenarios.load(n).kind in scenarios.KINDS
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "mission" in capsys.readouterr().out


def test_an_unknown_scenario_name_lists_the_builtin_ones() -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario 'misson' \(did you mean 'mission'\?\).*"
                                            r"hover, transition, turn, deadstick, mission"):
        scenarios.load("misson")
