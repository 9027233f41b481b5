"""Where the FMUs are: the one place that answers "which FMU do I fly when the user names none".

``default_fmu(name)`` (``name``: ``TailSitter``, the plant, or ``TailSitterController``, the
reference controller with its default design) looks, in this order,

1. in a source checkout (this package next to ``build.py`` and ``fmu_src/``, as in ``git clone`` or
   ``pip install -e .``): ``dist/<name>.fmu``, built by running ``build.py`` in a subprocess when it
   is missing or older than one of its inputs (``build_inputs``: edit ``fmu_src/model.c`` and the next
   flight flies the edit, as ``make`` would);
2. in the installed package: the FMU that the wheel carries as package data
   (``tailsitter_fmu/data/<name>.fmu``, built from ``fmu_src/`` when the wheel was built).

``loop_library()`` finds the compiled closed-loop master (fmu_src/cosim_loop.c) the same way:
``dist/loop/<platform>/tsloop.<ext>`` in a checkout (built when missing or stale), the wheel's
``tailsitter_fmu/data/loop/<platform>/`` when installed, else None (flight/masters.py then runs the
loop from Python).

Nothing is ever written into site-packages: an installed package only reads its own FMU.
The library never imports ``build.py``: the checkout's build runs as a separate process.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
CHECKOUT = PACKAGE_DIR.parent
DATA_DIR = PACKAGE_DIR / "data"
PLANT = "TailSitter"
CONTROLLER = "TailSitterController"
BUILD_TIMEOUT = 600.0  # s


class FMUNotFound(RuntimeError):
    """No FMU where one was expected, and none could be built; the message says where it looked."""


def in_checkout() -> bool:
    """Is this package running from a source checkout (so that it can build its FMUs)?"""
    return (CHECKOUT / "build.py").is_file() and (CHECKOUT / "fmu_src").is_dir()


def packaged_fmu(name: str = PLANT) -> Path | None:
    """The FMU shipped inside the installed package, if there is one."""
    p = DATA_DIR / f"{name}.fmu"
    return p if p.is_file() else None


def checkout_fmu(name: str = PLANT) -> Path:
    return CHECKOUT / "dist" / f"{name}.fmu"


# What a checkout's build reads, relative to the checkout: the C sources, the generator and the variable
# and file-format tables it generates from; the controller's default design is computed by the package.
PLANT_INPUTS = ("build.py", "fmu_src", "fmubuild", "tailsitter_fmu/__init__.py", "tailsitter_fmu/variables.py",
                "tailsitter_fmu/controller_variables.py", "tailsitter_fmu/controller_format.py",
                "tailsitter_fmu/start_format.py")
CONTROLLER_INPUTS = ("build.py", "fmu_src", "fmubuild", "tailsitter_fmu")


def build_inputs(name: str = PLANT) -> list[Path]:
    """The checkout's files that ``dist/<name>.fmu`` (or the loop library, ``name="loop"``) is built from."""
    files: list[Path] = []
    for rel in CONTROLLER_INPUTS if name == CONTROLLER else PLANT_INPUTS:
        p = CHECKOUT / rel
        if p.is_dir():
            files += [f for f in p.rglob("*") if f.is_file() and f.suffix in (".c", ".h", ".py", ".toml", ".md")
                      and "__pycache__" not in f.parts]
        elif p.is_file():
            files.append(p)
    return files


def stale_input(built: Path, name: str = PLANT) -> Path | None:
    """An input of ``built`` changed after it was built (the newest such), or None if it is up to date."""
    mtime = built.stat().st_mtime_ns
    newest = max(build_inputs(name), key=lambda f: f.stat().st_mtime_ns, default=None)
    return newest if newest is not None and newest.stat().st_mtime_ns > mtime else None


def build_in_checkout(out: Path, extra_args: tuple[str, ...] = ("--fmi", "2", "--platforms", "host")) -> Path:
    """Run the checkout's ``build.py --out OUT`` in a subprocess (same interpreter); by default the
    FMI 2.0 FMU with this machine's binary only (what flying here needs; no cross toolchain)."""
    cmd = [sys.executable, str(CHECKOUT / "build.py"), "--out", str(out), "--quiet", *extra_args]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=CHECKOUT, timeout=BUILD_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise FMUNotFound(f"building {out} took more than {BUILD_TIMEOUT:g} s: {' '.join(cmd)}") from None
    except OSError as e:
        raise FMUNotFound(f"cannot run {' '.join(cmd)}: {e.strerror}") from None
    if proc.returncode != 0 or not out.is_file():
        detail = (proc.stderr or proc.stdout).strip().splitlines()
        raise FMUNotFound(f"building {out} failed: " + ("; ".join(detail[-3:]) or f"exit status {proc.returncode}"))
    return out


def default_fmu(name: str = PLANT) -> Path:
    """The FMU to fly when none is given (see the module doc for where it comes from).

    Raises ``FMUNotFound`` naming where it looked.
    """
    if name not in (PLANT, CONTROLLER):
        raise FMUNotFound(f"no FMU called {name!r} (known: {PLANT}, {CONTROLLER})")
    if in_checkout():
        p = checkout_fmu(name)
        if p.is_file() and stale_input(p, name) is None:
            return p
        p.parent.mkdir(parents=True, exist_ok=True)
        if name == CONTROLLER:
            return build_in_checkout(p, ("--model", "controller", "--fmi", "2", "--platforms", "host"))
        return build_in_checkout(p)
    p = packaged_fmu(name)
    if p is not None:
        return p
    raise FMUNotFound(f"no {name}.fmu in {DATA_DIR} and no source tree to build it from; "
                      "pass the FMU's path explicitly (--fmu PATH)")


def controller_for(plant: str | Path | None) -> Path:
    """The controller FMU to fly a plant with: the TailSitterController.fmu beside the plant FMU when
    there is one (build.py writes them together), else ``default_fmu(CONTROLLER)``."""
    if plant is not None:
        p = Path(plant).with_name(f"{CONTROLLER}.fmu")
        if p.is_file():
            return p
    return default_fmu(CONTROLLER)


def _host() -> tuple[str, str]:
    """(FMI 3 platform tuple, shared-library extension) of this machine."""
    import platform as pf

    machine = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64", "aarch64": "aarch64"}.get(
        pf.machine().lower(), pf.machine().lower())
    system, ext = ("windows", "dll") if sys.platform.startswith("win") else (
        ("darwin", "dylib") if sys.platform == "darwin" else ("linux", "so"))
    return f"{machine}-{system}", ext


def loop_library() -> Path | None:
    """The compiled closed-loop master for this machine, or None where there is none (see the module
    doc).  In a checkout it is built when missing; a failed build is None too (the Python master)."""
    tup, ext = _host()
    if in_checkout():
        p = CHECKOUT / "dist" / "loop" / tup / f"tsloop.{ext}"
        if p.is_file() and (tup != "x86_64-linux" or stale_input(p, "loop") is None):
            return p
        if tup != "x86_64-linux":
            return None
        try:
            return build_in_checkout(p, ("--model", "loop"))
        except FMUNotFound:
            return None
    p = DATA_DIR / "loop" / tup / f"tsloop.{ext}"
    return p if p.is_file() else None
