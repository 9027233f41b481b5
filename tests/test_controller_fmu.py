"""TailSitterController.fmu as an FMU: its modelDescriptions, its data file (resources/controller.dat:
strict validation, every refusal naming the file and the problem), its semantics (a sample at the
start of each step, outputs held, no feedthrough; profile or command inputs), FMU states that
continue bitwise, and the `controller` command that re-designs it for another vehicle."""

from __future__ import annotations

import math
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from tailsitter_fmu import controller_variables as CV
from tailsitter_fmu.flight import controller_export as X
from tailsitter_fmu.flight import scenarios
from tailsitter_fmu.flight.masters import ControllerInstance
from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import FMUError, unpack
from tailsitter_fmu.variables import VEHICLE_PARAMETERS

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ctl_fmus(fmu_path: Path) -> dict[int, Path]:
    return {2: fmu_path.with_name("TailSitterController.fmu"), 3: fmu_path.with_name("TailSitterController-fmi3.fmu")}


@pytest.fixture(scope="module")
def ctl(ctl_fmus):
    u = unpack(ctl_fmus[2])
    yield u
    u.close()


@pytest.fixture(scope="module")
def data(ctl_fmus) -> bytes:
    with zipfile.ZipFile(ctl_fmus[2]) as z:
        return z.read("resources/controller.dat")


@pytest.fixture(scope="module")
def transition(unpacked) -> scenarios.ScenarioResult:
    return scenarios.run(scenarios.load("transition"), fmu=unpacked)


@pytest.mark.parametrize("version", [2, 3])
def test_model_descriptions_are_valid_and_follow_the_table(ctl_fmus, version: int) -> None:
    fmu = ctl_fmus[version]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.modelExchange is None and md.coSimulation is not None
    assert not md.coSimulation.providesDirectionalDerivative and md.coSimulation.canGetAndSetFMUstate
    got = {v.name: (v.valueReference, v.causality) for v in md.modelVariables if v.name != "time"}
    assert got == {v.name: (v.vr, v.causality) for v in CV.VARIABLES}
    outs = [u for u in md.outputs]
    assert outs and all(not u.dependencies for u in outs)   # no direct feedthrough
    names = zipfile.ZipFile(fmu).namelist()
    assert "resources/controller.dat" in names and "sources/ctl_law.c" in names and "sources/vehicle_eqs.h" in names


def test_both_controller_fmus_carry_every_platform(ctl_fmus) -> None:
    bins = {v: {n for n in zipfile.ZipFile(f).namelist() if n.startswith("binaries/") and not n.endswith("/")}
            for v, f in ctl_fmus.items()}
    assert bins[2] == {"binaries/linux64/TailSitterController.so", "binaries/win64/TailSitterController.dll",
                       "binaries/darwin64/TailSitterController.dylib"}
    assert bins[3] == {f"binaries/{t}/TailSitterController.{e}" for t, e in (
        ("x86_64-linux", "so"), ("aarch64-linux", "so"), ("x86_64-windows", "dll"), ("x86_64-darwin", "dylib"),
        ("aarch64-darwin", "dylib"))}


def test_the_connections_are_one_to_one_by_name() -> None:
    from tailsitter_fmu import variables as V

    assert set(CV.OBSERVED) <= set(V.OUTPUTS) and set(CV.ACTUATORS) <= set(V.INPUTS)
    assert [v for v in CV.OUTPUTS if v in V.INPUTS] == list(CV.ACTUATORS)


def test_the_default_data_file_is_the_python_design(data: bytes) -> None:
    d = X.read(data)
    p = default_parameters()
    assert d.vehicle == {k: float(p[k]) for k in VEHICLE_PARAMETERS}
    assert [prof.name for prof in d.profiles] == ["transition", "hover-gust", "climbing-turn", "deadstick", "mission"]
    assert d.settings["weathervane"] == 1.0 and d.settings["position_clip"] == 3.0 and d.settings["wind_tau"] == 0.0
    assert np.all(np.diff(d.V) > 0) and d.V[0] == 0.0 and d.V[-1] >= 14.0
    assert d.trim[0, 2] == pytest.approx(hover_omega(p), rel=1e-9)   # hover trim: omega of phi-trim at 90 deg
    assert d.K.shape == (d.V.size, 4, 15)


