"""Installing the product as a user would: scripts/setup.sh on the system Python (the wheel: test_wheel.py).

The set-up test runs ``scripts/setup.sh`` in a copy of this checkout with ``PATH=/usr/bin:/bin`` (the
stock Debian machine: only the system's Python, PEP 668), then imports the package from the new
``.venv``.  It uses the network (PyPI) only as far as pip's cache does not already hold the packages.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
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
    probe = ("import json, sys, tailsitter_fmu, tailsitter_fmu.viewer, fmpy; from tailsitter_fmu.cli.viewer_package import "
             "viewer_package; print(json.dumps({'pkg': tailsitter_fmu.__file__, 'prefix': sys.prefix, 'base': sys.base_prefix,"
             " 'viewer': tailsitter_fmu.viewer.__file__, 'as': viewer_package()}))")
    got = _run([str(venv_py), "-c", probe], tmp_path, _stock_env())
    assert got.returncode == 0, got.stderr
    info = json.loads(got.stdout)
    assert Path(info["pkg"]).resolve() == (repo / "tailsitter_fmu" / "__init__.py").resolve()  # editable
    # the viewer's folder under the installed name, from anywhere (the checkout itself imports it as viewer)
    assert Path(info["viewer"]).resolve() == (repo / "viewer" / "__init__.py").resolve()
    assert info["as"] == "tailsitter_fmu.viewer"
    inside = _run([str(venv_py), "-c", "from tailsitter_fmu.cli.viewer_package import viewer_package; "
                   "print(viewer_package())"], repo, _stock_env())
    assert inside.stdout.strip() == "viewer", inside.stdout + inside.stderr
    viewer_help = _run([str(repo / ".venv" / "bin" / "tailsitter-viewer"), "--help"], tmp_path, _stock_env())
    assert viewer_help.returncode == 0 and "usage: tailsitter-viewer" in viewer_help.stdout, viewer_help.stderr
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
