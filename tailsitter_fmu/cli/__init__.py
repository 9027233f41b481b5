"""``tailsitter-fmu COMMAND`` (or ``python -m tailsitter_fmu COMMAND``): a thin layer over the library.

Each command lives in its own module ``cli/<command>.py`` exposing ``add_parser(subparsers)`` and
``run(args) -> int``.  Errors the user can fix (bad parameters, bad paths, bad scenario files) are
printed as one line ``error: ...`` with exit code 2; nothing half-written is left behind.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

COMMANDS = ("trim", "simulate", "sweep", "controller", "sitl", "identify", "export")


class UserError(Exception):
    """An error caused by the user's input; printed without a traceback."""


def cli_default_fmu() -> Path:
    """The library's default FMU, with its failure as a UserError."""
    from ..fmu import FMUNotFound, default_fmu

    try:
        return default_fmu()
    except FMUNotFound as e:
        raise UserError(str(e)) from None


def main(argv: list[str] | None = None) -> int:
    """The command line; its exit status (0, 1 a flight or study that failed, 2 the user's error, 130
    Ctrl-C, 141 the reader of standard output left: cli/ending.py)."""
    from .ending import run_command

    return run_command(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    prog = "tailsitter-fmu" if Path(sys.argv[0]).stem == "tailsitter-fmu" else "python -m tailsitter_fmu"
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    modules = {}
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"tailsitter_fmu.cli.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"tailsitter_fmu.cli.{name}":
                continue
            raise
        mod.add_parser(sub)
        modules[name] = mod
    args = parser.parse_args(argv)
    from ..envelope_plot import EnvelopeFileError
    from ..files import OutputPathError
    from ..parameters import ParameterError

    try:
        return int(modules[args.command].run(args))
    except (UserError, ParameterError, OutputPathError, EnvelopeFileError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
