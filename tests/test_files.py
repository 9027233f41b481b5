"""Output files are the user's: written atomically, and with the permissions the umask gives (not the
0600 of a temporary file), or the mode of the file they replace."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.files import atomic_open, atomic_write, try_lock


@pytest.fixture(params=[0o022, 0o027, 0o077])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_new_files_follow_the_umask(tmp_path: Path, umask: int) -> None:
    a = tmp_path / "a.csv"
    with atomic_open(a) as f:
        f.write("x\n")
    b = tmp_path / "b.png"
    atomic_write(b, lambda tmp: tmp.write_bytes(b"\x89PNG"))
    for p in (a, b):
        assert _mode(p) == 0o666 & ~umask, (p.name, oct(_mode(p)))
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.csv", "b.png"]  # no temporary left


def test_a_replaced_file_keeps_its_mode(tmp_path: Path) -> None:
    p = tmp_path / "r.csv"
    p.write_text("old\n")
    p.chmod(0o600)
    with atomic_open(p) as f:
        f.write("new\n")
    assert p.read_text() == "new\n" and _mode(p) == 0o600
    p.chmod(0o644)
    atomic_write(p, lambda tmp: tmp.write_text("newer\n"))
    assert p.read_text() == "newer\n" and _mode(p) == 0o644


def test_a_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    p = tmp_path / "keep.csv"
    p.write_text("precious\n")
    with pytest.raises(RuntimeError):
        with atomic_open(p) as f:
            f.write("half")
            raise RuntimeError("interrupted")
    assert p.read_text() == "precious\n"
    assert [x.name for x in tmp_path.iterdir()] == ["keep.csv"]


def test_result_csv_trim_csv_and_png_follow_the_umask(tmp_path: Path) -> None:
    """The product's own writers (result CSV, envelope CSV and PNG) end with the umask's mode."""
    from tailsitter_fmu.envelope_plot import write_envelope_png
    from tailsitter_fmu.simulation import write_result
    from tailsitter_fmu.trim import trim

    old = os.umask(0o022)
    try:
        r = np.zeros(3, dtype=[("time", float), ("pos_n", float)])
        write_result(r, tmp_path / "r.csv")
        res = trim(np.radians(np.linspace(5, 90, 20)))
        res.write_csv(tmp_path / "e.csv")
        write_envelope_png(res, tmp_path / "e.png")
    finally:
        os.umask(old)
    for n in ("r.csv", "e.csv", "e.png"):
        assert _mode(tmp_path / n) == 0o644, n


def test_journal_lock_is_exclusive(tmp_path: Path) -> None:
    """try_lock: a second open file description of the same file cannot take the lock."""
    p = tmp_path / "j"
    p.write_bytes(b"x")
    with open(p, "a+b") as a, open(p, "a+b") as b:
        assert try_lock(a)
        assert not try_lock(b)
    with open(p, "a+b") as c:
        assert try_lock(c)  # released on close


def test_result_csv_is_fmpy_s_text_character_for_character(tmp_path: Path) -> None:
    """write_result writes column-wise for speed, and the file is what FMPy's write_csv writes: the quoted
    header, every value as str of its numpy scalar (doubles of every magnitude, nan, +-inf, -0.0, the smallest
    subnormal, float32, integers and booleans), and the numbers read back exactly."""
    from fmpy.util import write_csv

    from tailsitter_fmu.simulation import read_result, write_result

    rng = np.random.default_rng(7)
    n = 2000
    r = np.empty(n, dtype=[("time", float), ("a", float), ("b", np.float32), ("i", np.int32), ("ok", bool)])
    r["time"] = np.arange(n) * 0.01
    r["a"] = rng.normal(size=n) * 10.0 ** rng.integers(-300, 300, n)
    r["a"][:8] = [np.nan, np.inf, -np.inf, -0.0, 0.0, 1e16, 1e-300, 5e-324]
    r["b"] = rng.normal(size=n)
    r["i"] = rng.integers(-1000, 1000, n)
    r["ok"] = rng.integers(0, 2, n).astype(bool)
    write_csv(str(tmp_path / "fmpy.csv"), r)
    write_result(r, tmp_path / "ours.csv")
    assert (tmp_path / "ours.csv").read_text() == (tmp_path / "fmpy.csv").read_text()
    write_result(r[["time", "a", "b", "i"]], tmp_path / "numbers.csv")   # (FMPy's reader takes no booleans)
    back = read_result(tmp_path / "numbers.csv")
    np.testing.assert_array_equal(back["a"], r["a"])
