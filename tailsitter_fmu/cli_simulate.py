"""``python -m tailsitter_fmu simulate SCENARIO``: fly a closed-loop scenario through the FMU to CSV.

SCENARIO is a built-in name (hover, transition, turn, deadstick) or a scenario .toml file
(format: docs/control.md).  Everything is validated before any simulation runs; bad input prints
``error: ...``, exits 2 and writes nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .cli import UserError
from .parameters import ParameterError, load_parameter_file, parse_assignments

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_FMU = ROOT / "dist" / "TailSitter.fmu"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("simulate", help="fly a closed-loop scenario (hover, transition, turn, deadstick, "
                              "or a .toml file) through the FMU to CSV", description=__doc__)
    p.add_argument("scenario", metavar="SCENARIO", help="hover | transition | turn | deadstick | path/to/file.toml")
    p.add_argument("--out", required=True, help="result CSV (FMPy layout: time, every output and input)")
    p.add_argument("--params", metavar="FILE", help="parameter file (.toml or .json), over the scenario's [parameters]")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a parameter (repeatable)")
    p.add_argument("--fmu", metavar="PATH", help=f"FMU to fly (default {DEFAULT_FMU.relative_to(ROOT)}, built if missing)")
    p.add_argument("--step", type=float, metavar="S", help="communication step in s (default: the scenario's, 0.01)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def default_fmu() -> Path:
    """dist/TailSitter.fmu, built with build.build() if it is missing and the source tree is there."""
    if DEFAULT_FMU.is_file():
        return DEFAULT_FMU
    build_py = ROOT / "build.py"
    if not (build_py.is_file() and (ROOT / "fmu_src").is_dir()):
        raise UserError(f"no FMU at {DEFAULT_FMU} and no source tree to build it from; pass --fmu PATH")
    sys.path.insert(0, str(ROOT))
    try:
        import build as build_mod  # the project's build.py

        build_mod.build(DEFAULT_FMU, verbose=False)
    except Exception as e:  # a compiler failure is reported, not a traceback
        raise UserError(f"building {DEFAULT_FMU} failed: {e}") from None
    finally:
        sys.path.remove(str(ROOT))
    return DEFAULT_FMU


def run(args: argparse.Namespace) -> int:
    from .files import check_writable
    from .scenarios import FlightError, ScenarioError, load, run as run_scenario, validate

    try:
        sc = load(args.scenario)
        if args.step is not None:
            sc = sc.with_step(args.step)
            from .scenarios import validate_settings

            validate_settings(sc)
        extra: dict[str, float] = {}
        if args.params:
            extra.update(load_parameter_file(args.params))
        extra.update(parse_assignments(args.set))
        validate(sc, extra)
    except (ScenarioError, ParameterError) as e:
        raise UserError(str(e)) from None
    out = check_writable(args.out)
    fmu = Path(args.fmu) if args.fmu else default_fmu()
    if not fmu.is_file():
        raise UserError(f"FMU {str(fmu)!r} does not exist")
    try:
        res = run_scenario(sc, fmu=fmu, params=extra, progress=not args.no_progress)
    except FlightError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    from .simulation import write_result

    write_result(res.result, out)
    print(res.summary())
    print(f"wrote {out}")
    return 0