# --- the data file: refusals ----------------------------------------------------------------------------

def blocks(data: bytes) -> list[tuple[bytes, str, int, int, bytes]]:
    out, pos = [], 16
    (n,) = struct.unpack_from("<I", data, 12)
    for _ in range(n):
        kind, nl = struct.unpack_from("<cB", data, pos)
        name = data[pos + 2:pos + 2 + nl].decode()
        rows, cols = struct.unpack_from("<II", data, pos + 2 + nl)
        size = rows * cols * 8 if kind == b"d" else rows
        out.append((kind, name, rows, cols, data[pos + 10 + nl:pos + 10 + nl + size]))
        pos += 10 + nl + size
    return out


def pack(bl, version: int = X.VERSION) -> bytes:
    body = X.MAGIC + struct.pack("<II", version, len(bl)) + b"".join(
        struct.pack("<cB", k, len(n)) + n.encode() + struct.pack("<II", r, c) + p for k, n, r, c, p in bl)
    return body + struct.pack("<I", zlib.crc32(body))


def edit(data: bytes, name: str, fn) -> bytes:
    """The file with block ``name``'s float table passed through fn (a valid CRC)."""
    out = []
    for k, n, r, c, p in blocks(data):
        if n == name:
            a = np.frombuffer(p, "<f8").reshape(r, c).copy()
            a = fn(a)
            r, c, p = a.shape[0], a.shape[1], a.astype("<f8").tobytes()
        out.append((k, n, r, c, p))
    return pack(out)


def set_cell(i: int, j: int, v: float):
    def f(a):
        a[i, j] = v
        return a
    return f


def instantiate(ctl, tmp: Path, blob: bytes | None, params: dict | None = None, start_time: float = 0.0):
    res = tmp / "res"
    res.mkdir(exist_ok=True)
    if blob is not None:
        (res / "controller.dat").write_bytes(blob)
    return ControllerInstance(ctl, res, params or {}, start_time=start_time)


def _settings_index(name: str) -> int:
    return X.SETTINGS.index(name)


BAD = {
    "missing": (lambda d: None, "cannot open"),
    "empty": (lambda d: b"", "truncated"),
    "truncated": (lambda d: d[:-100], "checksum mismatch"),
    "one bit flipped": (lambda d: d[:5000] + bytes([d[5000] ^ 1]) + d[5001:], "checksum mismatch"),
    "not a data file": (lambda d: b"PK\x03\x04" + d[4:], "bad magic"),
    "another version": (lambda d: pack(blocks(d), version=1), "format version 1"),
    "NaN in the gains": (lambda d: edit(d, "gains", set_cell(3, 7, float("nan"))), "table 'gains': row 4, column 8 is not finite"),
    "inf in a profile": (lambda d: edit(d, "profile.2", set_cell(10, 1, float("inf"))), "table 'profile.2': row 11"),
    "wrong shape": (lambda d: edit(d, "trim", lambda a: a[:, :3]), "table 'trim' is"),
    "airspeeds not increasing": (lambda d: edit(d, "gains", set_cell(2, 0, 0.5)), "table 'gains': row 3: the first column must increase"),
    "heading-law hysteresis": (lambda d: edit(d, "settings", set_cell(0, _settings_index("release_speed"), 2.0)),
                               "release_speed = 2 must be below engage_speed"),
    "a vehicle the FMU refuses": (lambda d: edit(d, "vehicle", set_cell(0, VEHICLE_PARAMETERS.index("mass"), -1.0)),
                                  "vehicle: parameter mass = -1 must be > 0"),
    "cut not 0 or 1": (lambda d: edit(d, "profile.1", set_cell(5, X.PROFILE_COLUMNS.index("cut"), 0.5)), "cut = 0.5 must be 0 or 1"),
    "vehicle table of another version": (lambda d: pack([(k, n, r + 1, c, p.replace(b"mass,", b"masse,"))
                                                         if n == "vehicle.names" else (k, n, r, c, p)
                                                         for k, n, r, c, p in blocks(d)]), "'vehicle.names' does not list mass"),
    "plant settings not a text": (lambda d: pack([(b"d", n, 1, 1, struct.pack("<d", 1.0)) if n == "profile.5.plant"
                                                  else (k, n, r, c, p) for k, n, r, c, p in blocks(d)]),
                                  "'profile.5.plant' must be a text"),
    "unknown block": (lambda d: pack(blocks(d) + [(b"s", "extra", 2, 1, b"hi")]), "unknown block 'extra'"),
    "a profile missing": (lambda d: pack([b for b in blocks(d) if b[1] not in ("profile.2", "profile.2.name", "profile.2.plant")]),
                          "unknown block 'profile.3'"),
}


