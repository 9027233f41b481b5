"""``tailsitter-fmu sitl ardupilot`` and ``tailsitter-fmu sitl px4``: the autopilot's software-in-the-loop
simulation flying the TailSitter FMU (docs/sitl.md, docs/sitl-px4.md).

ArduPlane through ArduPilot's JSON physics interface; PX4 through its simulator_mavlink module (the bridge
is PX4's simulator: PX4 connects to TCP 4560 + N).  With ``--mission FILE`` (or ``--mission circuit``, the
shipped one) it starts the autopilot, uploads the mission, arms, flies it and prints a summary; the exit
status is 1 when the vehicle did not land upright on its tail.  Without it, it starts the autopilot and
serves it until it stops; with ``--attach`` it serves an autopilot started elsewhere.  The flight is
written as a result CSV (``tailsitter-viewer FILE``) and the autopilot's own log beside it (ArduPilot's
.bin, PX4's .ulg).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from . import UserError, cli_default_fmu
from .ending import SIGINT_STATUS
from ..parameters import ParameterError, load_parameter_file, parse_assignments

SHIPPED_FILES = {"ardupilot": ("mavion.parm", "mavion-mixer.toml", "circuit.waypoints"),
                 "px4": ("mavion-px4.params", "mavion-px4-mixer.toml", "circuit.plan")}
ATTACH = {"ardupilot": "sim_vehicle.py -v ArduPlane -f JSON:127.0.0.1 --add-param-file=mavion.parm",
          "px4": "PX4_SYS_AUTOSTART=10042 PX4_SIMULATOR=mavlink make px4_sitl none (with mavion-px4.params loaded)"}


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sitl", help="software in the loop: ArduPilot's or PX4's autopilot flying the FMU",
                              description=__doc__)
    sub = p.add_subparsers(dest="autopilot", required=True, metavar="AUTOPILOT")
    a = sub.add_parser("ardupilot", help="ArduPlane SITL through ArduPilot's JSON physics interface",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--mission", metavar="FILE", help="fly this mission unattended (a QGC WPL 110 waypoint file or a "
                   "QGroundControl .plan; 'circuit': the shipped take-off, transition, circuit and landing)")
    a.add_argument("--ardupilot", metavar="PATH", help="ArduPlane SITL binary, or an ArduPilot checkout with "
                   "build/sitl/bin/arduplane (default: $TAILSITTER_ARDUPLANE, arduplane on PATH, or the shared "
                   "build beside the checkout)")
    a.add_argument("--defaults", action="append", default=[], metavar="PARM",
                   help="ArduPilot parameter file (repeatable; default: the MAVion's mavion.parm)")
    a.add_argument("--speedup", type=float, default=None, metavar="X",
                   help="ArduPilot's --speedup (default 100: as fast as it goes; 1 with --live)")
    a.add_argument("-I", "--instance", type=int, default=0, metavar="N",
                   help="SITL instance: ports 5760 + 10 N (MAVLink), 9002 + 10 N (JSON); default 0")
    _common(a, "ardupilot", ".bin")
    x = sub.add_parser("px4", help="PX4 SITL through PX4's simulator_mavlink (the bridge is PX4's simulator)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    x.add_argument("--mission", metavar="FILE", help="fly this mission unattended (a QGroundControl .plan or a QGC "
                   "WPL 110 waypoint file; 'circuit': the shipped VTOL take-off, transition, circuit and VTOL landing)")
    x.add_argument("--speedup", type=float, default=None, metavar="X",
                   help="simulated seconds per wall second at most (PX4_SIM_SPEED_FACTOR's sense; default: as fast "
                   "as PX4 answers with --mission, 1 when serving or with --live)")
    x.add_argument("--px4", metavar="PATH", help="PX4 SITL build: a PX4 checkout's build/px4_sitl_default (or the "
                   "checkout), or its bin/px4 (default: $TAILSITTER_PX4, or the shared build beside the checkout)")
    x.add_argument("--defaults", action="append", default=[], metavar="PARAMS",
                   help="PX4 parameter file, NAME VALUE lines or QGroundControl's saved parameters (repeatable, a later "
                   "file's value wins; default: the MAVion's mavion-px4.params)")
    x.add_argument("-I", "--instance", type=int, default=0, metavar="N",
                   help="PX4 instance (px4 -i N): ports 4560 + N (simulator), 14540 + N (MAVLink); default 0")
    _common(x, "px4", ".ulg")
    return p


def _common(a: argparse.ArgumentParser, autopilot: str, log: str) -> None:
    who = "ArduPilot" if autopilot == "ardupilot" else "PX4"
    a.add_argument("--out", default="sitl.csv", metavar="FILE.csv",
                   help=f"the flight as a result CSV (default sitl.csv); {who}'s log beside it as FILE{log}")
    a.add_argument("--attach", action="store_true", help=f"do not start {who}: serve one started elsewhere")
    a.add_argument("--mixer", metavar="FILE.toml", help=f"{who}'s outputs to propeller speeds and elevons "
                   f"(default: the MAVion's, docs/{'sitl' if autopilot == 'ardupilot' else 'sitl-px4'}.md)")
    a.add_argument("--settings", metavar="FILE.toml", help="[wind], [turbulence], [parameters], [sitl]"
                   + (", [sensors]" if autopilot == "px4" else "") + " tables")
    a.add_argument("--wind", type=float, metavar="M/S", help="steady wind speed (over --settings)")
    a.add_argument("--wind-from", type=float, metavar="DEG", help="direction the wind blows from, deg from north")
    a.add_argument("--params", metavar="FILE", help="FMU parameter file (.toml or .json): the vehicle")
    a.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override an FMU parameter")
    a.add_argument("--fmu", metavar="PATH", help="the TailSitter FMU (FMI 2.0; default: the project's)")
    a.add_argument("--home", metavar="LAT,LON,ALT,HDG", help="home location (default 43.565,1.475,150,0)")
    a.add_argument("--time-limit", type=float, default=900.0, metavar="S",
                   help="longest mission, simulated seconds (default 900)")
    a.add_argument("--record-rate", type=float, default=100.0, metavar="HZ", help="CSV rows per second (default 100)")
    a.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                   help=f"wall seconds for {who} to connect and answer a first time (default 60)")
    a.add_argument("--packet-timeout", type=float, default=10.0, metavar="S",
                   help=f"wall seconds without an answer from {who} before the run stops (default 10)")
    a.add_argument("--cpu", default="auto", metavar="auto|off|N",
                   help=f"{who} and the bridge's thread on one core, so that no idle core must wake for each "
                   "frame: auto (default) a core no other flight holds, N that core, off where the scheduler puts "
                   f"them (docs/{'sitl' if autopilot == 'ardupilot' else 'sitl-px4'}.md, Speed)")
    a.add_argument("--spin", type=int, default=0, metavar="US",
                   help="the bridge reads without blocking for up to US microseconds before it sleeps for the next "
                   "packet (default 0: off; costs CPU, see docs/sitl.md, Speed)")
    a.add_argument("--export", metavar="DIR", help=f"write the shipped {', '.join(SHIPPED_FILES[autopilot])} into DIR "
                   f"(for a {who} you start yourself) and exit")
    live = a.add_argument_group("live view")
    live.add_argument("--live", action="store_true", help="show the flight in the web viewer while it flies; "
                      "after the flight the viewer keeps serving it until Ctrl-C, then the exit status is the "
                      "flight's (leave --live out in scripts)")
    live.add_argument("--port", type=int, default=8080, help="viewer port (default 8080)")
    live.add_argument("--host", default="127.0.0.1", help="viewer interface (default 127.0.0.1)")


def _cpu(text: str) -> int | str | None:
    """--cpu: "auto", "off" (None) or a core number."""
    t = text.strip().lower()
    if t in ("auto", "off"):
        return None if t == "off" else "auto"
    try:
        return int(t)
    except ValueError:
        raise UserError(f"--cpu {text!r}: give auto, off or a core number") from None


def _export(directory: str, autopilot: str) -> int:
    from ..files import atomic_write
    from ..sitl.flight import data_file

    d = Path(directory)
    if not d.is_dir():
        raise UserError(f"--export {directory!r}: no such directory")
    for name in SHIPPED_FILES[autopilot]:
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
    autopilot = args.autopilot
    if args.export:
        return _export(args.export, autopilot)
    import math

    import numpy as np

    from ..flight.settings import ScenarioError
    from ..fmu import loop_library
    from ..sitl import environment as env_mod
    from ..sitl.ardupilot import ArduPilotError
    from ..sitl.flight import Config, SitlError, check_outputs, data_file, run as run_sitl, start_values
    from ..sitl.mission import MissionError
    from ..sitl.mixer import MixerError
    from ..sitl.session import RECORD_COLUMNS

    who = "ArduPilot" if autopilot == "ardupilot" else "PX4"
    log_suffix = ".bin" if autopilot == "ardupilot" else ".ulg"
    if args.attach and args.mission:
        raise UserError(f"--attach serves a {who} you started and fly yourself; --mission flies one it starts")
    for name, v in (("--time-limit", args.time_limit), ("--record-rate", args.record_rate),
                    ("--startup-timeout", args.startup_timeout), ("--packet-timeout", args.packet_timeout)):
        if not (math.isfinite(v) and v > 0):
            raise UserError(f"{name} {v:g} must be a number > 0")
    rate = 1200.0 if autopilot == "ardupilot" else 250.0
    if args.record_rate > rate:
        raise UserError(f"--record-rate {args.record_rate:g} Hz: at most the physics rate, {rate:g} Hz")
    if args.speedup is not None and not (math.isfinite(args.speedup) and 0 < args.speedup <= 10000):
        raise UserError(f"--speedup {args.speedup:g} must be a number above 0, at most 10000")
    if args.speedup is not None:
        speedup = args.speedup
    elif autopilot == "ardupilot":
        speedup = 1.0 if args.live else 100.0
    else:   # (PX4 in lockstep: 0 is as fast as it answers; a user serving it, or watching, flies in real time)
        speedup = 1.0 if args.live or args.mission is None else 0.0
    try:
        env = env_mod.with_wind(env_mod.load_environment(args.settings), args.wind, args.wind_from)
        params: dict[str, float] = {}
        if args.params:
            params.update(load_parameter_file(args.params))
        params.update(parse_assignments(args.set))
    except (ScenarioError, ParameterError) as e:
        raise UserError(str(e)) from None
    if autopilot == "ardupilot" and env.has_sensors:
        raise UserError(f"{args.settings}: [sensors] is for sitl px4 (ArduPilot simulates its own sensors from the "
                        "state the bridge sends)")
    mission = args.mission
    if mission is not None and not mission.strip():
        raise UserError("--mission '': name a mission file, or 'circuit' for the shipped one")
    if mission == "circuit":
        mission = data_file("circuit.waypoints" if autopilot == "ardupilot" else "circuit.plan")
    fmu = Path(args.fmu) if args.fmu else cli_default_fmu()
    if not fmu.is_file():
        raise UserError(f"FMU {str(fmu)!r} does not exist")
    lib = loop_library()
    if lib is None:
        raise UserError("the compiled bridge (tsloop) is not available for this platform")
    out = Path(args.out)
    try:
        check_outputs(out, [args.settings, args.params], log_suffix, who)
    except SitlError as e:
        raise UserError(str(e)) from None
    cfg = Config(fmu=fmu, loop_library=lib, autopilot=autopilot,
                 ardupilot=Path(args.ardupilot) if getattr(args, "ardupilot", None) else None,
                 px4=Path(args.px4) if getattr(args, "px4", None) else None,
                 attach=args.attach, defaults=tuple(Path(d) for d in args.defaults),
                 mixer=Path(args.mixer) if args.mixer else None, mission=Path(mission) if mission else None,
                 out=out, environment=env, params=params, instance=args.instance, speedup=speedup,
                 home=_home(args.home), record_rate=args.record_rate, time_limit=args.time_limit,
                 startup_timeout=args.startup_timeout, packet_timeout=args.packet_timeout, spin_us=args.spin,
                 cpu=_cpu(args.cpu))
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
    if result.late_labels:
        print(f"warning: {who}'s telemetry stayed late after the bridge waited for it, {result.late_labels} times: the "
              "phase of those 0.1 s of rows may be late (a loaded machine)", file=sys.stderr)
    if len(result.rows):
        where = ("ArduPilot's log is in the logs/ folder of the ArduPlane you started" if autopilot == "ardupilot"
                 else "PX4's log is in the log/ folder of the PX4 you started")
        kept = f" and {who}'s log {result.log}" if result.log else (f" ({where})" if args.attach else "")
        print(f"wrote {out}{kept}")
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
