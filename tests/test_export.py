"""tailsitter-fmu export (docs/export.md): the TailSitter FMU with a user's vehicle as its start values,
in the modelDescription and in the binary alike, made without a compiler.

The exported FMU must start with the file's values in every importer (FMPy, the Rust fmi-sim,
libcosim), fly bit for bit as the default FMU with those values set one by one, keep the default
build's modelDescription as it was, and refuse a damaged or foreign start-value file at instantiation
with a message (a fuzz of the file against the Python reader's verdict).
"""

from __future__ import annotations

import dataclasses
import os
import random
import shutil
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent / "c"))   # cdriver
sys.path.insert(0, str(ROOT))
from flight_cases import CASES, COMPARED, STEP, STOP  # noqa: E402

from tailsitter_fmu import variables as V  # noqa: E402
from tailsitter_fmu.export import ExportError, export_fmu, read_start_values, start_values_file  # noqa: E402
from tailsitter_fmu.export.start_values import PARAMETER_VARIABLES, StartValuesError  # noqa: E402
from tailsitter_fmu.simulation import FMUError, Instance, unpack  # noqa: E402
from tailsitter_fmu.start_format import RESOURCE  # noqa: E402

# another twin-propeller tail sitter: heavier, stiffer, other aerodynamics; RK4, actuator lags on
VEHICLE = {"mass": 0.61, "Jxx": 0.0049, "Jyy": 0.0031, "Jzz": 0.0079, "Jxz": 0.0002, "kf": 5.3e-6, "km": 2.9e-7,
           "Cd0": 0.12, "Cla": 5.4, "ac_offset": -0.028, "phi_mw_q": 0.31, "xi_f": 0.29, "xi_m": 0.71,
           "omega_max": 900.0, "delta_max": 0.45, "chord": 0.23, "span": 0.5, "wing_area": 0.115, "pitch0": 1.45,
           "q0": 0.2, "solver": 1, "actuator_dynamics": 1}