BAD.update({
    "a name stored as a table": (lambda d: pack([(b"d", n, 1, 1, struct.pack("<d", 1.0)) if n == "profile.2.name"
                                                else (k, n, r, c, p) for k, n, r, c, p in blocks(d)]),
                                 "'profile.2.name' must be a text"),
    "the description stored as a table": (lambda d: pack([(b"d", n, 1, 1, struct.pack("<d", 1.0)) if n == "description"
                                                         else (k, n, r, c, p) for k, n, r, c, p in blocks(d)]),
                                          "'description' must be a text"),
})

# what the Python reader (controller_export.read, behind write_fmu and the system files) says for each
PY_MESSAGES = {
    "missing": None, "empty": "bad magic or truncated", "truncated": "checksum mismatch",
    "one bit flipped": "checksum mismatch", "not a data file": "bad magic", "another version": "format version 1",
    "NaN in the gains": "table 'gains': row 4, column 8 is not finite", "inf in a profile": "table 'profile.2': row 11",
    "wrong shape": "table 'trim' is", "airspeeds not increasing": "table 'gains': the first column must increase",
    "heading-law hysteresis": None, "a vehicle the FMU refuses": None,   # the FMU's rules: fmi2Instantiate
    "cut not 0 or 1": "table 'profile.1': cut must be 0 or 1", "vehicle table of another version": "'vehicle.names' does not list mass",
    "unknown block": "unknown block 'extra'", "a profile missing": "'profile.3' without the profiles before it",
    "plant settings not a text": "'profile.5.plant' must be a text", "a name stored as a table": "'profile.2.name' must be a text",
    "the description stored as a table": "'description' must be a text",
}


assert set(PY_MESSAGES) == set(BAD)


@pytest.mark.parametrize("case", [c for c, m in PY_MESSAGES.items() if m is not None])
def test_the_python_reader_refuses_what_the_fmu_refuses(case: str, data: bytes, tmp_path: Path) -> None:
    blob = BAD[case][0](data)
    with pytest.raises(X.ControllerDataError) as e:
        X.read(blob)
    assert PY_MESSAGES[case] in str(e.value)
    ctl_fmu = tmp_path / "base.fmu"
    out = tmp_path / "out.fmu"
    with pytest.raises(X.ControllerDataError):   # write_fmu never packages it
        X.write_fmu(ctl_fmu, blob, out)
    assert not out.exists()


def test_the_python_reader_reads_what_it_writes(data: bytes) -> None:
    d = X.read(data)
    assert len(d.profiles) == 5 and d.profiles[4].plant == {"actuator_dynamics": 1, "ground_contact": 1}
    with pytest.raises(X.ControllerDataError, match="bytes after the last block"):
        body = data[:-4] + b"\0\0"
        X.read(body + struct.pack("<I", zlib.crc32(body)))


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_data_file_is_refused_naming_the_file_and_the_problem(case: str, ctl, data: bytes, tmp_path: Path) -> None:
    make, expected = BAD[case]
    with pytest.raises(FMUError) as e:
        instantiate(ctl, tmp_path, make(data))
    msg = str(e.value)
    assert "fmi2Instantiate" in msg and "controller.dat" in msg and expected in msg, msg


