"""Shared fixtures: the FMU is built once per test session from the working tree."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(TailSitter.fmu, TailSitter-fmi3.fmu): FMI 2.0 and 3.0, every platform, built once per session
    by ``python build.py`` into a temp dir."""
    out = tmp_path_factory.mktemp("fmu") / "TailSitter.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "build.py"), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        pytest.fail(f"build.py failed:\n{proc.stdout}\n{proc.stderr}")
    return out, out.with_name("TailSitter-fmi3.fmu")


@pytest.fixture(scope="session")
def fmu_path(built_fmus: tuple[Path, Path]) -> Path:
    """Path of a freshly built TailSitter.fmu (FMI 2.0, every platform)."""
    return built_fmus[0]


@pytest.fixture(scope="session")
def fmu3_path(built_fmus: tuple[Path, Path]) -> Path:
    """Path of a freshly built TailSitter-fmi3.fmu (FMI 3.0, every platform)."""
    return built_fmus[1]


@pytest.fixture(autouse=True, scope="session")
def private_cache(tmp_path_factory: pytest.TempPathFactory):
    """The controller's disk cache of linearisations in a temporary directory for the whole session
    (also inherited by Dask workers): never the user's cache, never the repo."""
    mp = pytest.MonkeyPatch()
    mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="session")
def unpacked(fmu_path: Path):
    """The built FMU extracted once for the whole session."""
    from tailsitter_fmu.simulation import unpack

    u = unpack(fmu_path)
    yield u
    u.close()


@pytest.fixture(scope="session")
def mission_flight(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory):
    """The built-in ``mission`` flown once per session, end to end through the command line
    (``python -m tailsitter_fmu simulate mission --out m.csv``): (ScenarioResult rebuilt from the CSV
    it wrote, the CSV's path, the printed summary).  The result is the CSV's (exact: FMPy writes
    shortest round-trip numbers); plan and metrics are recomputed from the scenario, as the command did."""
    import contextlib
    import io

    from tailsitter_fmu.cli import main
    from tailsitter_fmu.flight import scenarios
    from tailsitter_fmu.simulation import read_result

    out = tmp_path_factory.mktemp("mission") / "m.csv"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        rc = main(["simulate", "mission", "--out", str(out), "--fmu", str(fmu_path), "--no-progress"])
    assert rc == 0, text.getvalue()
    sc = scenarios.load("mission")
    p, table = scenarios.validate(sc)
    pl = scenarios.plan(sc, table, p)
    csv = read_result(out)
    r = np.zeros(csv.size, dtype=scenarios.RESULT_DTYPE)
    for name in r.dtype.names:
        r[name] = csv[name]
    res = scenarios.ScenarioResult(scenario=sc, result=r, plan=pl, metrics=scenarios.compute_metrics(sc, r, pl, p),
                                   params=p)
    return res, out, text.getvalue()


@dataclass
class ArduPilotFlight:
    """A flight of the real ArduPlane SITL binary against the FMU through ``tailsitter-fmu sitl ardupilot``."""

    csv: Path           # the bridge's result CSV (the FMU's outputs and inputs, phase, ap_mode, ap_mission_seq)
    bin: Path           # ArduPilot's own DataFlash log
    stdout: str
    stderr: str
    returncode: int


def fly_ardupilot(out: Path, instance: int, *extra: str, fmu: Path | None = None) -> ArduPilotFlight:
    """``tailsitter-fmu sitl ardupilot --mission circuit --out OUT -I INSTANCE EXTRA...`` in a subprocess."""
    cmd = [sys.executable, "-m", "tailsitter_fmu", "sitl", "ardupilot", "--mission", "circuit", "--out", str(out),
           "-I", str(instance), *(["--fmu", str(fmu)] if fmu else []), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    return ArduPilotFlight(out, out.with_suffix(".bin"), proc.stdout, proc.stderr, proc.returncode)


@pytest.fixture(scope="session")
def ardupilot_flight(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> ArduPilotFlight:
    """The shipped circuit (VTOL take-off, transition, circuit, VTOL landing) flown once per session in still
    air by the real ArduPlane SITL binary (../shared/ardupilot/, or $TAILSITTER_ARDUPLANE)."""
    from sitl_support import instance

    return fly_ardupilot(tmp_path_factory.mktemp("ardupilot") / "circuit.csv", instance(10), fmu=fmu_path)