INPUTS = {k: v for k, v in CASES["tumble"].items() if k in V.INPUTS}   # the manoeuvre's inputs


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The default TailSitter FMUs (2.0, 3.0) of this tree, this machine's binary."""
    out = tmp_path_factory.mktemp("base") / "TailSitter.fmu"
    cmd = [sys.executable, str(ROOT / "build.py"), "--model", "tailsitter", "--fmi", "all", "--platforms", "linux64",
           "--out", str(out), "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return out, out.with_name("TailSitter-fmi3.fmu")


@pytest.fixture(scope="module")
def exported(base, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("exported")
    a = export_fmu(VEHICLE, base[0], d / "MyTailSitter.fmu")
    b = export_fmu(VEHICLE, base[1], d / "MyTailSitter-fmi3.fmu")
    assert (a.fmi_version, b.fmi_version) == (2, 3)
    return a.path, b.path


def _values() -> dict[str, float]:
    return {**V.defaults(V.PARAMETERS), **{k: float(v) for k, v in VEHICLE.items()}}


# --- the modelDescription --------------------------------------------------------------------------

def test_model_descriptions_are_the_generators_with_the_start_values(base, exported) -> None:
    """The exported modelDescription is byte for byte what fmubuild generates from the variable table
    with the vehicle's start values (and the export's token); the default one is the generator's
    unchanged; the two differ in the token and the changed parameters' start only."""
    from fmubuild import md2, md3, tailsitter

    values = _values()
    for b, e, gen in ((base[0], exported[0], md2), (base[1], exported[1], md3)):
        md_base = zipfile.ZipFile(b).read("modelDescription.xml").decode()
        md_exp = zipfile.ZipFile(e).read("modelDescription.xml").decode()
        token_b = read_model_description(str(b)).guid if gen is md2 else read_model_description(str(b)).instantiationToken
        token_e = read_start_values(zipfile.ZipFile(e).read(RESOURCE)).token
        spec = tailsitter()
        assert md_base == gen.model_description(spec, token_b)   # the default build: as generated
        changed = dataclasses.replace(spec, variables=tuple(
            dataclasses.replace(v, start=values[v.name]) if v.causality == "parameter" else v for v in spec.variables))
        assert md_exp == gen.model_description(changed, token_e)
        diff = [(x, y) for x, y in zip(md_base.splitlines(), md_exp.splitlines()) if x != y]
        assert len(diff) == len(VEHICLE) + 1 and len(md_base.splitlines()) == len(md_exp.splitlines())
        md = read_model_description(str(e))
        starts = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
        assert all(float(starts[k]) == float(v) for k, v in VEHICLE.items())


def test_every_other_file_is_the_base_byte_for_byte(base, exported) -> None:
    for b, e in zip(base, exported):
        zb, ze = zipfile.ZipFile(b), zipfile.ZipFile(e)
        assert set(ze.namelist()) == set(zb.namelist()) | {RESOURCE}
        for n in zb.namelist():
            if n != "modelDescription.xml":
                assert zb.read(n) == ze.read(n), n
        sv = read_start_values(ze.read(RESOURCE))
        assert sv.values == _values()
        token = read_model_description(str(e))
        assert sv.token == (token.guid if token.fmiVersion == "2.0" else token.instantiationToken) != sv.base_token


# --- importers ---------------------------------------------------------------------------------------

def test_fmpy_instance_starts_with_the_files_values_and_reset_returns_to_them(exported) -> None:
    u = unpack(exported[0])
    try:
        inst = Instance(u, {})
        reals = [v for v in PARAMETER_VARIABLES if v.type == "Real"]
        ints = [v for v in PARAMETER_VARIABLES if v.type == "Integer"]
        want = _values()

        def current() -> dict[str, float]:
            got = dict(zip([v.name for v in reals], inst.slave.getReal([v.vr for v in reals])))
            got.update(zip([v.name for v in ints], map(float, inst.slave.getInteger([v.vr for v in ints]))))
            return got

        assert current() == want
        inst.step(0.1)
        inst.slave.reset()
        inst.slave.enterInitializationMode()   # (fmi2GetReal is not allowed in the instantiated state)
        assert current() == want
        inst.close()
    finally:
        u.close()


def _same(a, b, names=COMPARED) -> None:
    for n in names:
        np.testing.assert_array_equal(np.asarray(a[n]), np.asarray(b[n]), err_msg=n)


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_fmpy_flies_the_export_as_the_default_with_the_values_set(base, exported, kind: str) -> None:
    """Bit for bit, FMI 2.0 and 3.0: the exported FMU with only the inputs set against the default FMU
    with every vehicle value set one by one."""
    for b, e in zip(base, exported):
        kw = dict(fmi_type=kind, stop_time=STOP, output_interval=STEP)
        if kind == "ModelExchange":
            kw.update(solver="Euler", step_size=1e-3)
        got = simulate_fmu(str(e), start_values=INPUTS, **kw)
        ref = simulate_fmu(str(b), start_values={**VEHICLE, **INPUTS}, **kw)
        _same(got, ref)
        default = simulate_fmu(str(b), start_values=INPUTS, **kw)
        assert np.max(np.abs(default["pos_d"] - got["pos_d"])) > 0.01   # another vehicle flies otherwise


def test_fmi_sim_flies_the_export_as_the_default_with_the_values_set(base, exported, tmp_path: Path) -> None:
    from test_importers import FMI_SIM_ROOT, run_fmi_sim

    exe = shutil.which("fmi-sim") or FMI_SIM_ROOT / "bin" / "fmi-sim"
    if not Path(exe).is_file():
        pytest.fail(f"fmi-sim not found at {exe}: scripts/setup.sh builds it")
    for b, e in zip(base, exported):
        got = run_fmi_sim(Path(exe), e, "co-simulation", INPUTS, tmp_path / "e.csv", STEP)
        ref = run_fmi_sim(Path(exe), b, "co-simulation", {**VEHICLE, **INPUTS}, tmp_path / "b.csv", STEP)
        assert len(got) == int(round(STOP / STEP)) + 1
        _same(got, ref)


def test_libcosim_flies_the_export_as_the_default_with_the_values_set(base, exported) -> None:
    """libcosim (FMI 2.0; it caches unpacked FMUs by GUID: the export's own GUID keeps them apart)."""
    from test_importers import run_libcosim

    got = run_libcosim(exported[0], INPUTS)
    ref = run_libcosim(base[0], {**VEHICLE, **INPUTS})
    _same(got, ref)
    again = run_libcosim(base[0], INPUTS)
    assert np.max(np.abs(again["pos_d"] - got["pos_d"])) > 0.01


# --- a damaged, missing or foreign file --------------------------------------------------------------

def _instantiate(directory: Path, guid: str) -> tuple[bool, str]:
    u = unpack.__globals__["Unpacked"](Path("x.fmu"), str(directory), guid, "TailSitter", {}, {})
    try:
        inst = Instance(u, {})
    except FMUError as e:
        return False, str(e)
    inst.close()
    return True, ""


@pytest.fixture()
def unzipped(exported, tmp_path: Path) -> tuple[Path, str, bytes]:
    d = tmp_path / "u"
    zipfile.ZipFile(exported[0]).extractall(d)
    return d, read_model_description(str(exported[0])).guid, (d / RESOURCE).read_bytes()


def _recrc(data: bytes) -> bytes:
    return data[:-4] + struct.pack("<I", zlib.crc32(data[:-4]) & 0xFFFFFFFF)


def test_missing_file_wrong_token_and_refused_values_are_instantiation_errors(unzipped) -> None:
    d, guid, data = unzipped
    assert _instantiate(d, guid) == (True, "")
    ok, msg = _instantiate(d, "{not-this-export}")
    assert not ok and "belongs to the FMU" in msg and guid in msg
    bad = dict(_values(), mass=-1.0)
    sv = read_start_values(data)
    (d / RESOURCE).write_bytes(start_values_file(bad, sv.base_token, sv.token))
    ok, msg = _instantiate(d, guid)
    assert not ok and "start values are refused" in msg and "mass" in msg
    (d / RESOURCE).write_bytes(start_values_file(_values(), "{another-build}", sv.token))
    ok, msg = _instantiate(d, guid)
    assert not ok and "written for the binary '{another-build}'" in msg
    (d / RESOURCE).unlink()
    ok, msg = _instantiate(d, guid)
    assert not ok and "does not match this binary's" in msg and "start_values.dat" in msg and "cannot be opened" in msg


def test_fuzzed_start_files_are_refused_or_read_as_python_reads_them(unzipped) -> None:
    """300 damaged files (bytes flipped, cut, inserted; half of them with a valid checksum so that the
    structure checks are reached): the binary never crashes, and it accepts a file exactly when the
    Python reader and the parameter check do, with the same values."""
    from tailsitter_fmu.parameters import ParameterError, check

    d, guid, data = unzipped
    base_token = read_start_values(data).base_token
    rng = random.Random(20)
    accepted = refused = 0
    for i in range(300):
        b = bytearray(data)
        op = rng.choice(("flip", "cut", "insert", "value"))
        if op == "flip":
            for _ in range(rng.randint(1, 4)):
                b[rng.randrange(len(b) - 4)] ^= 1 << rng.randrange(8)
        elif op == "cut":
            del b[rng.randrange(len(b)):]
        elif op == "insert":
            k = rng.randrange(len(b))
            b[k:k] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 9)))
        else:   # one value's bytes replaced: NaN, inf, zero, negative, noise, or absurdly large or small
            v = rng.choice(PARAMETER_VARIABLES)
            k = bytes(b).index(bytes([len(v.name)]) + v.name.encode()) + 1 + len(v.name)
            x = rng.choice((float("nan"), float("-inf"), 0.0, -1.0, rng.uniform(-2, 2), rng.uniform(0, 50), 1e20, -1e300,
                            5e-324, 10.0 ** rng.uniform(-300, 300)))
            b[k:k + 8] = struct.pack("<d", x)
        if op != "cut" and (op == "value" or i % 2 == 0):
            b = bytearray(_recrc(bytes(b)))
        (d / RESOURCE).write_bytes(bytes(b))
        ok, msg = _instantiate(d, guid)
        detail = ""
        try:
            sv = read_start_values(bytes(b))
            python_ok = sv.token == guid and sv.base_token == base_token   # the export and the binary it is for
            if python_ok:
                check(sv.values)
        except (StartValuesError, ParameterError) as e:
            python_ok, detail = False, str(e)
        assert ok == python_ok, (i, op, msg, detail)
        if ok:
            accepted += 1
        else:
            refused += 1
            assert "fmi2Instantiate" in msg and len(msg) > 40, msg
    assert refused > 200 and accepted > 5, (accepted, refused)


