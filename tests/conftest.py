"""Shared fixtures.  The FMUs are built from the working tree once for every state of its sources:
``built_fmus`` builds them into pytest's cache, keyed on a hash of the sources and the toolchains,
under a file lock, so that pytest-xdist's workers (scripts/test.sh runs ``-n auto``) and later
sessions share one build (docs/testing.md, "Adding a test")."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "test-artifacts"
# what the FMUs are built from: their hash names the build
BUILD_INPUTS = ("fmu_src", "fmubuild", "tailsitter_fmu", "build.py", "setup.py", "requirements.txt", "pyproject.toml")
TOOLCHAINS = ("gcc", "x86_64-w64-mingw32-gcc")
KEEP_BUILDS = 2  # source states kept in the cache (the newest)

# A suite started with SIGINT ignored (a background job of a script, nohup) would pass that on to every command
# it starts, and Python then never raises KeyboardInterrupt: the tests of Ctrl-C would see the command fly on.
# The suite's own processes take SIGINT back, so that their children start with it as a user's shell gives it.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def source_hash() -> str:
    """SHA-256 of the build's inputs (the files git would commit under BUILD_INPUTS, with their
    paths, tracked or new), the compilers' versions and this Python's."""
    h = hashlib.sha256()
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", *BUILD_INPUTS],
                             cwd=ROOT, capture_output=True, check=True).stdout
        files = sorted({f for f in out.decode().split("\0") if f})
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: every file there
        files = sorted(str(p.relative_to(ROOT)) for d in BUILD_INPUTS for p in ([ROOT / d] if (ROOT / d).is_file()
                       else (ROOT / d).rglob("*")) if p.is_file() and "__pycache__" not in p.parts)
    for f in files:
        p = ROOT / f
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(f.encode() + b"\0" + p.read_bytes() + b"\0")
    for cc in TOOLCHAINS:
        try:
            h.update(subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.encode())
        except OSError:
            h.update(f"no {cc}".encode())
    h.update(sys.version.encode())
    return h.hexdigest()[:20]


@contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (flock: released when the process ends, even by a crash)."""
    import fcntl

    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def shared_build(cache: Path, key: str, build) -> Path:  # type: ignore[no-untyped-def]
    """``cache/key``: made once by ``build(directory)`` under a lock, reused by every process after."""
    cache.mkdir(parents=True, exist_ok=True)
    done = cache / key
    with file_lock(cache / f"{key}.lock"):
        if not (done / ".complete").is_file():
            tmp = cache / f"{key}.tmp-{os.getpid()}"
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            build(tmp)
            (tmp / ".complete").write_text(key + "\n")
            shutil.rmtree(done, ignore_errors=True)
            tmp.rename(done)
            older = sorted((d for d in cache.iterdir() if d.is_dir() and d.name != key and ".tmp-" not in d.name),
                           key=lambda d: d.stat().st_mtime)
            for d in older[:max(0, len(older) - (KEEP_BUILDS - 1))]:
                shutil.rmtree(d, ignore_errors=True)
                (cache / f"{d.name}.lock").unlink(missing_ok=True)
        os.utime(done)
    return done


