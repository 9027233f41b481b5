"""The reference controller in C (TailSitterController.fmu) flies what the Python controller flies.

* every built-in scenario, Python controller (flight/runner.py) against the controller FMU
  (flight/closed_loop.py, same design): the same trajectories to round-off.  Not bit for bit: numpy
  does the 4 x 15 gain product, the 3 x 3 rotations and the Newton solve in BLAS/LAPACK (fused
  multiply-adds, other summation orders), the force trim evaluates the FMU's own wrench where the
  Python evaluates trim.equilibrium_forces (the same equations, other operation order); measured
  differences: positions 4e-14 m, commands 6e-12 rad/s, pitch 8e-11 rad (near 90 deg, asin);
* the two masters (compiled C, Python ctypes) run the same FMI calls: bit for bit equal;
* the default controller FMU (build.py: one schedule for all built-in profiles) flies the
  transition like the runner, in FMPy by a plain two-FMU master loop (FMI 2.0 and FMI 3.0);
* the system files (dist/TailSitterClosedLoop.ssp, dist/OspSystemStructure.xml) run in libcosim
  (Jacobi: the controller's commands reach the plant one step later) and the hover-transition-
  cruise-back flight happens, within a few mm of the runner's trajectory.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.controller_variables import ACTUATORS, OBSERVED
from tailsitter_fmu.flight import closed_loop, scenarios
from tailsitter_fmu.simulation import unpack
from tailsitter_fmu.systems import flight

ANGLES = {"roll", "pitch", "yaw", "ref_roll", "ref_pitch", "ref_yaw", "alpha", "beta"}


def differences(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Largest |a - b| per column (angles modulo 2 pi; NaN where both are NaN, else a failure)."""
    out = {}
    for c in a.dtype.names:
        x, y = a[c], b[c]
        assert np.array_equal(np.isnan(x), np.isnan(y)), c
        d = np.abs(x - y)
        if c in ANGLES:
            d = np.abs((x - y + np.pi) % (2 * np.pi) - np.pi)
        out[c] = float(np.max(np.where(np.isnan(x), 0.0, d)))
    return out


@pytest.fixture(scope="module")
def controller_path(fmu_path: Path) -> Path:
    p = fmu_path.with_name("TailSitterController.fmu")
    assert p.is_file() and p.with_name("TailSitterController-fmi3.fmu").is_file(), "build.py writes both"
    return p


@pytest.fixture(scope="module")
def controller(controller_path: Path):
    u = unpack(controller_path)
    yield u
    u.close()


@pytest.fixture(scope="module")
def python_runs(unpacked, artifacts_dir: Path) -> dict[str, scenarios.ScenarioResult]:
    (artifacts_dir / "closed_loop_differences.txt").unlink(missing_ok=True)
    return {name: scenarios.run(scenarios.load(name), fmu=unpacked) for name in scenarios.KINDS}


@pytest.mark.parametrize("name", scenarios.KINDS)
def test_every_builtin_scenario_flies_the_same_in_c_as_in_python(name: str, python_runs, unpacked, controller,
                                                                 artifacts_dir: Path) -> None:
    a = python_runs[name]
    b = closed_loop.run(scenarios.load(name), fmu=unpacked, controller=controller, master="c")
    pos_tol, rel_tol, metric_tol = 1e-9, 1e-8, 1e-7
    if name == "mission":
        # The touchdown bounces (the contact switches on and off five times in 0.4 s): each switch
        # amplifies the round-off (1e-14 m before it, 1e-11 m one step after, 5e-8 m at the end).
        # Up to the touchdown the trajectories agree to round-off; the whole flight to 1e-6 m.
        g = a.result["ground_force"] > 0.0
        t = a.result["time"]
        down = int(np.argmax(g & (t > 5.0)))
        assert down > 0, "the mission touches down"
        d = differences(a.result[:down], b.result[:down])
        assert max(d[c] for c in ("pos_n", "pos_e", "pos_d")) < 1e-9, d
        pos_tol, rel_tol, metric_tol = 1e-6, 1e-4, 1e-5   # rates: 3e-5 rad/s after the bounces
    d = differences(a.result, b.result)
    if name == "mission":   # the contact force's channels (stiff: 2e-4 relative after the bounces) aside
        d = {c: v for c, v in d.items() if not c.startswith(("accel_", "angacc_", "F_", "M_", "ground_force"))}
    scale = {c: max(1.0, float(np.nanmax(np.abs(a.result[c])))) for c in a.result.dtype.names}
    worst = max(d[c] / scale[c] for c in d)
    with open(artifacts_dir / "closed_loop_differences.txt", "a") as f:
        f.write(f"{name}: positions {max(d[c] for c in ('pos_n', 'pos_e', 'pos_d')):.2e} m, commands "
                f"{max(d[c] for c in ACTUATORS):.2e}, worst relative {worst:.2e} "
                f"({max(d, key=lambda c: d[c] / scale[c])})\n")
    assert max(d[c] for c in ("pos_n", "pos_e", "pos_d")) < pos_tol, d
    assert worst < rel_tol, sorted(d.items(), key=lambda kv: -kv[1] / scale[kv[0]])[:5]
    for k, v in a.metrics.items():
        assert b.metrics[k] == pytest.approx(v, rel=metric_tol, abs=1e-9), k
    if name == "deadstick":   # after the cut the controller outputs nothing and has no setpoint
        cut = a.plan.cut
        assert np.all(b.result["omega1"][cut] == 0.0) and np.all(np.isnan(b.result["ref_pitch"][cut]))


