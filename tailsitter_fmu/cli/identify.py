"""``tailsitter-fmu identify windtunnel DATA.csv | flight LOG [LOG ...] --out vehicle.toml``: the phi
parameters of your tail sitter, with their uncertainty, from a static wind-tunnel campaign or from
flight data (docs/identification.md).

Writes the parameter file (the format ``--params`` reads), a text report (estimates, standard errors,
95 % intervals, correlations, residuals per component, what was kept and why) and a PNG of the
measured against the fitted values with the residuals.  A design that cannot determine a parameter
is refused, naming it and what it needs.  Bad input prints ``error: ...``, exits 2 and writes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import UserError
from ..files import check_writable
from ..parameters import load_parameter_file, parse_assignments, with_overrides


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="vehicle.toml", help="the identified parameter file (TOML)")
    p.add_argument("--params", metavar="FILE", help="given values (.toml or .json) over the defaults: the geometry, "
                   "the starting values, the values of the parameters the data cannot determine")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a given value (repeatable)")
    p.add_argument("--fix", action="append", default=[], metavar="NAME",
                   help="keep this parameter at its given value instead of estimating it (repeatable)")
    p.add_argument("--report", metavar="TXT", help="the text report (default: OUT with .report.txt)")
    p.add_argument("--plot", metavar="PNG", help="the figure (default: OUT with .fit.png)")
    p.add_argument("--pd-margin", type=float, default=None, metavar="X",
                   help="smallest Schur pivot of Phi the estimate keeps (default 1e-4)")


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("identify", help="identify the phi parameters from wind-tunnel or flight data",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="source_kind", required=True, metavar="{windtunnel,flight}")
    wt = sub.add_parser("windtunnel", help="Cd0, Cy0, Cla, ac_offset, xi_f, xi_m, kf, km from a static campaign CSV",
                        description="The wind-tunnel parameters from a static campaign (CSV format: "
                        "docs/identification.md). " + __doc__.split("\n\n")[1])
    wt.add_argument("data", metavar="DATA.csv", help="the campaign: one row per measurement")
    _common(wt)
    wt.add_argument("--noise", choices=("mixed", "constant", "proportional"), default=None,
                    help="the noise model of each channel's weights: sigma^2 = a^2 + (b load)^2 fitted with the "
                    "parameters (mixed, the default), b = 0 (constant) or a = 0 (proportional)")
    fl = sub.add_parser("flight", help="also the damping phi_mw_* and the inertias, from flight logs",
                        description="An equation-error fit of the specific force and the angular acceleration. "
                        "LOG: a result CSV of this project (or any CSV with its column names), an ArduPilot "
                        ".bin or a PX4 .ulg log.")
    fl.add_argument("logs", nargs="+", metavar="LOG", help="flight logs (several are fitted together)")
    _common(fl)
    fl.add_argument("--free", action="append", default=[], metavar="NAME",
                    help="also estimate Jxz or phi (repeatable)")
    fl.add_argument("--from", dest="t0", type=float, metavar="S", help="use the samples from this time on")
    fl.add_argument("--to", dest="t1", type=float, metavar="S", help="use the samples up to this time")
    fl.add_argument("--filter-window", type=float, default=None, metavar="S",
                    help="Savitzky-Golay window of the filter (default 0.05 s, at least 5 samples)")
    fl.add_argument("--rate", type=float, default=None, metavar="HZ",
                    help="resample every LOG onto this rate (default: a log at the median rate of its IMU samples, "
                    "a CSV at its own samples unless they are uneven)")
    fl.add_argument("--imu-scale-sd", metavar="ACCEL,GYRO", default=None,
                    help="standard uncertainties of the IMU's scale factors, fractions, in the intervals (default "
                    "0.002,0.003 for a .bin or .ulg: a calibrated MEMS IMU; 0,0 for a CSV)")
    fl.add_argument("--velocity-sd", type=float, default=None, metavar="M/S",
                    help="the logged velocity's error (an EKF's), m/s rms per axis, correlated over 1.2 s, in the "
                    "intervals (default 0.05 for a .bin or .ulg, 0 for a CSV)")
    fl.add_argument("--sideslip-scale-sd", type=float, default=None, metavar="FRACTION",
                    help="the logged lateral air velocity's shortfall (an EKF that fuses a zero sideslip in forward "
                    "flight), one standard uncertainty, in the intervals (default 0.015 for a .bin or .ulg, 0 for a CSV)")
    fl.add_argument("--mixer", metavar="FILE", help="how a log's servo outputs become omega1 omega2 delta1 delta2: "
                    "for a .bin the SITL bridge's mixer TOML (docs/sitl.md), for a .ulg the PX4 actuator map "
                    "(docs/logs.md); default the MAVion's")
    return p


def _imu_scale(args: argparse.Namespace) -> tuple[float, float]:
    from ..identify.flight import LOG_IMU_SCALE_SD

    if args.imu_scale_sd is None:
        logs = any(Path(p).suffix.lower() in (".bin", ".ulg") for p in args.logs)
        return LOG_IMU_SCALE_SD if logs else (0.0, 0.0)
    try:
        a, g = (float(x) for x in args.imu_scale_sd.split(","))
    except ValueError:
        raise UserError(f"--imu-scale-sd {args.imu_scale_sd!r} must be ACCEL,GYRO (two fractions, e.g. 0.002,0.003)")
    if not (0.0 <= a < 0.5 and 0.0 <= g < 0.5):
        raise UserError(f"--imu-scale-sd {args.imu_scale_sd!r}: each must be a fraction in [0, 0.5)")
    return a, g


def _velocity_errors(args: argparse.Namespace) -> tuple[float, float]:
    from ..identify.flight import LOG_SIDESLIP_SCALE_SD, LOG_VELOCITY_SD

    logs = any(Path(p).suffix.lower() in (".bin", ".ulg") for p in args.logs)
    sd = (LOG_VELOCITY_SD if logs else 0.0) if args.velocity_sd is None else args.velocity_sd
    ss = (LOG_SIDESLIP_SCALE_SD if logs else 0.0) if args.sideslip_scale_sd is None else args.sideslip_scale_sd
    if not 0.0 <= sd <= 10.0:
        raise UserError(f"--velocity-sd {sd:g}: must be m/s in [0, 10]")
    if not 0.0 <= ss < 0.5:
        raise UserError(f"--sideslip-scale-sd {ss:g}: must be a fraction in [0, 0.5)")
    return sd, ss


def _outputs(args: argparse.Namespace) -> tuple[Path, Path, Path]:
    out = Path(args.out)
    stem = out.with_suffix("") if out.suffix else out
    report = Path(args.report) if args.report else Path(f"{stem}.report.txt")
    plot = Path(args.plot) if args.plot else Path(f"{stem}.fit.png")
    paths = [check_writable(p) for p in (out, report, plot)]
    if len({p.resolve() for p in paths}) < 3:
        raise UserError(f"--out, --report and --plot must be three different files (got {', '.join(map(str, paths))})")
    return paths[0], paths[1], paths[2]


def _given(args: argparse.Namespace) -> tuple[dict[str, float], dict[str, float], str]:
    extra: dict[str, float] = {}
    if args.params:
        extra.update(load_parameter_file(args.params))
    extra.update(parse_assignments(args.set))
    src = " and ".join(x for x in (args.params and f"{args.params}", args.set and "--set " + " ".join(args.set)) if x)
    return with_overrides(None, extra), extra, src or "the defaults (the MAVion)"


def run(args: argparse.Namespace) -> int:
    from ..identify.catalog import IdentificationError
    from ..identify.constraints import DEFAULT_MARGIN
    from ..identify.output import check_vehicle, parameter_text, write_parameters

    params, extra, src = _given(args)
    margin = DEFAULT_MARGIN if args.pd_margin is None else args.pd_margin
    out, report_path, plot_path = _outputs(args)
    try:
        notes: list[str] = []
        if args.source_kind == "windtunnel":
            from ..identify import campaign, windtunnel as mod

            res = mod.identify(campaign.read(args.data), params, fix=args.fix, margin=margin,
                               noise=(args.noise,) if args.noise else None)
            header = [f"identified by: tailsitter-fmu identify windtunnel {args.data}", f"given values: {src}"]
        else:
            from ..identify import flight as mod
            from ..identify.flight_data import DEFAULT_WINDOW, read_flight

            window = DEFAULT_WINDOW if args.filter_window is None else args.filter_window
            vsd, ssd = _velocity_errors(args)
            flights = [read_flight(p, mixer=args.mixer, rate=args.rate) for p in args.logs]
            notes = [n for f in flights for n in f.notes if n not in notes]
            if params["actuator_dynamics"] == 0 and any(Path(p).suffix.lower() in (".bin", ".ulg") for p in args.logs):
                notes.append("the logged actuator commands were taken to act at once (actuator_dynamics = 0, the "
                             "paper's model); a real vehicle's propellers and servos lag, and so do ArduPilot SITL's "
                             "flying this model: add --set actuator_dynamics=1 with their tau_omega, tau_delta "
                             "(docs/identification.md)")
            res = mod.identify(flights, params, fix=args.fix, free=args.free, window=window, t0=args.t0,
                               t1=args.t1, margin=margin, sources=list(args.logs), imu_scale_sd=_imu_scale(args),
                               velocity_sd=vsd, sideslip_scale_sd=ssd)
            header = [f"identified by: tailsitter-fmu identify flight {' '.join(args.logs)}", f"given values: {src}"]
        check_vehicle(res.params)
        text = mod.report(res, src)
        mod.figure(res, plot_path)
    except IdentificationError as e:
        raise UserError(str(e)) from None
    with_report = header + [f"report: {report_path}", "estimated: " + ", ".join(res.fit.names)]
    from ..files import atomic_open

    with atomic_open(report_path, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    write_parameters(out, parameter_text(res.fit, res.params, extra, with_report))
    lines = text.splitlines()
    end = next((i for i, line in enumerate(lines) if line.startswith("Correlation of the estimates")), len(lines))
    print("\n".join(lines[:end]).rstrip())
    if res.fit.held:
        notes.append(", ".join(res.fit.held) + " held at their bounds by the constraints, not estimated (the report "
                     "says which and where the data alone put them): add data, or --fix them")
    for n in notes:
        print(f"note: {n}")
    print(f"wrote {out}, {report_path}, {plot_path}")
    return 0