# --- the command ---------------------------------------------------------------------------------------

def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tailsitter_fmu", "export", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_command_exports_and_refuses_bad_values_naming_them(base, tmp_path: Path) -> None:
    p = tmp_path / "vehicle.toml"
    p.write_text("mass = 0.61\nCla = 5.4\nsolver = 1\n")
    r = _cli("--params", str(p), "--out", "My.fmu", "--base", str(base[1]), "--fmi3", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "FMI 3.0" in r.stdout and "mass = 0.61 (default 0.438)" in r.stdout
    md = read_model_description(str(tmp_path / "My.fmu"))
    assert {v.name: v.start for v in md.modelVariables}["Cla"] == "5.4"
    for args, msg in ((("--set", "mass=-1"), "parameter 'mass' = -1 must be > 0"),
                      (("--set", "Cd0=-0.5"), "Phi"),
                      (("--set", "massive=1"), "unknown parameter 'massive'"),
                      (("--set", "solver=2"), "parameter 'solver'"),
                      (("--base", str(base[1])), "FMI 3.0 FMU, but FMI 2.0 was asked")):
        r = _cli(*args, "--out", "Bad.fmu", *(("--base", str(base[0])) if "--base" not in args else ()), cwd=tmp_path)
        assert r.returncode == 2 and r.stderr.startswith("error: ") and msg in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "Bad.fmu").exists() and not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize("buffered", [True, False], ids=["buffered", "unbuffered"])
