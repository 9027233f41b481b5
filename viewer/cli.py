"""Command line: ``python -m viewer RESULT.csv|FLIGHT.bin|FLIGHT.ulg [MORE ...] [--envelope E.csv] [--params FILE] [--port N] [--host H]``."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from tailsitter_fmu.cli.ending import SIGINT_STATUS, run_command
from tailsitter_fmu.files import OutputPathError, check_writable
from tailsitter_fmu.parameters import ParameterError, default_parameters, load_parameter_file, with_overrides

from .loading import LoadError, load_envelope, load_trajectory
from .runs import MAX_RUNS
from .vehicle import GeometryError, VehicleGeometry


def build_parser() -> argparse.ArgumentParser:
    prog = "tailsitter-viewer" if Path(sys.argv[0]).stem == "tailsitter-viewer" else f"python -m {__package__ or 'viewer'}"
    ap = argparse.ArgumentParser(prog=prog, description=(
        "3D web viewer of tail-sitter flights (FMPy CSV, structured .npy, ArduPilot .bin or PX4 .ulg logs): playback, HUD, plots of any "
        "signal against its setpoint, several runs compared on one timeline, the trim envelope linked to "
        "the flight, offline HTML export."))
    ap.add_argument("result", nargs="+", help="trajectory file(s): FMPy CSV (write_csv), .npy structured array, or a flight log "
                    "(ArduPilot DataFlash .bin, PX4 ULog .ulg; docs/logs.md); "
                    f"the first is the primary run, the others (up to {MAX_RUNS} in all) are compared with it")
    ap.add_argument("--envelope", metavar="ENVELOPE.csv", help="trim envelope CSV (theta_deg, airspeed, omega, delta_deg, ...)")
    ap.add_argument("--params", metavar="FILE", help="vehicle parameter file (TOML or JSON) for the geometry")
    ap.add_argument("--port", type=int, default=8080, help="port of the web server (default 8080)")
    ap.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1; 0.0.0.0 for all)")
    ap.add_argument("--export-html", metavar="OUT.html", help="write a self-contained offline HTML of the trajectory and exit")
    return ap


def load_params(params: str | None) -> dict[str, float]:
    over = load_parameter_file(params) if params else {}
    return dict(with_overrides(default_parameters(), over))


def load_geometry(params: str | None) -> VehicleGeometry:
    return VehicleGeometry.from_parameters(load_params(params))


def main(argv: Sequence[str] | None = None) -> int:
    """The viewer's command line; its exit status (0, also when Ctrl-C stops it serving; 2 bad input;
    130 Ctrl-C before it serves; 141 the reader of standard output left: tailsitter_fmu/cli/ending.py)."""
    return run_command(lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        if not 0 < args.port < 65536:
            raise LoadError(f"--port {args.port} is not a valid port number (1..65535)")
        if len(args.result) > MAX_RUNS:
            raise LoadError(f"{len(args.result)} result files: at most {MAX_RUNS} runs can be compared at once")
        params = load_params(args.params)
        geom = VehicleGeometry.from_parameters(params)
        trajs = [load_trajectory(r) for r in args.result]
        env = load_envelope(args.envelope) if args.envelope else None
        if args.export_html:
            check_writable(args.export_html)
    except (LoadError, ParameterError, GeometryError, OutputPathError) as e:
        print(f"{ap.prog}: error: {e}", file=sys.stderr)
        return 2

    if args.export_html:
        from .export import export_html

        try:
            from .runs import RunSet

            runs = RunSet(trajs, float(params.get("ground_d", 0.0)))
            out = export_html(runs, geom, args.export_html, envelope=env, params=params)
        except OSError as e:
            print(f"{ap.prog}: error: cannot write {args.export_html!r}: {e}", file=sys.stderr)
            return 2
        print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
        return 0

    import viser

    from .app import ViewerApp

    try:
        server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    except OSError as e:
        print(f"{ap.prog}: error: cannot listen on {args.host}:{args.port}: {e}", file=sys.stderr)
        return 2
    from .live import port_note

    host = "localhost" if args.host in ("127.0.0.1", "0.0.0.0", "") else args.host
    app = None
    serving = False
    try:
        app = ViewerApp(server, trajs, geom, env, source=Path(args.result[0]), params=params)
        for t in trajs:
            print(f"viewer: showing {t.name} ({t.n} samples, {t.duration:.2f} s)")
        serving = True   # from the line that says so, Ctrl-C is how it ends: status 0
        print(f"viewer: open http://{host}:{server.get_port()}{port_note(args.port, server.get_port())}", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        if not serving:
            print("interrupted", file=sys.stderr)
            return SIGINT_STATUS
    finally:
        if app is not None:
            app.close()
        server.stop()
    return 0
