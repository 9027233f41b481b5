"""``tailsitter-fmu sitl ardupilot``: ArduPlane's software-in-the-loop simulation flying the TailSitter
FMU, through ArduPilot's JSON physics interface (docs/sitl.md).

With ``--mission FILE`` (or ``--mission circuit``, the shipped one) it starts ArduPlane SITL, uploads
the mission, arms, flies it in AUTO and prints a summary; the exit status is 1 when the vehicle did
not land upright on its tail.  Without it, it starts ArduPlane and serves it until it stops (connect
a ground station to tcp:127.0.0.1:5760); with ``--attach`` it serves an ArduPlane started elsewhere
(``sim_vehicle.py -v ArduPlane -f JSON:127.0.0.1 --add-param-file=mavion.parm``).  The flight is
written as a result CSV (``tailsitter-viewer FILE``) and ArduPilot's log beside it (.bin).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from . import UserError, cli_default_fmu
from .ending import SIGINT_STATUS
from ..parameters import ParameterError, load_parameter_file, parse_assignments

SHIPPED_FILES = ("mavion.parm", "mavion-mixer.toml", "circuit.waypoints")


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sitl", help="software in the loop: ArduPilot's autopilot flying the FMU",
                              description=__doc__)
    sub = p.add_subparsers(dest="autopilot", required=True, metavar="AUTOPILOT")
    a = sub.add_parser("ardupilot", help="ArduPlane SITL through ArduPilot's JSON physics interface",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--mission", metavar="FILE", help="fly this ArduPilot waypoint file unattended (QGC WPL 110; "
                   "'circuit': the shipped take-off, transition, circuit and landing)")
    a.add_argument("--out", default="sitl.csv", metavar="FILE.csv",
                   help="the flight as a result CSV (default sitl.csv); ArduPilot's log beside it as FILE.bin")
    a.add_argument("--ardupilot", metavar="PATH", help="ArduPlane SITL binary, or an ArduPilot checkout with "
                   "build/sitl/bin/arduplane (default: $TAILSITTER_ARDUPLANE, arduplane on PATH, or the shared "
                   "build beside the checkout)")
    a.add_argument("--attach", action="store_true", help="do not start ArduPlane: serve one started elsewhere")
    a.add_argument("--defaults", action="append", default=[], metavar="PARM",
                   help="ArduPilot parameter file (repeatable; default: the MAVion's mavion.parm)")
    a.add_argument("--mixer", metavar="FILE.toml", help="servo outputs to propeller speeds and elevons "
                   "(default: the MAVion's, docs/sitl.md)")
    a.add_argument("--settings", metavar="FILE.toml", help="[wind], [turbulence], [parameters], [sitl] tables")
    a.add_argument("--wind", type=float, metavar="M/S", help="steady wind speed (over --settings)")
    a.add_argument("--wind-from", type=float, metavar="DEG", help="direction the wind blows from, deg from north")
    a.add_argument("--params", metavar="FILE", help="FMU parameter file (.toml or .json): the vehicle")
    a.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override an FMU parameter")
    a.add_argument("--fmu", metavar="PATH", help="the TailSitter FMU (FMI 2.0; default: the project's)")
    a.add_argument("-I", "--instance", type=int, default=0, metavar="N",
                   help="SITL instance: ports 5760 + 10 N (MAVLink), 9002 + 10 N (JSON); default 0")
    a.add_argument("--speedup", type=float, default=None, metavar="X",
                   help="ArduPilot's --speedup (default 100: as fast as it goes; 1 with --live)")
    a.add_argument("--home", metavar="LAT,LON,ALT,HDG", help="home location (default 43.565,1.475,150,0)")
    a.add_argument("--time-limit", type=float, default=900.0, metavar="S",
                   help="longest mission, simulated seconds (default 900)")
    a.add_argument("--record-rate", type=float, default=100.0, metavar="HZ", help="CSV rows per second (default 100)")
    a.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                   help="wall seconds for ArduPilot to connect and send its first packet (default 60)")
    a.add_argument("--packet-timeout", type=float, default=10.0, metavar="S",
                   help="wall seconds without a servo packet before the run stops (default 10)")
    a.add_argument("--export", metavar="DIR", help="write the shipped mavion.parm, mavion-mixer.toml and "
                   "circuit.waypoints into DIR (for your own sim_vehicle.py) and exit")
    live = a.add_argument_group("live view")
    live.add_argument("--live", action="store_true", help="show the flight in the web viewer while it flies; "
                      "after the flight the viewer keeps serving it until Ctrl-C, then the exit status is the "
                      "flight's (leave --live out in scripts)")
    live.add_argument("--port", type=int, default=8080, help="viewer port (default 8080)")
    live.add_argument("--host", default="127.0.0.1", help="viewer interface (default 127.0.0.1)")
    return p


def _export(directory: str) -> int:
    from ..sitl.flight import data_file

    d = Path(directory)
    if not d.is_dir():
        raise UserError(f"--export {directory!r}: no such directory")
    from ..files import atomic_write

    for name in SHIPPED_FILES:
        src = data_file(name)
        atomic_write(d / name, lambda tmp, src=src: shutil.copyfile(src, tmp))
        print(f"wrote {d / name}")
    return 0


def _home(text: str | None):  # type: ignore[no-untyped-def]
    from ..sitl.ardupilot import Home

    if text is None:
        return Home()
    parts = text.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = []
    if len(vals) != 4 or not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180 and -500 <= vals[2] <= 9000
                              and 0 <= vals[3] <= 360):
        raise UserError(f"--home {text!r} must be LAT,LON,ALT,HDG (deg, deg, m, deg)")
    return Home(*vals)


def _live(args: argparse.Namespace, params: dict[str, float], out: Path):  # type: ignore[no-untyped-def]
    from .simulate import _start_live

    args.envelope = None
    args.live_rate = "compute"
    return _start_live(args, params, out)


def run(args: argparse.Namespace) -> int:
    if args.export:
        return _export(args.export)
    import math

    import numpy as np

    from ..flight.settings import ScenarioError
    from ..fmu import loop_library
    from ..sitl import environment as env_mod
    from ..sitl.ardupilot import ArduPilotError
    from ..sitl.flight import Config, SitlError, run as run_sitl, start_values
    from ..sitl.mission import MissionError
    from ..sitl.mixer import MixerError
    from ..sitl.session import RECORD_COLUMNS

    if args.attach and args.mission:
        raise UserError("--attach serves an ArduPilot you started and fly yourself; --mission flies one it starts")
    for name, v in (("--time-limit", args.time_limit), ("--record-rate", args.record_rate),
                    ("--startup-timeout", args.startup_timeout), ("--packet-timeout", args.packet_timeout)):
        if not (math.isfinite(v) and v > 0):
            raise UserError(f"{name} {v:g} must be a number > 0")
    if args.record_rate > 1200:
        raise UserError(f"--record-rate {args.record_rate:g} Hz: at most the physics rate, 1200 Hz")
    speedup = args.speedup if args.speedup is not None else (1.0 if args.live else 100.0)
    if not (math.isfinite(speedup) and 0 < speedup <= 10000):
        raise UserError(f"--speedup {speedup:g} must be within 0 to 10000")
    try:
        env = env_mod.with_wind(env_mod.load_environment(args.settings), args.wind, args.wind_from)
        params: dict[str, float] = {}
        if args.params:
            params.update(load_parameter_file(args.params))
        params.update(parse_assignments(args.set))
    except (ScenarioError, ParameterError) as e:
        raise UserError(str(e)) from None
    mission = args.mission
    if mission is not None and not mission.strip():
        raise UserError("--mission '': name a waypoint file, or 'circuit' for the shipped one")
    if mission == "circuit":
        from ..sitl.flight import data_file

        mission = data_file("circuit.waypoints")
    fmu = Path(args.fmu) if args.fmu else cli_default_fmu()
    if not fmu.is_file():
        raise UserError(f"FMU {str(fmu)!r} does not exist")
    lib = loop_library()
    if lib is None:
        raise UserError("the compiled bridge (tsloop) is not available for this platform")
    out = Path(args.out)
    from ..sitl.flight import check_outputs

    try:
        check_outputs(out, [args.settings, args.params])
    except SitlError as e:
        raise UserError(str(e)) from None
    cfg = Config(fmu=fmu, loop_library=lib, ardupilot=Path(args.ardupilot) if args.ardupilot else None,
                 attach=args.attach, defaults=tuple(Path(d) for d in args.defaults),
                 mixer=Path(args.mixer) if args.mixer else None, mission=Path(mission) if mission else None,
                 out=out, environment=env, params=params, instance=args.instance, speedup=speedup,
                 home=_home(args.home), record_rate=args.record_rate, time_limit=args.time_limit,
                 startup_timeout=args.startup_timeout, packet_timeout=args.packet_timeout)
    live = None
    try:
        start = start_values(cfg)
        if args.live:
            live = _live(args, start, out)
            print(f"live view: {live.url}{live.port_note}", flush=True)

            def feed(rows: np.ndarray) -> None:
                arr = np.empty(rows.shape[0], dtype=[(c, float) for c in RECORD_COLUMNS])
                for j, c in enumerate(RECORD_COLUMNS):
                    arr[c] = rows[:, j]
                live.on_rows(arr)

            cfg.on_rows = feed
        result = run_sitl(cfg)
    except (SitlError, ArduPilotError, MixerError, MissionError, ParameterError, ScenarioError) as e:
        raise UserError(str(e)) from None
    finally:
        if live is not None:
            live.finish()
    if result.summary is not None and math.isfinite(result.summary.takeoff_time):
        for line in result.summary.lines():
            print(line)
    if len(result.rows):
        print(f"wrote {out}" + (f" and ArduPilot's log {result.log}" if result.log else
                                (" (ArduPilot's log is in the logs/ folder of the ArduPlane you started)"
                                 if args.attach else "")))
    if result.interrupted:   # Ctrl-C: what was flown is kept (above); no serving on (cli/ending.py)
        if live is not None:
            live.close()
        sys.stdout.flush()   # what it wrote, then that it was interrupted, in that order in one pipe too
        print("interrupted", file=sys.stderr)
        return SIGINT_STATUS
    if result.error:
        print(f"error: {result.error}", file=sys.stderr)
    if live is not None:
        import time

        try:   # the flight is written: from here Ctrl-C is how it ends, with the flight's own status
            print(f"live view: still serving the flight at {live.url} (Ctrl-C stops)", flush=True)
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
        finally:
            live.close()
    if result.error:
        return 1
    if result.summary is not None and not result.summary.landed_upright:
        print("error: the vehicle did not land upright on its tail", file=sys.stderr)
        return 1
    return 0
