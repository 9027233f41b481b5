"""``python -m tailsitter_fmu sweep STUDY.toml --out DIR``: a parameter study / Monte Carlo on Dask.

The study file (docs/sweeps.md) is validated before anything runs.  By default the runs go to a
new local Dask cluster (``--workers`` processes, one thread each); ``--scheduler tcp://host:8786``
sends the same study to an existing cluster; ``--workers 0`` runs in this process.  Finished runs
are journaled in DIR/runs.jsonl as they complete: running the same command again (or with
``--resume``) after an interruption does only the runs that are missing.
"""

from __future__ import annotations

import argparse
import sys

from . import UserError


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="parameter sweep / Monte Carlo of a study file on Dask",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", help="study file (.toml)")
    p.add_argument("--out", required=True, metavar="DIR", help="results directory (created; resumed if it holds a journal)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="address of an existing Dask scheduler (tcp://host:8786)")
    p.add_argument("--connect-timeout", type=float, default=15.0, metavar="SECONDS",
                   help="how long to try to reach --scheduler (default 15)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="workers of the local cluster (default 2; a sitl study: one per core; 0 = run in this process)")
    p.add_argument("--fmu", metavar="PATH", help="the FMU (default dist/TailSitter.fmu, built if missing)")
    p.add_argument("--controller-fmu", metavar="PATH",
                   help="the controller FMU scenario runs fly through (default dist/TailSitterController.fmu; "
                        "[scenario] controller_fmu = false flies the Python controller)")
    p.add_argument("--resume", action="store_true", help="require a journal in DIR and continue it")
    p.add_argument("--retry-failed", action="store_true", help="also redo the runs the journal has as failed")
    p.add_argument("--keep-trajectories", action="store_true",
                   help="save each run's trajectory as DIR/runs/<id>.csv (fmu and scenario kinds; sitl: every "
                        "flight's CSV and the autopilot's log, not only the failures')")
    p.add_argument("--limit", type=int, metavar="N", help="run at most N of the pending runs")
    p.add_argument("--dry-run", action="store_true", help="validate and print the plan; run nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    from ..studies.study import StudyError, load_study
    from ..studies.sweep import SweepError, SweepInterrupted, run_study, summary_text

    if not args.connect_timeout > 0:
        raise UserError(f"--connect-timeout {args.connect_timeout} must be > 0")
    if args.scheduler and args.workers is not None:
        raise UserError("--workers applies to the local cluster; with --scheduler the cluster's workers are used")

    if args.workers is not None and args.workers < 0:
        raise UserError(f"--workers {args.workers} must be >= 0")
    if args.limit is not None and args.limit < 0:
        raise UserError(f"--limit {args.limit} must be >= 0")
    try:
        study = load_study(args.study)
    except StudyError as e:
        raise UserError(str(e)) from None
    if args.workers is None:   # a sitl study: one autopilot per core
        args.workers = study.kind_impl.default_workers or 2
    if args.dry_run:
        plan = study.plan()
        print(f"study {study.name} ({study.kind}): {len(plan)} runs; varied: {', '.join(study.varied) or 'nothing'}; "
              f"figures: {', '.join(study.figures)}")
        for r in plan[:10]:
            print(f"  {r.index:>5} {r.id} " + ", ".join(f"{k} = {v:.6g}" for k, v in r.values.items()))
        if len(plan) > 10:
            print(f"  ... {len(plan) - 10} more")
        return 0
    if args.keep_trajectories and not study.kind_impl.trajectories:
        raise UserError(f"--keep-trajectories: a {study.kind} study has no trajectories (fmu, scenario and sitl kinds "
                        "do)")
    where = args.scheduler or ("this process" if args.workers == 0 else f"a local cluster of {args.workers} workers")
    print(f"study {study.name} ({study.kind}): {study.n_runs} runs on {where}", file=sys.stderr)
    try:
        res = run_study(study, args.out, fmu=args.fmu, controller_fmu=args.controller_fmu, scheduler=args.scheduler, workers=args.workers,
                        resume=True if args.resume else None, retry_failed=args.retry_failed,
                        keep_trajectories=args.keep_trajectories, limit=args.limit,
                        progress=not args.no_progress, connect_timeout=args.connect_timeout,
                        log=lambda s: print(s, file=sys.stderr))
    except (StudyError, SweepError) as e:
        raise UserError(str(e)) from None
    except SweepInterrupted as e:
        print(f"{e}; run the same command again to resume", file=sys.stderr)
        return 130
    print(summary_text(res))
    return 0