def test_the_c_and_the_python_master_make_the_same_calls(unpacked, controller) -> None:
    sc = scenarios.load("turn")
    a = closed_loop.run(sc, fmu=unpacked, controller=controller, master="c")
    b = closed_loop.run(sc, fmu=unpacked, controller=controller, master="python")
    for c in a.result.dtype.names:
        np.testing.assert_array_equal(a.result[c], b.result[c], err_msg=c)


def test_per_run_data_files_need_no_data_in_the_fmu(unpacked, controller, tmp_path: Path) -> None:
    """closed_loop gives the controller its own resource location (a data file per run); FMPy's
    default instantiation of a controller FMU without resources/controller.dat is refused, naming it."""
    broken = tmp_path / "TailSitterController.fmu"
    with zipfile.ZipFile(controller.path) as a, zipfile.ZipFile(broken, "w") as b:
        for item in a.infolist():
            if item.filename != "resources/controller.dat":
                b.writestr(item, a.read(item.filename))
    d = closed_loop.design(scenarios.load("hover"), unpacked, closed_loop.prepare(scenarios.load("hover")))
    u = unpack(broken)
    try:
        # the per-run data file goes into its own resource location: the FMU's own is not needed ...
        r = closed_loop.fly(d, unpacked, u, master="c")
        assert r["pos_d"][-1] == pytest.approx(-50.0, abs=0.5)
        # ... but a flight through the FMU's resources (FMPy's default instantiation) is refused
        from tailsitter_fmu.simulation import Instance

        log: list = []
        with pytest.raises(Exception):
            Instance(u, name="c", log=log)
        assert any("cannot open" in m and "controller.dat" in m for _, _, m in log), log
    finally:
        u.close()


# --- a plain two-FMU master loop in FMPy, FMI 2.0 and 3.0 ------------------------------------------------

