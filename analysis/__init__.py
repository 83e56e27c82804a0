"""Analysis of hdiff runs: the paper's tables and figures from MLflow (``hdiff-report``)."""

from analysis.ablations import ablation_factors, ablation_table
from analysis.curves import collect_curves, mean_curve, plot_training_efficiency
from analysis.missing import missing_table
from analysis.qualitative import (
    denoising_figure,
    kuka_samples_figure,
    load_chain,
    load_plans,
    maze_samples_figure,
    read_chain,
    velocity_figure,
)
from analysis.report import PARTS, Report, build_report, log_to_parent
from analysis.runs import Job, RunSet, jobs_from_runs, load_runs, metric_history, search_runs
from analysis.stats import Estimate, success_estimate, t_interval, wilson_interval
from analysis.table_closed_loop import closed_loop_table
from analysis.table_executed import executed_table
from analysis.table_success import success_table
from analysis.table_velocity import per_plan_velocity_mae, velocity_table
from analysis.tables import Table

__all__ = [
    "PARTS",
    "Estimate",
    "Job",
    "Report",
    "RunSet",
    "Table",
    "ablation_factors",
    "ablation_table",
    "build_report",
    "closed_loop_table",
    "collect_curves",
    "executed_table",
    "denoising_figure",
    "jobs_from_runs",
    "kuka_samples_figure",
    "load_chain",
    "load_plans",
    "load_runs",
    "log_to_parent",
    "maze_samples_figure",
    "mean_curve",
    "metric_history",
    "missing_table",
    "per_plan_velocity_mae",
    "plot_training_efficiency",
    "read_chain",
    "search_runs",
    "success_estimate",
    "success_table",
    "t_interval",
    "velocity_figure",
    "velocity_table",
    "wilson_interval",
]
