"""fmu.default_fmu and fmu.loop_library in a checkout: built when missing, rebuilt when an input changed
after the build (as make would), reused otherwise.  The checkout here is a copy whose build.py records
its calls and writes a placeholder (the real build is tests/test_build.py's)."""

from __future__ import annotations

import os
import shutil
import textwrap
from pathlib import Path

import pytest

from tailsitter_fmu import fmu

FAKE_BUILD = textwrap.dedent("""
    import sys
    from pathlib import Path
    args = sys.argv[1:]
    out = Path(args[args.index("--out") + 1])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(" ".join(args))
    with open(Path(__file__).with_name("calls.log"), "a") as f:
        f.write(" ".join(args) + "\\n")
""")


@pytest.fixture()
def checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "checkout"
    shutil.copytree(fmu.CHECKOUT / "fmu_src", root / "fmu_src")
    shutil.copytree(fmu.CHECKOUT / "fmubuild", root / "fmubuild", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(fmu.PACKAGE_DIR, root / "tailsitter_fmu", ignore=shutil.ignore_patterns("__pycache__", "data"))
    (root / "build.py").write_text(FAKE_BUILD)
    past = 1_700_000_000
    for f in root.rglob("*"):
        os.utime(f, (past, past))
    monkeypatch.setattr(fmu, "CHECKOUT", root)
    monkeypatch.setattr(fmu, "_host", lambda: ("x86_64-linux", "so"))
    return root


def _calls(root: Path) -> list[str]:
    log = root / "calls.log"
    return log.read_text().splitlines() if log.is_file() else []


def _touch(f: Path, t: int) -> None:
    os.utime(f, (t, t))


@pytest.mark.parametrize("name,edited", [
    (fmu.PLANT, "fmu_src/model.c"), (fmu.PLANT, "tailsitter_fmu/variables.py"),
    (fmu.CONTROLLER, "tailsitter_fmu/flight/controller_design.py"), ("loop", "fmu_src/sitl_bridge.c")])
def test_built_when_missing_reused_when_current_rebuilt_when_an_input_is_newer(checkout: Path, name: str,
                                                                                 edited: str) -> None:
    def find() -> Path | None:
        return fmu.loop_library() if name == "loop" else fmu.default_fmu(name)

    p = find()
    assert p is not None and p.is_file() and len(_calls(checkout)) == 1
    assert ("--model loop" in _calls(checkout)[0]) == (name == "loop")
    _touch(p, 1_800_000_000)
    assert find() == p and len(_calls(checkout)) == 1           # current: reused, not rebuilt
    assert fmu.stale_input(p, name) is None
    _touch(checkout / edited, 1_800_000_100)                    # the user edits a source
    assert fmu.stale_input(p, name) == checkout / edited
    assert find() == p and len(_calls(checkout)) == 2           # rebuilt from the edit
    _touch(p, 1_800_000_200)
    assert find() == p and len(_calls(checkout)) == 2


def test_a_python_module_the_plant_is_not_built_from_does_not_rebuild_it(checkout: Path) -> None:
    p = fmu.default_fmu(fmu.PLANT)
    _touch(p, 1_800_000_000)
    _touch(checkout / "tailsitter_fmu" / "cli" / "simulate.py", 1_800_000_100)
    assert fmu.default_fmu(fmu.PLANT) == p and len(_calls(checkout)) == 1


def test_a_failed_rebuild_of_the_loop_falls_back_to_the_python_master(checkout: Path) -> None:
    p = fmu.loop_library()
    assert p is not None
    _touch(p, 1_800_000_000)
    (checkout / "build.py").write_text("import sys\nsys.exit('compiler not found')\n")
    _touch(checkout / "build.py", 1_800_000_100)
    assert fmu.loop_library() is None


def test_the_plant_build_failing_names_the_reason(checkout: Path) -> None:
    (checkout / "build.py").write_text("import sys\nsys.exit('cc: error: model.c: No such file')\n")
    with pytest.raises(fmu.FMUNotFound, match="building .*TailSitter.fmu failed: cc: error: model.c"):
        fmu.default_fmu(fmu.PLANT)
