"""Installing the product as a user would: the wheel (``pip wheel . --no-deps``) installed with its
declared dependencies into a fresh virtual environment, flying from a directory outside the
checkout, and the universal wheel with every platform's binaries.  (The set-up script's tests are in
test_install.py, whose helpers these use; two files so that pytest-xdist runs them side by side.)
"""

from __future__ import annotations

import os
import stat
import sys
import zipfile
from pathlib import Path

import pytest

from test_install import ROOT, SYSTEM_PYTHON, _copy_checkout, _require_system_python, _run, _stock_env  # noqa: F401


def _tree(site: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(site)): (p.stat().st_size, p.stat().st_mtime_ns) for p in site.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def test_wheel_installs_and_flies_outside_the_checkout(tmp_path: Path) -> None:
    """pip wheel . -> fresh venv with the declared dependencies -> tailsitter-fmu trim / simulate hover
    and tailsitter-viewer --export-html from another directory; the wheel's FMU is build.py's (same
    GUID); nothing is written into site-packages; outputs follow the umask."""
    _require_system_python()
    repo = _copy_checkout(tmp_path / "src")
    wheels = tmp_path / "wheels"
    w = _run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--quiet", "-w", str(wheels)], repo)
    assert w.returncode == 0, w.stderr[-3000:]
    (whl,) = wheels.glob("tailsitter_fmu-*.whl")
    with zipfile.ZipFile(whl) as z:
        names = z.namelist()
        assert "tailsitter_fmu/data/TailSitter.fmu" in names and "tailsitter_fmu/data/TailSitter-fmi3.fmu" in names
        assert {"tailsitter_fmu/data/TailSitterController.fmu", "tailsitter_fmu/data/TailSitterController-fmi3.fmu",
                "tailsitter_fmu/data/loop/x86_64-linux/tsloop.so"} <= set(names)
        assert not any(n.startswith(("tests/", "bench/", "fmu_src/", "fmubuild/")) or n == "build.py" for n in names)
        entry = z.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
        fmu_bytes = z.read("tailsitter_fmu/data/TailSitter.fmu")
        top_level = {n.split("/")[0] for n in names}
    # the only name it puts into site-packages is the project's own: the viewer is tailsitter_fmu.viewer
    assert top_level == {"tailsitter_fmu", f"{whl.name.split('-')[0]}-{whl.name.split('-')[1]}.dist-info"}, top_level
    assert {"tailsitter_fmu/viewer/__init__.py", "tailsitter_fmu/viewer/cli.py",
            "tailsitter_fmu/viewer/web/overlay.css"} <= set(names)
    assert "tailsitter-fmu = tailsitter_fmu.cli:main" in entry and "tailsitter-viewer = tailsitter_fmu.viewer.cli:main" in entry
    (tmp_path / "packaged.fmu").write_bytes(fmu_bytes)
    from fmpy import read_model_description

    sys.path.insert(0, str(ROOT))
    try:
        import build as build_mod

        assert read_model_description(str(tmp_path / "packaged.fmu")).guid == build_mod.model_guid()
    finally:
        sys.path.remove(str(ROOT))

    venv = tmp_path / "venv"
    assert _run([str(SYSTEM_PYTHON), "-m", "venv", str(venv)], tmp_path).returncode == 0
    inst = _run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                 "-c", str(ROOT / "requirements.txt"), str(whl)], tmp_path)
    assert inst.returncode == 0, inst.stderr[-3000:]
    site = Path(_run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp_path).stdout.strip())
    before = _tree(site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = _stock_env(XDG_CACHE_HOME=str(tmp_path / "cache"))
    old = os.umask(0o027)
    try:
        trim = _run([str(venv / "bin" / "tailsitter-fmu"), "trim", "--out", "env.csv", "--n", "60", "--plot", "env.png"],
                    work, env)
        assert trim.returncode == 0, trim.stderr
        sim = _run([str(venv / "bin" / "tailsitter-fmu"), "simulate", "hover", "--out", "hover.csv", "--no-progress"],
                   work, env)
        assert sim.returncode == 0, sim.stderr
        html = _run([str(venv / "bin" / "tailsitter-viewer"), "hover.csv", "--export-html", "hover.html"], work, env)
        assert html.returncode == 0, html.stderr
        # the closed loop through the wheel's controller FMU and compiled master (issue 14)
        fly = _run([str(venv / "bin" / "python"), "-c", "from tailsitter_fmu.flight import closed_loop, scenarios; "
                    "from tailsitter_fmu.fmu import loop_library; assert loop_library() is not None; "
                    "r = closed_loop.run(scenarios.load('hover'), master='c'); "
                    "print(round(r.metrics['max_position_error'], 3))"], work, env)
        assert fly.returncode == 0 and fly.stdout.strip() == "0.381", fly.stderr
    finally:
        os.umask(old)
    assert "peak position error" in sim.stdout
    rows = (work / "hover.csv").read_text().splitlines()
    assert rows[0].startswith('"time"') or rows[0].startswith("time")
    assert len(rows) == 2002  # header + 0 .. 20 s at 10 ms
    for name in ("env.csv", "env.png", "hover.csv", "hover.html"):
        assert stat.S_IMODE((work / name).stat().st_mode) == 0o640, name
    assert _tree(site) == before, "the installed package wrote into site-packages"
    # installed, the viewer is the project's (python -m tailsitter_fmu.viewer); no top-level viewer to collide
    names = _run([str(venv / "bin" / "python"), "-c", "import importlib.util as u; "
                  "print(u.find_spec('viewer') is None, u.find_spec('tailsitter_fmu.viewer').origin)"], work, env)
    assert names.returncode == 0 and names.stdout.split()[0] == "True", names.stdout + names.stderr
    assert Path(names.stdout.split()[1]).is_relative_to(site), names.stdout
    helped = _run([str(venv / "bin" / "python"), "-m", "tailsitter_fmu.viewer", "--help"], work, env)
    assert helped.returncode == 0 and "usage: python -m tailsitter_fmu.viewer" in helped.stdout, helped.stderr
    assert not (work / "dist").exists()


def _fmu_binaries(fmu: bytes) -> set[str]:
    import io

    with zipfile.ZipFile(io.BytesIO(fmu)) as z:
        return {n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/")}


def test_wheel_with_every_platform_is_universal(tmp_path: Path) -> None:
    """Built where the cross toolchains are (the set-up's .venv has ziglang, Debian's mingw-w64), the
    wheel's FMUs carry every platform's binary and the wheel installs anywhere (py3-none-any); built
    with build isolation and no toolchain in it, the wheel is tagged for this machine only."""
    repo = _copy_checkout(tmp_path / "src")
    wheels = tmp_path / "wheels"
    w = _run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "--quiet",
              "-w", str(wheels)], repo)
    assert w.returncode == 0, w.stderr[-3000:]
    (whl,) = wheels.glob("tailsitter_fmu-*.whl")
    assert whl.name.endswith("-py3-none-any.whl"), whl.name
    with zipfile.ZipFile(whl) as z:
        fmi2 = _fmu_binaries(z.read("tailsitter_fmu/data/TailSitter.fmu"))
        fmi3 = _fmu_binaries(z.read("tailsitter_fmu/data/TailSitter-fmi3.fmu"))
    assert fmi2 == {"binaries/linux64/TailSitter.so", "binaries/win64/TailSitter.dll",
                    "binaries/darwin64/TailSitter.dylib"}
    assert fmi3 == {"binaries/x86_64-linux/TailSitter.so", "binaries/aarch64-linux/TailSitter.so",
                    "binaries/x86_64-windows/TailSitter.dll", "binaries/x86_64-darwin/TailSitter.dylib",
                    "binaries/aarch64-darwin/TailSitter.dylib"}
    # only this machine's platform: a platform wheel
    host = tmp_path / "host"
    w = _run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "--quiet",
              "-w", str(host)], repo, {**os.environ, "TAILSITTER_FMU_PLATFORMS": "host"})
    assert w.returncode == 0, w.stderr[-3000:]
    (whl,) = host.glob("tailsitter_fmu-*.whl")
    assert whl.name.endswith("-py3-none-linux_x86_64.whl"), whl.name