def _build_all(directory: Path) -> None:
    out = directory / "TailSitter.fmu"
    proc = subprocess.run([sys.executable, str(ROOT / "build.py"), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        pytest.fail(f"build.py failed:\n{proc.stdout}\n{proc.stderr}")


@pytest.fixture(scope="session")
def built_fmus(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(TailSitter.fmu, TailSitter-fmi3.fmu): FMI 2.0 and 3.0, every platform, with the controller
    FMUs, the system files and the compiled master beside them, built by ``python build.py`` once per
    state of the sources (pytest's cache ``.pytest_cache/d/fmus/<hash>/``; without the cache plugin, the
    run's shared temp dir).  Tests must not write into that directory."""
    plugin_cache = getattr(request.config, "cache", None)   # (absent with -p no:cacheprovider)
    cache = plugin_cache.mkdir("fmus") if plugin_cache is not None else tmp_path_factory.getbasetemp().parent / "fmus"
    d = shared_build(Path(cache), source_hash(), _build_all)
    return d / "TailSitter.fmu", d / "TailSitter-fmi3.fmu"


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


# The files that take the longest (docs/testing.md, measured with --durations), collected first: with
# pytest-xdist's --dist loadfile each file runs whole on one worker, so a long file started last would
# keep one worker busy after the others are done.  test_long_run (which needs the FMUs) first, so that
# one worker builds them while the other runs the set-up and wheel tests, which do not need them.
# Order only: no test depends on it.
SLOW_FIRST = ("test_long_run.py", "test_install.py", "test_wheel.py", "test_platforms.py", "test_sitl_flight.py",
              "test_identify_sitl.py", "test_controller_fmu.py", "test_closed_loop.py", "test_logs.py",
              "test_viewer_browser.py", "test_sitl_faults.py")


def pytest_addoption(parser: pytest.Parser) -> None:
    from sitl_support import COMPONENTS

    for c in COMPONENTS.values():
        parser.addoption(f"--{c.key}", metavar="PATH", help=f"{c.what} for the tests that need it (sets ${c.env}; "
                         "otherwise: " + ", ".join(w.removeprefix("no ") for w in c.looked.split(", ")[1:]) + ")")


def pytest_configure(config: pytest.Config) -> None:
    """The markers requires_ardupilot, requires_px4 (a test that flies against that build: skipped with how
    to provide it when it is not here, failed when $TAILSITTER_REQUIRE_SITL=1: tests/sitl_support.py), and
    --ardupilot/--px4 given to pytest passed on to the tests and the commands they start."""
    from sitl_support import COMPONENTS

    for c in COMPONENTS.values():
        config.addinivalue_line("markers", f"requires_{c.key}: needs {c.what} (--{c.key} or ${c.env}); skipped "
                                "without it, failed without it when $TAILSITTER_REQUIRE_SITL=1")
        given = config.getoption(c.key)
        if given:
            os.environ[c.env] = str(Path(given).expanduser().resolve())


def pytest_runtest_setup(item: pytest.Item) -> None:
    from sitl_support import COMPONENTS, require

    for key in COMPONENTS:
        if item.get_closest_marker(f"requires_{key}") is not None:
            require(key)


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda it: rank.get(it.path.name, len(SLOW_FIRST)))   # stable: the rest keep their order


@dataclass
class ArduPilotFlight:
    """A flight of the real ArduPlane SITL binary against the FMU through ``tailsitter-fmu sitl ardupilot``."""

    csv: Path           # the bridge's result CSV (the FMU's outputs and inputs, phase, ap_mode, ap_mission_seq)
    bin: Path           # ArduPilot's own DataFlash log
    stdout: str
    stderr: str
    returncode: int


def fly_ardupilot(out: Path, instance: int, *extra: str, fmu: Path | None = None) -> ArduPilotFlight:
    """``tailsitter-fmu sitl ardupilot --mission circuit --out OUT -I INSTANCE EXTRA...`` in a subprocess (the
    test is skipped without the ArduPlane SITL binary, tests/sitl_support.py ``require``)."""
    from sitl_support import require

    require("ardupilot")
    cmd = [sys.executable, "-m", "tailsitter_fmu", "sitl", "ardupilot", "--mission", "circuit", "--out", str(out),
           "-I", str(instance), *(["--fmu", str(fmu)] if fmu else []), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    return ArduPilotFlight(out, out.with_suffix(".bin"), proc.stdout, proc.stderr, proc.returncode)


@pytest.fixture(scope="session")
def ardupilot_binary() -> Path:
    """The ArduPlane SITL binary (tests/sitl_support.py ``require``: skipped, or failed under CI, without it)."""
    from sitl_support import require

    return require("ardupilot")


@pytest.fixture(scope="session")
def ardupilot_flight(ardupilot_binary: Path, fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> ArduPilotFlight:
    """The shipped circuit (VTOL take-off, transition, circuit, VTOL landing) flown once per run (shared by the
    run's xdist workers; tests must not write into its directory) in still air by the real ArduPlane SITL binary (--ardupilot, $TAILSITTER_ARDUPLANE, or ../shared/ardupilot/): every
    test that uses it needs that binary (``ardupilot_binary``, asked for before the FMU is built)."""
    from sitl_support import instance

    def fly(directory: Path) -> None:
        f = fly_ardupilot(directory / "circuit.csv", instance(10), fmu=fmu_path)
        (directory / "outcome.json").write_text(json.dumps({"stdout": f.stdout, "stderr": f.stderr,
                                                            "returncode": f.returncode}))

    # one flight for the whole run: the xdist workers share it (each would fly its own otherwise)
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    d = shared_build(shared / "flights", f"ardupilot-circuit-{fmu_path.parent.name}", fly)
    out = json.loads((d / "outcome.json").read_text())
    return ArduPilotFlight(d / "circuit.csv", d / "circuit.bin", out["stdout"], out["stderr"], out["returncode"])