def fmpy_loop(plant_fmu: Path, ctl_fmu: Path, version: int, tmp: Path, stop: float) -> dict[str, np.ndarray]:
    """Both FMUs as FMPy slaves, Gauss-Seidel (the controller first), the start values of the system
    file's parameter set: what any hand-wired master does."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    f = flight(ctl_fmu, 1)
    slaves, vrs = {}, {}
    for key, path in (("plant", plant_fmu), ("ctl", ctl_fmu)):
        md = read_model_description(str(path))
        d = extract(str(path), unzipdir=str(tmp / key))
        vrs[key] = {v.name: v.valueReference for v in md.modelVariables}
        cls, token = (FMU2Slave, md.guid) if version == 2 else (FMU3Slave, md.instantiationToken)
        s = cls(guid=token, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=key)
        s.instantiate()
        slaves[key] = s
    p, c = slaves["plant"], slaves["ctl"]
    set_r = (lambda s, v, x: s.setReal(v, x)) if version == 2 else (lambda s, v, x: s.setFloat64(v, x))
    get_r = (lambda s, v: s.getReal(v)) if version == 2 else (lambda s, v: s.getFloat64(v))
    set_i = (lambda s, v, x: s.setInteger(v, x)) if version == 2 else (lambda s, v, x: s.setInt32(v, x))
    for s in (p, c):
        if version == 2:
            s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    for k, v in f.plant.items():
        (set_i if isinstance(v, int) else set_r)(p, [vrs["plant"][k]], [v])
    set_i(c, [vrs["ctl"]["profile"]], [1])
    for s in (p, c):
        s.exitInitializationMode()
    obs_p, obs_c = [vrs["plant"][n] for n in OBSERVED], [vrs["ctl"][n] for n in OBSERVED]
    act_c, act_p = [vrs["ctl"][n] for n in ACTUATORS], [vrs["plant"][n] for n in ACTUATORS]
    rec = ["pos_n", "pos_e", "pos_d", "airspeed", "pitch"]
    rec_vr = [vrs["plant"][n] for n in rec]
    n = int(round((stop - f.start) / f.step))
    out = np.zeros((n + 1, len(rec)))
    try:
        for k in range(n + 1):
            t = f.start + k * f.step
            set_r(c, obs_c, get_r(p, obs_p))
            c.doStep(t, f.step)
            set_r(p, act_p, get_r(c, act_c))
            out[k] = get_r(p, rec_vr)
            if k < n:
                p.doStep(t, f.step)
    finally:
        for s in (p, c):
            s.terminate()
            s.freeInstance()
    return {name: out[:, j] for j, name in enumerate(rec)}


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_two_fmu_loop_flies_the_transition_like_the_runner(version: int, fmu_path: Path, fmu3_path: Path,
                                                                 controller_path: Path, python_runs,
                                                                 tmp_path: Path) -> None:
    """The default controller FMU (profile 1 = transition; one schedule for all built-in profiles,
    whose knots at and below the transition's are the runner's) in a hand-written FMPy loop."""
    plant, ctl = (fmu_path, controller_path) if version == 2 else (
        fmu3_path, controller_path.with_name("TailSitterController-fmi3.fmu"))
    got = fmpy_loop(plant, ctl, version, tmp_path, stop=35.0)
    ref = python_runs["transition"].result
    for c in ("pos_n", "pos_e", "pos_d"):
        assert np.max(np.abs(got[c] - ref[c])) < 1e-9, c
    assert np.max(np.abs(got["airspeed"] - ref["airspeed"])) < 1e-9


# --- the system files in libcosim --------------------------------------------------------------------------

def libcosim_run(execution, n: int) -> dict[str, np.ndarray]:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    idx = {s.name.decode(): s.index for s in execution.slave_infos()}
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(idx["plant"])}
    obs = CosimObserver.create_time_series(buffer_size=n + 10)   # the default keeps the first 10,000 samples
    execution.add_observer(obs)
    names = ("pos_n", "pos_e", "pos_d", "airspeed", "pitch", "vel_n", "vel_e", "vel_d")
    for nm in names:
        obs.start_time_series(idx["plant"], value_reference=vr[nm], variable_type=CosimVariableType.REAL)
    assert execution.step(n), "libcosim step failed"
    out = {}
    for nm in names:
        times, _, values = obs.time_series_real_samples(idx["plant"], vr[nm], from_step=0, sample_count=n + 1)
        out[nm] = np.asarray(values, dtype=float)
        out["time"] = np.asarray(times, dtype=float) * 1e-9
    return out


def check_transition_flown(r: dict[str, np.ndarray], ref: np.ndarray) -> float:
    """Hover, transition to 12 m/s cruise, back-transition with its climb, hover: returns the largest
    position distance from the runner's trajectory."""
    t = r["time"]
    n = t.size
    cruise = (t > 13.0) & (t < 21.0)
    assert np.all(np.abs(r["airspeed"][cruise] - 12.0) < 0.1), "no 12 m/s cruise"
    assert np.degrees(r["pitch"][cruise]).max() < 15.0, "not in wing-borne flight during the cruise"
    end = t > 33.0
    assert np.all(np.degrees(r["pitch"][end]) > 85.0) and np.all(r["airspeed"][end] < 0.2), "not back in hover"
    assert -r["pos_d"][-1] == pytest.approx(61.5, abs=0.2)   # 50 m + the 11.5 m climb of the back-transition
    assert r["pos_n"][-1] == pytest.approx(204.0, abs=0.2)
    return float(np.max(np.sqrt(sum((r[c] - ref[c][:n]) ** 2 for c in ("pos_n", "pos_e", "pos_d")))))


@pytest.mark.parametrize("kind", ["ssp", "osp"])
def test_libcosim_flies_the_system_files(kind: str, fmu_path: Path, python_runs, artifacts_dir: Path) -> None:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    dist = fmu_path.parent
    path = dist / ("TailSitterClosedLoop.ssp" if kind == "ssp" else "OspSystemStructure.xml")
    assert path.is_file(), "build.py writes the system files beside the FMUs"
    ex = (CosimExecution.from_ssp_file(str(path)) if kind == "ssp"
          else CosimExecution.from_osp_config_file(str(path)))
    r = libcosim_run(ex, 3500)
    worst = check_transition_flown(r, python_runs["transition"].result)
    with open(artifacts_dir / "closed_loop_differences.txt", "a") as f:
        f.write(f"libcosim {kind}: largest distance from the runner {worst:.2e} m\n")
    assert worst < 0.02   # one step (10 ms) of command delay: a few mm


