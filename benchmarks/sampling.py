"""Success against denoiser calls: every trained method of a sweep, its lower level sampled
with k ∈ {full, 32, 16, 8, 4, 2, 1} calls (full: the ancestral chain; k: the structured
DDIM sampler of ``hdiff.diffusion.structured``, deterministic, η = 0).

For each (method, k): open-loop success, velocity MAE and AR on the task's evaluation
tasks, and the planning time per plan at batch 1 (median of ``--latency-repeats``) and at
batch ``--n-tasks``, both as a ratio to Diffuser's full chain measured in the same run
(planning only: upper level, GP conditioning and the lower chain; not the scoring).
Times include the upper level (KeyCond, hgpmp, gp_mean: 32 calls of its small MLP);
``--truncate I0`` adds hgpmp's truncated chain, started at N(ξ, (1 − ᾱ_{I0}) K);
gp_mean makes no lower-level call and is one row.  Writes ``sampling.md``, ``sampling.csv``
and ``sampling.png`` to ``--out`` and logs them with every number to an MLflow run
(experiment ``hdiff-bench``).

Run: ``hdiff-bench sampling --sweep table1 --task maze2d_umaze --seed 0 --scale cpu
--out results/cpu/sampling``.
"""

from __future__ import annotations

import argparse
import csv
import os
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from analysis.curves import COLORS
from analysis.paper import method_label, order_methods
from analysis.runs import load_runs
from hdiff.pipeline.evaluate import plan_tasks
from hdiff.pipeline.evaluate_run import load_with_upper
from hdiff.tracking import client, get_or_create_experiment, log_file, log_metrics

CALLS = ("full", "32", "16", "8", "4", "2", "1")


def measure(planner, conditions, one, k: int | None, repeats: int, seed: int,
            start: int | None = None) -> dict:
    def run(cond):
        return plan_tasks(planner, cond, seed=seed, sample_steps=k, start_step=start)

    result = run(conditions)
    scores = planner.task.score(result["plans"], closed_loop=False)
    lat = [run(one)["seconds_per_plan"] for _ in range(repeats + 1)][1:]   # first: warm-up
    return {"success_rate": scores["success_rate"], "velocity_mae": scores.get("velocity_mae"),
            "roughness": scores["roughness"], "batch1_s": float(np.median(lat)),
            "batchn_s": float(result["seconds_per_plan"])}


def add(rows: list[dict], method: str, calls: int, sampler: str, m: dict, n: int) -> None:
    rows.append({"method": method, "calls": calls, "sampler": sampler, **m})
    print(f"{method:<18} calls {calls:>4} ({sampler:<16}) success {m['success_rate']:.2f}  "
          f"AR {m['roughness']:.4f}  batch1 {m['batch1_s'] * 1e3:7.1f} ms  batch{n} "
          f"{m['batchn_s'] * 1e3:6.1f} ms/plan", flush=True)


