"""The build hook of the wheel: the built FMUs go into the package as data.

``pip install .`` / ``pip wheel .`` run setuptools' build_py; this subclass then builds
``tailsitter_fmu/data/TailSitter.fmu`` (FMI 2.0) and ``TailSitter-fmi3.fmu`` (FMI 3.0), the controller
``TailSitterController.fmu`` and ``-fmi3.fmu`` (its default design computed here, through this
machine's build of the plant: numpy, scipy and fmpy are build requirements) and this machine's
closed-loop master ``data/loop/<platform>/tsloop.so`` from ``fmu_src/`` with the same code as
``python build.py`` (loaded from this source tree under a private module name), so that an installed
package flies without the source tree.  Editable installs
(``pip install -e .``) skip it: they find the checkout's ``dist/`` FMU (``tailsitter_fmu.fmu``).

Platforms: ``$TAILSITTER_FMU_PLATFORMS`` (``build.py --platforms`` syntax), else every platform
whose cross toolchain is here (this machine's always; win64 with Debian's mingw-w64; macOS and
aarch64-linux with PyPI's ziglang importable).  A wheel whose FMUs carry every platform is
``py3-none-any`` (it installs anywhere); otherwise it is tagged for this machine only.  Building
needs x86_64 Linux (the toolchains are Debian's); docs/install.md.  Everything else is in
pyproject.toml.
"""

from __future__ import annotations

import importlib.util
import os
import platform
import shutil
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.bdist_wheel import bdist_wheel, get_platform
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
_builder = None


def builder():
    """build.py of this tree, loaded under a private name (never `import build`: PyPA's build
    package has that name)."""
    global _builder
    if _builder is None:
        spec = importlib.util.spec_from_file_location("_tailsitter_build", HERE / "build.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        _builder = mod
    return _builder


def wheel_platforms() -> tuple[str, ...]:
    from fmubuild import TARGETS, parse_platforms

    asked = os.environ.get("TAILSITTER_FMU_PLATFORMS")
    if asked:
        return parse_platforms(asked)
    names = ["host"]
    if shutil.which("x86_64-w64-mingw32-gcc"):
        names.append("win64")
    if importlib.util.find_spec("ziglang") is not None:
        names += ["darwin64", "aarch64-linux"]
    chosen = parse_platforms(names)
    return chosen if set(chosen) != set(TARGETS) else tuple(TARGETS)


def universal() -> bool:
    from fmubuild import TARGETS

    return set(wheel_platforms()) == set(TARGETS)


class BuildPyWithFMU(build_py):
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
            raise SystemExit("building the FMUs from source needs x86_64 Linux (Debian's cross toolchains); "
                             "install a wheel built there instead (docs/install.md)")
        b = builder()
        out = Path(self.build_lib) / "tailsitter_fmu" / "data" / "TailSitter.fmu"
        try:
            platforms = wheel_platforms()
            b.build_all(out, platforms=platforms, verbose=True)
            b.build_controller(out.with_name("TailSitterController.fmu"), platforms, verbose=True,
                               plant=out if "x86_64-linux" in platforms else None)
            b.build_loop(b.loop_path(out.parent), verbose=True)
        except b.BuildError as e:
            raise SystemExit(f"building the FMUs for the wheel failed: {e}") from None


class BdistWheel(bdist_wheel):
    """py3-none-any when the FMUs carry every platform; else tagged for this machine (py3-none-<plat>).
    The files stay in purelib either way: only the FMUs' binaries are platform-specific."""

    def get_tag(self) -> tuple[str, str, str]:
        if universal():
            return super().get_tag()
        plat = get_platform(self.bdist_dir).replace("-", "_").replace(".", "_")
        return "py3", "none", plat


sys.path.insert(0, str(HERE))  # fmubuild, beside this file
setup(cmdclass={"build_py": BuildPyWithFMU, "bdist_wheel": BdistWheel})