def test_the_system_files_say_what_they_fly(fmu_path: Path, controller_path: Path) -> None:
    dist = fmu_path.parent
    with zipfile.ZipFile(dist / "TailSitterClosedLoop.ssp") as z:
        assert set(z.namelist()) == {"SystemStructure.ssd", "resources/TailSitter.fmu",
                                     "resources/TailSitterController.fmu"}
        ssd = z.read("SystemStructure.ssd").decode()
    from lxml import etree

    root = etree.fromstring(ssd.encode())
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    conns = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in root.iterfind(".//ssd:Connection", ns)}
    assert conns == {("plant", n, "controller", n) for n in OBSERVED} | {("controller", n, "plant", n) for n in ACTUATORS}
    values = {p.get("name"): p[0].get("value") for p in root.iterfind(".//ssv:Parameter", ns)}
    assert float(values["pitch0"]) == pytest.approx(math.pi / 2) and float(values["pos_d0"]) == -50.0
    assert values["profile"] == "1" and not any(n.startswith("wind") for n in values)
    exp = root.find("ssd:DefaultExperiment", ns)
    assert float(exp.get("stopTime")) == 35.0
    osp = (dist / "OspSystemStructure.xml").read_text()
    assert 'source="TailSitter.fmu"' in osp and 'source="TailSitterController.fmu"' in osp


def test_libcosim_flies_the_mission_from_a_system_file_of_profile_5(fmu_path: Path, controller_path: Path,
                                                                    python_runs, tmp_path: Path) -> None:
    """The mission (profile 5) needs the plant's actuator lags and ground contact: the data file's
    profile carries them, the system file sets them, and libcosim flies it from the pad and back onto
    it (still air; the runner flies it in light turbulence, hence the tens of cm between the two)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from tailsitter_fmu.systems import write_ssp

    log_output_level(CosimLogLevel.ERROR)
    f = flight(controller_path, 5)
    assert f.plant["actuator_dynamics"] == 1 and f.plant["ground_contact"] == 1
    ex = CosimExecution.from_ssp_file(str(write_ssp(tmp_path / "mission.ssp", fmu_path, controller_path, profile=5)))
    n = int(round((f.stop - f.start) / f.step))
    r = libcosim_run(ex, n)
    ref = python_runs["mission"].result
    k = np.rint(r["time"] / f.step).astype(int)   # the runner's samples at libcosim's times
    assert np.allclose(ref["time"][k], r["time"]) and r["time"][-1] > ref["time"][-1] - 0.02
    assert -r["pos_d"].min() > 20.0 and np.hypot(r["vel_n"], r["vel_e"]).max() > 10.0   # climbed out, cruised
    dist = np.sqrt(sum((r[c] - ref[c][k]) ** 2 for c in ("pos_n", "pos_e", "pos_d")))
    assert dist.max() < 0.5
    assert np.hypot(r["pos_n"][-1], r["pos_e"][-1]) < 0.05 and r["pos_d"][-1] == pytest.approx(ref["pos_d"][0], abs=1e-3)
    assert np.abs(r["vel_d"][-100:]).max() < 1e-3   # standing on the pad


@pytest.mark.parametrize("profile, error, message", [
    (0, ValueError, "profile 0 is not one of 1 .. 5"), (6, ValueError, "profile 6 is not one of 1 .. 5"),
    (1.5, TypeError, "profile = 1.5 must be an integer"), (True, TypeError, "profile = True must be an integer"),
    ("2", TypeError, "profile = '2' must be an integer"),
])
def test_system_files_refuse_a_bad_profile_and_write_nothing(profile, error, message: str, fmu_path: Path,
                                                               controller_path: Path, tmp_path: Path) -> None:
    from tailsitter_fmu.systems import write_osp, write_ssp

    for write, name in ((write_ssp, "x.ssp"), (write_osp, "x.xml")):
        with pytest.raises(error, match=message):
            write(tmp_path / name, fmu_path, controller_path, profile=profile)
    assert list(tmp_path.iterdir()) == []


def test_system_files_need_both_fmus_and_keep_the_mode_of_the_file_they_replace(fmu_path: Path, controller_path: Path,
                                                                                 tmp_path: Path) -> None:
    from tailsitter_fmu.systems import write_osp, write_ssp

    with pytest.raises(FileNotFoundError, match="no-such.fmu: no such FMU"):
        write_osp(tmp_path / "x.xml", tmp_path / "no-such.fmu", controller_path)
    with pytest.raises(OSError, match="does not exist"):
        write_ssp(tmp_path / "missing" / "x.ssp", fmu_path, controller_path)
    assert list(tmp_path.iterdir()) == []
    out = tmp_path / "x.ssp"
    out.write_bytes(b"old")
    out.chmod(0o640)
    write_ssp(out, fmu_path, controller_path, profile=np.int64(2))
    assert zipfile.is_zipfile(out) and (out.stat().st_mode & 0o777) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["x.ssp"]   # no temporary file left
