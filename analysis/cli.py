"""``hdiff-report``: the paper's tables and figures from the MLflow runs of a sweep.

    hdiff-report --sweep table1 --scale cpu --out results/cpu
    hdiff-report --experiment cpu-first-results --what table1 curves
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

from analysis.report import PARTS, build_report, log_to_parent
from analysis.runs import describe_runs, load_runs
from hdiff.cli.errors import reported
from hdiff.cli.noise import quiet_third_party


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hdiff-report",
        description="Turn the MLflow runs of a sweep (or an experiment) into Table I (success), "
                    "Table II (velocity MAE), the training-efficiency figure, the qualitative "
                    "figures and ablation tables, as Markdown, LaTeX, PNG and PDF. Jobs "
                    "without a finished evaluation are listed in missing.md.")
    p.add_argument("--sweep", help="sweep name: runs tagged hdiff.sweep=NAME (in every "
                   "experiment, or in --experiment if given)")
    p.add_argument("--experiment", help="MLflow experiment name: all its hdiff runs")
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow store (default: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db)")
    p.add_argument("--scale", default=None, help="only runs of this scale (smoke|cpu|paper)")
    p.add_argument("--out", default="report", help="output folder (default: report)")
    p.add_argument("--what", nargs="+", choices=PARTS, default=list(PARTS),
                   help="parts to make (default: all)")
    p.add_argument("--tasks", nargs="+", help="expected tasks (default: those in the runs)")
    p.add_argument("--methods", nargs="+", help="expected methods (default: those in the runs)")
    p.add_argument("--seeds", nargs="+", help="expected seeds (default: those in the runs)")
    p.add_argument("--plans-dir", default=None,
                   help="also copy every finished job's plans.npz to "
                        "PLANS_DIR/<task>/<method>/seed<k>.npz (e.g. results/cpu/plans)")
    p.add_argument("--log-to-parent", action="store_true",
                   help="also log the outputs as artifacts (report/) of the sweep's parent run")
    return p


def main(argv: Sequence[str] | None = None) -> None:
    args = parser().parse_args(argv)
    quiet_third_party()
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    with reported(args.tracking_uri):   # one ``error:`` line, exit 2 (Ctrl-C: 130)
        runs = load_runs(args.tracking_uri, sweep=args.sweep,
                         experiment=args.experiment, scale=args.scale,
                         tasks=args.tasks, methods=args.methods, seeds=args.seeds)
        report = build_report(runs, args.out, args.what, args.plans_dir)
        parent = log_to_parent(runs, report) if args.log_to_parent else None
    counts = describe_runs(runs)
    print(f"[hdiff-report] {runs.source}: {counts['finished']}/{counts['expected']} jobs "
          f"finished, {counts['missing']} missing (see {report.out_dir / 'missing.md'})")
    for path in report.files:
        print(f"[hdiff-report] wrote {path}")
    for note in report.notes:
        print(f"[hdiff-report] note: {note}")
    if parent:
        print(f"[hdiff-report] logged {len(report.files)} files to run {parent} (report/)")


if __name__ == "__main__":
    main()