def test_a_bad_profile_parameter_is_refused_and_can_be_fixed(ctl, data: bytes, tmp_path: Path) -> None:
    res = tmp_path / "res"
    res.mkdir()
    (res / "controller.dat").write_bytes(data)
    with pytest.raises(FMUError) as e:
        ControllerInstance(ctl, res, {"profile": 9})
    assert "parameter profile = 9 must be 0 (the cmd_* inputs) or 1 .. 5" in str(e.value)


# --- semantics ------------------------------------------------------------------------------------------

def drive(inst, rows: np.ndarray, dt: float, start: int = 0, stop: int | None = None,
          commands: np.ndarray | None = None) -> np.ndarray:
    """Feeds the observed plant outputs of ``rows`` (a runner result), one sample per step; the
    controller's commands after each step."""
    out = []
    stop = rows.size if stop is None else stop
    for k in range(start, stop):
        inst.set(**{n: float(rows[n][k]) for n in CV.OBSERVED})
        if commands is not None:
            inst.set(**dict(zip(CV.COMMANDS, commands[k].tolist(), strict=True)))
        inst.time = k * dt
        inst.step(dt)
        out.append(inst.get(CV.ACTUATORS))
    return np.array(out)


def test_the_law_samples_at_the_start_of_each_step_and_holds(ctl, data: bytes, tmp_path: Path, transition) -> None:
    r = transition.result
    inst = instantiate(ctl, tmp_path, data)
    try:
        w = hover_omega(default_parameters())
        first = inst.get(CV.ACTUATORS)   # before any sample: the trim at the profile's first point
        assert first.tolist() == pytest.approx([-w, w, 0.0, 0.0], abs=1e-6 * w)
        inst.set(pos_n=3.0)   # no feedthrough: an input changes nothing until the next sample
        assert inst.get(CV.ACTUATORS).tolist() == first.tolist()
        u = drive(inst, r, 0.01, stop=300)
    finally:
        inst.close()
    # the runner's commands at t_k are this controller's outputs after its step from t_k
    np.testing.assert_allclose(u, np.stack([r[n][:300] for n in CV.ACTUATORS], axis=1), rtol=0, atol=1e-8)


def test_command_inputs_fly_the_same_law_as_the_profile(ctl, data: bytes, tmp_path: Path, transition) -> None:
    r, pl = transition.result, transition.plan
    cmds = np.column_stack([pl.pos, pl.vel, pl.acc, pl.yaw, pl.yaw_rate, pl.vane_offset])
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = instantiate(ctl, tmp_path / "a", data)
    b = instantiate(ctl, tmp_path / "b", data, {"profile": 0})
    try:
        ua = drive(a, r, 0.01, stop=1500)
        ub = drive(b, r, 0.01, stop=1500, commands=cmds)
        assert b.slave.getInteger([ctl.vr["phase"]]) == [-1] and a.slave.getInteger([ctl.vr["phase"]]) == [2]   # cruise at 15 s
    finally:
        a.close()
        b.close()
    np.testing.assert_array_equal(ua, ub)


