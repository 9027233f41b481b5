"""``tailsitter-fmu controller --params vehicle.toml --out MyController.fmu``: re-design the reference
controller for another vehicle, without a compiler.

Designs the gain-scheduled LQR of flight/control.py through the TailSitter FMU (its linearisations
for the vehicle's parameters) for the built-in scenarios (or ``--scenario``, repeatable; profile k is
the k-th), and writes a copy of the controller FMU whose only difference is its
resources/controller.dat (docs/controller_fmu.md).  Bad input prints ``error: ...``, exits 2 and
writes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import UserError
from ..parameters import ParameterError, load_parameter_file, parse_assignments


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("controller", help="re-design the controller FMU for a vehicle (no compiler): writes "
                              "a copy with a new resources/controller.dat", description=__doc__)
    p.add_argument("--out", required=True, help="the controller FMU to write (.fmu)")
    p.add_argument("--params", metavar="FILE", help="vehicle parameter file (.toml or .json)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a parameter (repeatable)")
    p.add_argument("--scenario", action="append", default=[], metavar="SCENARIO",
                   help="a profile to carry: built-in name or scenario .toml (repeatable; default: transition, "
                        "hover, turn, deadstick, mission)")
    p.add_argument("--fmu", metavar="PATH", help="the TailSitter FMU to linearise (default: the library's)")
    p.add_argument("--base", metavar="PATH", help="the controller FMU to copy (default: the library's; an FMI 3.0 "
                   "one gives an FMI 3.0 copy)")
    return p


def run(args: argparse.Namespace) -> int:
    from fmpy import read_model_description

    from ..files import check_writable
    from ..flight.controller_design import DEFAULT_PROFILES, design_data
    from ..flight.controller_export import MAX_PROFILES, ControllerDataError, write_fmu
    from ..flight.scenarios import FlightError, ScenarioError, load
    from ..fmu import FMUNotFound, controller_for, default_fmu
    from ..simulation import unpack
    from ..variables import INITIAL_STATE_PARAMETERS

    out = Path(args.out)
    if out.suffix != ".fmu":
        raise UserError(f"--out {args.out!r}: an FMU's name ends in .fmu")
    try:
        params: dict[str, float] = {}
        if args.params:
            params.update(load_parameter_file(args.params))
        params.update(parse_assignments(args.set))
        scenarios = [load(s) for s in (args.scenario or DEFAULT_PROFILES)]
    except (ScenarioError, ParameterError) as e:
        raise UserError(str(e)) from None
    start = sorted(set(params) & set(INITIAL_STATE_PARAMETERS))
    if start:   # the profiles set the start: these would be silently dropped
        raise UserError(f"{', '.join(start)}: initial-state parameters do not change the controller (each "
                        "profile starts the TailSitter at its own first point)")
    if len(scenarios) > MAX_PROFILES:
        raise UserError(f"{len(scenarios)} scenarios: a controller data file holds at most {MAX_PROFILES} profiles")
    check_writable(out)
    try:
        plant = Path(args.fmu) if args.fmu else default_fmu()
        base = Path(args.base) if args.base else controller_for(args.fmu)
    except FMUNotFound as e:
        raise UserError(str(e)) from None
    for what, p in (("--fmu", plant), ("--base", base)):
        if not p.is_file():
            raise UserError(f"{what} {str(p)!r} does not exist")
    try:
        version = read_model_description(str(plant)).fmiVersion
    except Exception as e:   # FMPy's reader raises what the zip or the XML parser raise
        raise UserError(f"--fmu {str(plant)!r}: not a readable FMU ({e})") from None
    if version != "2.0":
        raise UserError(f"--fmu {str(plant)!r} is an FMI {version} FMU: the design linearises the FMI 2.0 "
                        "TailSitter.fmu (build.py --fmi 2)")
    u = unpack(plant)
    try:
        data = design_data(u, scenarios, params)
    except ScenarioError as e:
        raise UserError(str(e)) from None
    except FlightError as e:
        raise UserError(f"the design failed: {e}") from None
    finally:
        u.close()
    try:
        write_fmu(base, data, out)
    except ControllerDataError as e:
        raise UserError(str(e)) from None
    names = ", ".join(f"{k} = {sc.common.name or sc.kind}" for k, sc in enumerate(scenarios, start=1))
    print(f"wrote {out}: the controller designed for {'the given vehicle' if params else 'the default vehicle'} "
          f"({len(data)} bytes of resources/controller.dat); profiles {names}")
    return 0
