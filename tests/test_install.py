"""Installing the product as a user would: scripts/setup.sh on the system Python, and the wheel.

The set-up test runs ``scripts/setup.sh`` in a copy of this checkout with ``PATH=/usr/bin:/bin`` (the
stock Debian machine: only the system's Python, PEP 668), then imports the package from the new
``.venv``.  The wheel test builds ``pip wheel . --no-deps``, installs it with its declared
dependencies into a fresh virtual environment, and flies from a directory outside the checkout.
Both use the network (PyPI) only as far as pip's cache does not already hold the packages.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SYSTEM_PYTHON = Path("/usr/bin/python3")
STOCK_PATH = "/usr/bin:/bin"


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 900.0) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _stock_env(**extra: str) -> dict[str, str]:
    """The environment of a fresh login on the stock machine: no pyenv, no active venv."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYENV", "VIRTUAL_ENV", "PYTHON", "CONDA"))}
    env.update(PATH=STOCK_PATH, SKIP_APT="1", **extra)
    return env


def _copy_checkout(dest: Path) -> Path:
    """The files of this checkout that a clone would have (tracked, plus new files not ignored)."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, check=True).stdout
    for rel in filter(None, out.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def _require_system_python() -> None:
    if not SYSTEM_PYTHON.is_file():
        pytest.fail(f"{SYSTEM_PYTHON} is missing: the stock Debian machine has it")


def test_setup_on_the_system_python(tmp_path: Path) -> None:
    """setup.sh with only /usr/bin:/bin on PATH makes .venv/ and the package imports from it; a second
    run with nothing changed installs nothing."""
    _require_system_python()
    repo = _copy_checkout(tmp_path / "clone")
    first = _run(["bash", "scripts/setup.sh"], repo, _stock_env())
    assert first.returncode == 0, first.stderr[-3000:]
    assert "creating .venv with /usr/bin/python3" in first.stderr
    venv_py = repo / ".venv" / "bin" / "python"
    probe = ("import json, sys, tailsitter_fmu, viewer, fmpy; "
             "print(json.dumps({'pkg': tailsitter_fmu.__file__, 'prefix': sys.prefix, 'base': sys.base_prefix}))")
    got = _run([str(venv_py), "-c", probe], tmp_path, _stock_env())
    assert got.returncode == 0, got.stderr
    info = json.loads(got.stdout)
    assert Path(info["pkg"]).resolve() == (repo / "tailsitter_fmu" / "__init__.py").resolve()  # editable
    assert Path(info["prefix"]).resolve() == (repo / ".venv").resolve() != Path(info["base"]).resolve()
    # the console scripts run, and the system's Python has nothing new
    cli = _run([str(repo / ".venv" / "bin" / "tailsitter-fmu"), "--help"], tmp_path, _stock_env())
    assert cli.returncode == 0 and "usage: tailsitter-fmu" in cli.stdout, cli.stderr
    assert _run([str(SYSTEM_PYTHON), "-c", "import tailsitter_fmu"], tmp_path, _stock_env()).returncode != 0
    second = _run(["bash", "scripts/setup.sh"], repo, _stock_env())
    assert second.returncode == 0, second.stderr
    assert "up to date" in second.stderr and "installing" not in second.stderr
    # a changed requirements.txt is noticed
    (repo / "requirements.txt").write_text((repo / "requirements.txt").read_text() + "\n# changed\n")
    third = _run(["bash", "scripts/setup.sh"], repo, _stock_env())
    assert third.returncode == 0 and "installing the pinned packages" in third.stderr, third.stderr


def _fake_python(path: Path, version_ok: bool, has_venv: bool) -> Path:
    """A stand-in interpreter: answers the version probe and the venv probe as told."""
    real = sys.executable
    path.write_text(f"""#!/bin/bash
case "$*" in
  *sys.version_info*) {'exec ' + real + ' "$@"' if version_ok else 'exit 1'} ;;
  *"import venv, ensurepip"*) exit {0 if has_venv else 1} ;;
  *) exec {real} "$@" ;;
esac
""")
    path.chmod(0o755)
    return path


@pytest.mark.parametrize("case", ["no-venv-module", "too-old", "missing"])
def test_setup_explains_an_unusable_python(tmp_path: Path, case: str) -> None:
    """A Python without venv names the Debian package to install; a too-old or missing one is named."""
    if case == "missing":
        python = str(tmp_path / "no-such-python")
    else:
        python = str(_fake_python(tmp_path / "python3", version_ok=case != "too-old", has_venv=False))
    venv = tmp_path / "venv"
    r = _run(["bash", "scripts/setup.sh"], ROOT, _stock_env(PYTHON=python, VENV=str(venv)))
    assert r.returncode == 1
    expected = {"no-venv-module": f"apt-get install python{sys.version_info[0]}.{sys.version_info[1]}-venv", "too-old": "is not a Python 3.11 or newer",
                "missing": "no such program"}[case]
    assert expected in r.stderr, r.stderr
    assert not venv.exists()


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
    assert "tailsitter-fmu = tailsitter_fmu.cli:main" in entry and "tailsitter-viewer = viewer.cli:main" in entry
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