def test_a_serialized_state_continues_bitwise_in_another_instance(ctl, data: bytes, tmp_path: Path, transition) -> None:
    r = transition.result
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = instantiate(ctl, tmp_path / "a", data)
    b = instantiate(ctl, tmp_path / "b", data)
    try:
        drive(a, r, 0.01, stop=700)   # into the transition: integrator, heading law and warm start are busy
        s = a.slave.getFMUstate()
        blob = a.slave.serializeFMUstate(s)
        rest_a = drive(a, r, 0.01, start=700, stop=900)
        b.slave.setFMUstate(b.slave.deSerializeFMUstate(blob))
        rest_b = drive(b, r, 0.01, start=700, stop=900)
        bad = bytearray(blob)
        bad[len(bad) // 2] ^= 4
        with pytest.raises(Exception):
            b.slave.deSerializeFMUstate(bytes(bad))
        assert any("checksum mismatch" in m for _, _, m in b.log)
    finally:
        a.close()
        b.close()
    np.testing.assert_array_equal(rest_a, rest_b)


def test_a_state_with_a_profile_the_data_file_lacks_is_refused(ctl, data: bytes, tmp_path: Path, transition) -> None:
    """The GUID is the same for every design (controller --out rewrites only the data file), so a state
    can travel to an instance with another file: its parameters get the ExitInitializationMode check."""
    r = transition.result
    one = pack([b for b in blocks(data) if not (b[1].startswith("profile.") and b[1].split(".")[1] != "1")])
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = instantiate(ctl, tmp_path / "a", data, {"profile": 5})
    b = instantiate(ctl, tmp_path / "b", one)
    try:
        drive(a, r, 0.01, stop=300)
        blob = a.slave.serializeFMUstate(a.slave.getFMUstate())
        before = drive(b, r, 0.01, stop=10)
        with pytest.raises(Exception):
            b.slave.setFMUstate(b.slave.deSerializeFMUstate(blob))
        assert any("the state is refused: parameter profile = 5 must be 0 (the cmd_* inputs) or 1 .. 1" in m
                   for _, _, m in b.log), b.log[-3:]
        assert b.slave.getInteger([ctl.vr["profile"]]) == [1] and b.slave.getInteger([ctl.vr["phase"]]) == [0]
        after = drive(b, r, 0.01, start=10, stop=20)   # it flies on from where it was
    finally:
        a.close()
        b.close()
    (tmp_path / "c").mkdir()
    fresh = instantiate(ctl, tmp_path / "c", one)
    try:
        np.testing.assert_array_equal(np.vstack([before, after]), drive(fresh, r, 0.01, stop=20))
    finally:
        fresh.close()


# --- the controller command ----------------------------------------------------------------------------------

def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tailsitter_fmu", "controller", *args], cwd=cwd, capture_output=True,
                          text=True, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})