def plot(rows: list[dict], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for method in order_methods(list({r["method"] for r in rows})):
        for sampler in sorted({r["sampler"] for r in rows if r["method"] == method}):
            with_full = (sampler, "ancestral") if sampler == "ddim" else (sampler,)
            pts = sorted((r["calls"], r["success_rate"]) for r in rows
                         if r["method"] == method and r["sampler"] in with_full)
            if sampler == "none":
                ax.axhline(pts[0][1], color="gray", ls="--", label=method_label(method))
            elif sampler != "ancestral":
                label = method_label(method) + ("" if sampler == "ddim" else f" ({sampler})")
                ax.plot(*zip(*pts, strict=True), marker="o", label=label,
                        color=COLORS.get(method), ls="-" if sampler == "ddim" else ":")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("lower-level denoiser calls per plan")
    ax.set_ylabel("open-loop success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sweep", default="table1")
    p.add_argument("--experiment", default=None,
                   help="read the runs of this MLflow experiment instead of --sweep")
    p.add_argument("--task", default="maze2d_umaze")
    p.add_argument("--seed", default="0")
    p.add_argument("--scale", default="cpu")
    p.add_argument("--tracking-uri", default=None)
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--calls", nargs="+", default=list(CALLS))
    p.add_argument("--truncate", type=int, default=None, metavar="I0",
                   help="also hgpmp's truncated chain from step I0 at every k <= I0")
    p.add_argument("--n-tasks", type=int, default=100)
    p.add_argument("--latency-repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=Path("results/cpu/sampling"))
    args = p.parse_args(argv)
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    sweep = None if args.experiment else args.sweep
    runs = load_runs(args.tracking_uri, sweep=sweep, experiment=args.experiment,
                     scale=args.scale, tasks=[args.task], seeds=[args.seed])
    jobs = {}          # per method the newest finished training run (not standalone evals)
    for job in sorted((j for j in runs.jobs if j.finished and j.train_run is not None
                       and runs.in_grid(j)), key=lambda j: j.start_time):
        jobs[job.method] = job
    if "diffuser" not in jobs:
        raise SystemExit(f"hdiff-bench sampling: {runs.source} has no finished diffuser "
                         f"run of {args.task} seed {args.seed} at scale {args.scale}: the "
                         "reference of the time ratios; train it first.")
    cfg = OmegaConf.create({"runs_dir": args.runs_dir, "tracking_uri": runs.tracking_uri,
                            "upper_run": None, "expect_task": args.task})
    rows: list[dict] = []
    conditions = one = None
    for method in order_methods(list(jobs)):
        planner = load_with_upper(jobs[method].run_id, cfg)
        if conditions is None:
            conditions = planner.task.eval_conditions(args.n_tasks)
            one = {k: v[:1] for k, v in conditions.items()}
        n_steps = planner.diffusion.n_steps if planner.trainable else 0
        ks = ["0"] if not planner.trainable else args.calls
        for k in ks:
            steps = None if k == "full" else int(k)
            if steps is not None and steps > n_steps and planner.trainable:
                continue
            m = measure(planner, conditions, one, steps, args.latency_repeats, int(args.seed))
            sampler = {"full": "ancestral", "0": "none"}.get(k, "ddim")
            add(rows, method, n_steps if k == "full" else int(k), sampler, m, args.n_tasks)
            if method == "hgpmp" and args.truncate and steps and steps <= args.truncate:
                m = measure(planner, conditions, one, steps, args.latency_repeats,
                            int(args.seed), start=args.truncate)
                add(rows, method, steps, f"ddim from i0={args.truncate}", m, args.n_tasks)
    ref = next(r for r in rows if r["method"] == "diffuser" and r["sampler"] == "ancestral")
    for r in rows:
        r["speedup_batch1"] = ref["batch1_s"] / r["batch1_s"]
        r["speedup_batchn"] = ref["batchn_s"] / r["batchn_s"]
    write(rows, args, ref, runs.tracking_uri)


def write(rows: list[dict], args, ref: dict, uri: str) -> None:
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    keys = ["method", "calls", "sampler", "success_rate", "velocity_mae", "roughness",
            "batch1_s", "batchn_s", "speedup_batch1", "speedup_batchn"]
    with (out / "sampling.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows({k: r[k] for k in keys} for r in rows)
    title = f"{args.task}, seed {args.seed}, {args.scale}: success against denoiser calls"
    lines = [f"### {title}", "",
             f"Runs of `{args.experiment or args.sweep}`, {args.n_tasks} evaluation tasks, "
             "open loop. Speed-up = "
             f"Diffuser's full chain ({ref['calls']} calls: {ref['batch1_s'] * 1e3:.0f} ms per "
             f"plan at batch 1, {ref['batchn_s'] * 1e3:.1f} ms at batch {args.n_tasks}) / "
             "this row's time, same run; times include the upper level.", "",
             "| Method | Calls | Sampler | Success | Velocity MAE | AR | ms/plan, batch 1 | "
             f"speed-up | ms/plan, batch {args.n_tasks} | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        vel = "—" if r["velocity_mae"] is None else f"{r['velocity_mae']:.3f}"
        lines.append(f"| {method_label(r['method'])} | {r['calls']} | {r['sampler']} | "
                     f"{r['success_rate']:.2f} | {vel} | {r['roughness']:.4f} | "
                     f"{r['batch1_s'] * 1e3:.1f} | {r['speedup_batch1']:.1f}× | "
                     f"{r['batchn_s'] * 1e3:.2f} | {r['speedup_batchn']:.1f}× |")
    (out / "sampling.md").write_text("\n".join(lines) + "\n")
    fig = plot(rows, out / "sampling.png", title)
    mlc = client(uri)
    exp = get_or_create_experiment("hdiff-bench", uri)
    run = mlc.create_run(exp, run_name=f"sampling/{args.task}/s{args.seed}",
                         tags={"hdiff.role": "bench", "hdiff.task": args.task,
                               "hdiff.source": args.experiment or args.sweep,
                               "hdiff.scale": args.scale}).info.run_id
    metrics = {f"sampling/{r['method']}/k{r['calls']}/{k}": r[k] for r in rows
               for k in keys[3:] if r[k] is not None}
    log_metrics(mlc, run, metrics)
    for path in (out / "sampling.csv", out / "sampling.md", fig):
        log_file(mlc, run, path)
    mlc.set_terminated(run)
    print(f"wrote {out / 'sampling.md'}, {out / 'sampling.csv'}, {fig}; MLflow run {run}")


if __name__ == "__main__":
    main()