def test_a_reader_that_leaves_early_ends_the_command_quietly(base, tmp_path: Path, buffered: bool) -> None:
    """`tailsitter-fmu export ... | true` and `... | head -1`: the export is complete, and the command ends
    without a word, with SIGPIPE's 141 when its report met the closed pipe (the reader gone before the
    first line), or 0 when the report was in the pipe before the reader left; never Python's 120 with
    "Exception ignored ... BrokenPipeError".  With standard output block-buffered (a user's shell) the
    broken pipe surfaces in the last flush, after the command has returned; unbuffered
    (PYTHONUNBUFFERED=1), in the command's first print: both, each reader twice (cli/ending.py; the race
    over when the reader leaves is in tests/test_cli_ending.py).  (``--fmi3`` and its token's name:
    instantiationToken, not GUID.)"""
    from cli_support import leave_early

    p = tmp_path / "vehicle.toml"
    p.write_text("mass = 0.61\nCla = 5.4\n")
    for i, reader in enumerate(("before", "first-line") * 2):
        out = tmp_path / f"My{i}.fmu"
        code, err = leave_early(["export", "--params", str(p), "--out", out.name, "--base", str(base[1]), "--fmi3"],
                                reader, buffered, cwd=tmp_path)
        assert err == "" and code == (141 if reader == "before" else code) and code in (0, 141), (reader, code, err)
        assert read_model_description(str(out)).fmiVersion == "3.0"
    r = _cli("--params", str(p), "--out", "Again.fmu", "--base", str(base[1]), "--fmi3", cwd=tmp_path)
    assert r.returncode == 0 and "FMI 3.0, instantiationToken {" in r.stdout, r.stdout


def test_an_export_is_not_a_base(exported, tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="already an exported FMU"):
        export_fmu({}, exported[0], tmp_path / "again.fmu")
    assert not (tmp_path / "again.fmu").exists()


def test_start_file_fuzz_under_asan_and_ubsan(tmp_path: Path) -> None:
    """The same kind of damaged files, read by an ASan + UBSan build of the binary through a C importer
    (tests/c/start_driver.c): no memory or undefined-behaviour error, every allocation freed, each file
    accepted exactly when the Python reader and the parameter check accept it, with its mass."""
    import cdriver

    from tailsitter_fmu.parameters import ParameterError, check

    fmu = cdriver.build_fmu(tmp_path / "TailSitter.fmu", sanitize=True)
    u = cdriver.extract(fmu, tmp_path / "unpacked")
    exe = cdriver.compile_c(cdriver.HERE / "start_driver.c", tmp_path / "start_driver", include=[u / "sources"],
                            sanitize=True)
    out = export_fmu(VEHICLE, fmu, tmp_path / "Exported.fmu")
    data = zipfile.ZipFile(out.path).read(RESOURCE)
    rng = random.Random(2020)
    dirs, expected = [], []
    for i in range(200):
        b = bytearray(data)
        for _ in range(rng.randint(1, 3)):
            op = rng.choice(("flip", "cut", "insert", "len")) if len(b) > 8 else "insert"
            if op == "flip":
                b[rng.randrange(len(b) - 4)] ^= 1 << rng.randrange(8)
            elif op == "cut":
                del b[rng.randrange(len(b)):]
            elif op == "insert":
                k = rng.randrange(len(b) + 1)
                b[k:k] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 9)))
            else:   # a length byte (token or name) set to a random value: reads past the end if unchecked
                cand = [m for m in range(16, len(b) - 4) if 0 < b[m] < 40]
                if cand:
                    b[rng.choice(cand)] = rng.randrange(256)
        if len(b) > 4 and i % 4:
            b = bytearray(_recrc(bytes(b)))
        d = tmp_path / f"r{i:03d}"
        d.mkdir()
        (d / "start_values.dat").write_bytes(bytes(b))
        dirs.append(str(d))
        try:
            sv = read_start_values(bytes(b))
            ok = sv.token == out.token
            if ok:
                check(sv.values)
            expected.append(sv.values["mass"] if ok else None)
        except (StartValuesError, ParameterError):
            expected.append(None)
    so = u / "binaries" / "linux64" / "TailSitter.so"
    proc = subprocess.run([str(exe), str(so), out.token, *dirs], capture_output=True, text=True, errors="replace", timeout=600,
                          env={**os.environ, **cdriver.ASAN_ENV})
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-3000:])
    assert not any(m in proc.stderr for m in cdriver.SANITIZER_MARKERS), proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert len(lines) == len(dirs)
    for line, want in zip(lines, expected):
        if want is None:
            assert line.startswith("ERR fmi2Instantiate: "), line
        else:
            assert line == f"OK {want!r}" or float(line.split()[1]) == want, line
    assert sum(e is None for e in expected) > 100 and sum(e is not None for e in expected) >= 1
