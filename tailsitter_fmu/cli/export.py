"""``tailsitter-fmu export --params vehicle.toml --out MyTailSitter.fmu [--fmi3]``: the TailSitter FMU
whose start values are your vehicle, in the modelDescription and in the binary alike, without a
compiler (docs/export.md).

The values are the FMU's defaults with the parameter file's (and ``--set``'s) changes, checked as the
FMU checks them: a bad value is refused, naming it, and nothing is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import UserError
from ..parameters import ParameterError, load_parameter_file, parse_assignments


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("export", help="the TailSitter FMU with your vehicle's start values (no compiler)",
                              description=__doc__)
    p.add_argument("--out", required=True, help="the FMU to write (.fmu)")
    p.add_argument("--params", metavar="FILE", help="vehicle parameter file (.toml or .json)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a parameter (repeatable)")
    p.add_argument("--fmi3", action="store_true", help="an FMI 3.0 FMU (default FMI 2.0)")
    p.add_argument("--base", metavar="PATH", help="the TailSitter FMU to start from (default: the library's, of the "
                   "FMI version asked)")
    return p


def default_base(fmi3: bool) -> Path:
    """The library's TailSitter FMU of an FMI version (fmu.py's places; the FMI 3.0 one is built
    beside the 2.0 one in a checkout)."""
    from ..fmu import CHECKOUT, FMUNotFound, build_in_checkout, default_fmu, in_checkout, packaged_fmu

    try:
        if not fmi3:
            return default_fmu()
        if in_checkout():
            p = CHECKOUT / "dist" / "TailSitter-fmi3.fmu"
            if p.is_file():
                return p
            p.parent.mkdir(parents=True, exist_ok=True)
            return build_in_checkout(p, ("--fmi", "3", "--platforms", "host"))
        p = packaged_fmu("TailSitter-fmi3")
        if p is None:
            raise FMUNotFound("no TailSitter-fmi3.fmu in the installed package; pass --base PATH")
        return p
    except FMUNotFound as e:
        raise UserError(str(e)) from None


def run(args: argparse.Namespace) -> int:
    from ..export import ExportError, export_fmu
    from ..files import check_writable

    out = Path(args.out)
    if out.suffix != ".fmu":
        raise UserError(f"--out {args.out!r}: an FMU's name ends in .fmu")
    try:
        overrides: dict[str, float] = {}
        if args.params:
            overrides.update(load_parameter_file(args.params))
        overrides.update(parse_assignments(args.set))
    except ParameterError as e:
        raise UserError(str(e)) from None
    check_writable(out)
    base = Path(args.base) if args.base else default_base(args.fmi3)
    try:
        r = export_fmu(overrides, base, out)
    except ExportError as e:
        raise UserError(str(e)) from None
    if args.base and r.fmi_version != (3 if args.fmi3 else 2):
        out.unlink(missing_ok=True)
        raise UserError(f"--base {args.base}: an FMI {r.fmi_version}.0 FMU, but FMI {'3.0' if args.fmi3 else '2.0'} "
                        "was asked")
    token = "GUID" if r.fmi_version == 2 else "instantiationToken"
    print(f"wrote {r.path} (FMI {r.fmi_version}.0, {token} {r.token}; binaries: {', '.join(r.platforms) or 'none'})")
    from ..variables import BY_NAME

    for k, (d, v) in sorted(r.changed.items()):
        f = (lambda x: str(int(x))) if BY_NAME[k].type == "Integer" else repr
        print(f"  {k} = {f(v)} (default {f(d)})")
    if not r.changed:
        print("  every start value is the default")
    return 0
