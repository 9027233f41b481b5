"""``python -m tailsitter_fmu simulate SCENARIO``: fly a closed-loop scenario through the FMU to CSV.

SCENARIO is a built-in name (the files of tailsitter_fmu/flight/builtin/, listed under the argument
below) or a scenario .toml file (format: docs/control.md).  Everything is validated before any simulation runs; bad input prints
``error: ...``, exits 2 and writes nothing.  ``--live`` shows the flight in the web viewer while
it is simulated (in real time, or as fast as it is computed with ``--live-rate compute``), then
keeps serving it until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import UserError, cli_default_fmu
from ..parameters import ParameterError, load_parameter_file, parse_assignments



def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from ..flight.scenario_file import builtin_names

    names = builtin_names()
    p = subparsers.add_parser("simulate", help=f"fly a closed-loop scenario ({', '.join(names)}, or a .toml file) "
                              "through the FMU to CSV", description=__doc__)
    p.add_argument("scenario", metavar="SCENARIO", help=" | ".join(names) + " | path/to/file.toml")
    p.add_argument("--out", required=True, help="result CSV (FMPy layout: time, every output and input)")
    p.add_argument("--params", metavar="FILE", help="parameter file (.toml or .json), over the scenario's [parameters]")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a parameter (repeatable)")
    p.add_argument("--fmu", metavar="PATH", help="FMU to fly (default: the checkout's dist/TailSitter.fmu, built if missing, "
                   "or the one installed with the package)")
    p.add_argument("--step", type=float, metavar="S", help="communication step in s (default: the scenario's, 0.01)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    live = p.add_argument_group("live view (web viewer while the flight is simulated)")
    live.add_argument("--live", action="store_true", help="serve the viewer, wait for a browser tab, then fly and show "
                      "the flight as it is computed; keep serving it afterwards until Ctrl-C")
    live.add_argument("--live-rate", choices=("realtime", "compute"), default="realtime",
                      help="realtime: pace the simulation to the wall clock (default); compute: as fast as it runs")
    live.add_argument("--envelope", metavar="ENVELOPE.csv", help="trim envelope to show with the live flight")
    live.add_argument("--port", type=int, default=8080, help="viewer port (default 8080)")
    live.add_argument("--host", default="127.0.0.1", help="viewer interface (default 127.0.0.1)")
    return p


def _start_live(args: argparse.Namespace, params: dict[str, float], out: Path):  # type: ignore[no-untyped-def]
    """The live viewer (imported only here: the library does not depend on the viewer)."""
    from .viewer_package import viewer_module

    try:
        LiveViewer = viewer_module("live").LiveViewer
        loading, vehicle = viewer_module("loading"), viewer_module("vehicle")
        LoadError, load_envelope = loading.LoadError, loading.load_envelope
        GeometryError, VehicleGeometry = vehicle.GeometryError, vehicle.VehicleGeometry
    except ImportError as e:
        raise UserError(f"--live needs the web viewer, which cannot be imported here ({e}); install the project "
                        "with its dependencies (scripts/setup.sh, or pip install viser)") from None
    try:
        geom = VehicleGeometry.from_parameters(params)
        env = load_envelope(args.envelope) if args.envelope else None
    except (GeometryError, LoadError) as e:
        raise UserError(str(e)) from None
    try:
        return LiveViewer(args.host, args.port, geom, params, name=out.name, envelope=env,
                          realtime=args.live_rate == "realtime")
    except OSError as e:
        raise UserError(f"cannot serve the live viewer on {args.host}:{args.port}: {e}") from None


def run(args: argparse.Namespace) -> int:
    from ..files import check_writable
    from ..flight.scenarios import FlightError, ScenarioError, load, run as run_scenario, validate

    try:
        sc = load(args.scenario)
        if args.step is not None:
            sc = sc.with_step(args.step)
            from ..flight.scenarios import validate_settings

            validate_settings(sc)
        extra: dict[str, float] = {}
        if args.params:
            extra.update(load_parameter_file(args.params))
        extra.update(parse_assignments(args.set))
        validate(sc, extra)
    except (ScenarioError, ParameterError) as e:
        raise UserError(str(e)) from None
    if args.envelope and not args.live:
        raise UserError("--envelope is for the live view: add --live")
    if args.live and not 0 < args.port < 65536:
        raise UserError(f"--port {args.port} is not a valid port number (1..65535)")
    out = check_writable(args.out)
    fmu = Path(args.fmu) if args.fmu else cli_default_fmu()
    if not fmu.is_file():
        raise UserError(f"FMU {str(fmu)!r} does not exist")
    live = _start_live(args, dict(sc.params(extra)), Path(out)) if args.live else None
    written = False
    try:
        if live is not None:
            print(f"live view: open {live.url}{live.port_note} (the flight starts when a browser tab is connected)",
                  flush=True)
            live.wait_for_browser()
        try:
            res = run_scenario(sc, fmu=fmu, params=extra, progress=not args.no_progress and live is None,
                               on_rows=live.on_rows if live is not None else None)
        except FlightError as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
        finally:
            if live is not None:
                live.finish()
        from ..simulation import write_result

        write_result(res.result, out)
        written = True
        print(res.summary())
        print(f"wrote {out}", flush=True)
        if live is not None:
            print(f"live view: the flight is complete; still serving it at {live.url} (Ctrl-C stops)", flush=True)
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        if live is None:
            raise
        if not written:
            print("interrupted: the flight did not finish, nothing written", file=sys.stderr)
            return 130
    finally:
        if live is not None:
            live.close()
    return 0
