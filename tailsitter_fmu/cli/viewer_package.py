"""Where the web viewer's modules are imported from, for the commands that show a flight live.

The viewer's source is the folder ``viewer/`` of the checkout (``python -m viewer`` there, and the tests
import it as ``viewer``); the wheel installs the same folder as ``tailsitter_fmu.viewer``, so that the
project puts no top-level name but its own into site-packages (docs/install.md).  One process must use
one of the two names, or it would hold two copies of every viewer module: in a checkout whose
``viewer/`` is importable as ``viewer`` (the checkout's directory on ``sys.path``), that one; otherwise
(installed, or the checkout's editable install run from elsewhere) ``tailsitter_fmu.viewer``.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path
from types import ModuleType

INSTALLED = "tailsitter_fmu.viewer"


def viewer_package() -> str:
    """The name the viewer is imported by here: "viewer" (this checkout's folder) or "tailsitter_fmu.viewer"."""
    from ..fmu import CHECKOUT, in_checkout

    if in_checkout():
        try:
            spec = importlib.util.find_spec("viewer")
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.origin and Path(spec.origin).resolve() == (CHECKOUT / "viewer" / "__init__.py").resolve():
            return "viewer"
    return INSTALLED


def viewer_module(name: str) -> ModuleType:
    """The viewer's module ``name`` ("live", "loading", ...)."""
    return importlib.import_module(f"{viewer_package()}.{name}")