def test_the_controller_command_redesigns_without_a_compiler(fmu_path: Path, ctl_fmus, unpacked, tmp_path: Path) -> None:
    (tmp_path / "vehicle.toml").write_text("mass = 0.5\nJyy = 0.0042\n")
    out = tmp_path / "MyController.fmu"
    p = cli("--params", "vehicle.toml", "--out", str(out), "--fmu", str(fmu_path), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    a, b = zipfile.ZipFile(ctl_fmus[2]), zipfile.ZipFile(out)
    assert sorted(a.namelist()) == sorted(b.namelist())
    for n in a.namelist():   # only the data file differs: the same binaries, modelDescription and GUID
        assert (a.read(n) == b.read(n)) == (n != "resources/controller.dat"), n
    d = X.read_fmu(out)
    assert d.vehicle["mass"] == 0.5 and d.vehicle["Jyy"] == 0.0042
    # it flies the transition of that vehicle as the Python controller designed for it does
    from test_closed_loop import fmpy_loop

    got = fmpy_loop(fmu_path, out, 2, tmp_path / "loop", stop=35.0)
    ref = scenarios.run(scenarios.load("transition"), fmu=unpacked, params={"mass": 0.5, "Jyy": 0.0042}).result
    for c in ("pos_n", "pos_e", "pos_d"):
        assert np.max(np.abs(got[c] - ref[c])) < 1e-9, c


@pytest.mark.parametrize("args, message", [
    (["--set", "mas=0.5"], "unknown parameter"),
    (["--set", "mass=-1"], "mass"),
    (["--scenario", "no-such-scenario"], "no-such-scenario"),
    (["--base", "nothing.fmu"], "does not exist"),
    (["--set", "pitch0=0.3"], "pitch0: initial-state parameters do not change the controller"),
    (["--scenario", "hover"] * 65, "65 scenarios: a controller data file holds at most 64 profiles"),
    (["--fmu", "FMI3"], "is an FMI 3.0 FMU: the design linearises the FMI 2.0"),
    (["--fmu", "vehicle.toml"], "not a readable FMU"),
])
def test_bad_controller_command_input_writes_nothing(args, message: str, fmu_path: Path, fmu3_path: Path,
                                                     tmp_path: Path) -> None:
    out = tmp_path / "X.fmu"
    (tmp_path / "vehicle.toml").write_text("mass = 0.5\n")
    args = [str(fmu3_path) if a == "FMI3" else a for a in args]
    p = cli("--fmu", str(fmu_path), *args, "--out", str(out), cwd=tmp_path)
    assert p.returncode == 2 and message in p.stderr and p.stderr.startswith("error: "), p.stderr
    assert not out.exists() and not list(tmp_path.glob(".X.fmu*"))


def test_fmi3_controller_state_and_resources(ctl_fmus, tmp_path: Path, transition) -> None:
    """The FMI 3.0 controller (resourcePath: a native path): it flies the same commands as the FMI 2.0
    one, a serialized state continues bitwise, and without its data file it is refused."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(ctl_fmus[3]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    r = transition.result

    def slave(d: str) -> FMU3Slave:
        s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=d, modelIdentifier="TailSitterController",
                      instanceName="c")
        s.instantiate()
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s

    def run(s: FMU3Slave, k0: int, k1: int) -> np.ndarray:
        out = []
        for k in range(k0, k1):
            s.setFloat64([vr[n] for n in CV.OBSERVED], [float(r[n][k]) for n in CV.OBSERVED])
            s.doStep(k * 0.01, 0.01)
            out.append(s.getFloat64([vr[n] for n in CV.ACTUATORS]))
        return np.array(out)

    d = extract(str(ctl_fmus[3]), unzipdir=str(tmp_path / "a"))
    a, b = slave(d), slave(d)
    try:
        u = run(a, 0, 600)
        np.testing.assert_allclose(u, np.stack([r[n][:600] for n in CV.ACTUATORS], axis=1), rtol=0, atol=1e-8)
        blob = a.serializeFMUState(a.getFMUState())
        b.setFMUState(b.deserializeFMUState(blob))
        np.testing.assert_array_equal(run(a, 600, 700), run(b, 600, 700))
    finally:
        for s in (a, b):
            s.terminate()
            s.freeInstance()
    (Path(d) / "resources" / "controller.dat").unlink()
    with pytest.raises(Exception):
        slave(d)


def test_the_vane_offset_input_flies_the_mission_profile_law(ctl, data: bytes, tmp_path: Path, mission_flight) -> None:
    """The mission's heading law puts a wing tip into the wind near the pads (vane offset 90 deg, in
    profile 5's column): the cmd_* inputs with cmd_vane_offset fly the same law bit for bit, and
    without it (0: belly into the wind) another one."""
    res, pl = mission_flight[0].result, mission_flight[0].plan
    assert np.any(np.isclose(pl.vane_offset, math.pi / 2)) and np.any(pl.vane_offset == 0.0)
    # the profile cuts the propellers on the pad for 2 s (the law is not called: its state waits);
    # from the lift-off: hover with the tip into the wind, the climb-out and the cruise belly on
    start = int(np.argmax(~pl.cut))
    stop = int(np.searchsorted(pl.t, 40.0))
    cmds = np.column_stack([pl.pos, pl.vel, pl.acc, pl.yaw, pl.yaw_rate, pl.vane_offset])
    belly = cmds.copy()
    belly[:, -1] = 0.0
    outs = []
    for k, (params, c) in enumerate([({"profile": 5}, None), ({"profile": 0}, cmds), ({"profile": 0}, belly)]):
        (tmp_path / str(k)).mkdir()
        inst = instantiate(ctl, tmp_path / str(k), data, params, start_time=0.0 if c is None else float(pl.t[start]))
        try:
            outs.append(drive(inst, res, 0.01, start=0 if c is None else start, stop=stop, commands=c)[-(stop - start):])
        finally:
            inst.close()
    np.testing.assert_array_equal(outs[0], outs[1])
    assert np.max(np.abs(outs[2] - outs[0])) > 1.0   # rad/s: the other heading turns the vehicle otherwise
