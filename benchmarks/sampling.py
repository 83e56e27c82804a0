"""Success against denoiser calls: every trained method of a sweep, its lower level sampled
with k ∈ {full, 32, 16, 8, 4, 2, 1} calls (full: the ancestral chain; k: the structured
DDIM sampler of ``hdiff.diffusion.structured``, deterministic, η = 0).

For each (method, k): open-loop success, velocity MAE and AR on the task's evaluation
tasks, and the planning time per plan at batch 1 (the fastest of ``--latency-repeats``,
timeit's convention: this machine's noise only ever adds time) and at batch ``--n-tasks``,
both as a ratio to Diffuser's full chain measured in the same run (planning only: upper
level, GP conditioning and the lower chain; not the scoring).  Diffuser's full chain is
timed again at the end and its faster batch-1 time is the reference; both are printed.
Times include the upper level (KeyCond, hgpmp, gp_mean), sampled with each of
``--upper-calls`` (full: its ancestral chain; k: DDIM with k calls of its small denoiser,
noise scale ``--upper-eta``); ``--truncate I0`` adds hgpmp's truncated chain, started at
N(ξ, (1 − ᾱ_{I0}) K); gp_mean makes no lower-level call and is one row per upper setting.
Where the task scores it, the rate of plans whose upper-level key state lies in a wall
shows what a few-step upper level costs; the upper level's own errors on held-out windows
(``hdiff.pipeline.upper_report``) at each setting, for η = 0 and 1, go to
``upper_heldout.md``.  Writes ``sampling.md``, ``sampling.csv``, ``sampling.png`` (success
against calls, and against time at batch 1) and ``upper_heldout.md`` to ``--out`` and logs
them with every number to an MLflow run (experiment ``hdiff-bench``).

With ``--select-n N1 N2 ...`` every method is also planned with ``planner.select_n`` =
N (:mod:`hdiff.pipeline.selection`; full chains): success, time and the denoiser calls
per plan of both levels (upper: key sets drawn × the upper chain's calls; lower: plans
drawn × the lower chain's calls) go to ``selection.md``, ``selection.csv`` and
``selection.png``.

Run: ``hdiff-bench sampling --sweep table1 --task maze2d_umaze --seed 0 --scale cpu
--truncate 16 --latency-repeats 5 --upper-calls full 8 4 2 --out results/cpu/sampling``.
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
from hdiff.pipeline.upper_report import assess_upper
from hdiff.tracking import client, get_or_create_experiment, log_file, log_metrics

CALLS = ("full", "32", "16", "8", "4", "2", "1")


def batch1_seconds(planner, one, repeats: int, seed: int, **sampler) -> float:
    """The fastest of ``repeats`` batch-1 plans, after one warm-up."""
    lat = [plan_tasks(planner, one, seed=seed, **sampler)["seconds_per_plan"]
           for _ in range(repeats + 1)]
    return float(np.min(lat[1:]))


def measure(planner, conditions, one, k: int | None, repeats: int, seed: int,
            start: int | None = None, upper: int | None = None, upper_eta: float = 1.0,
            select_n: int | None = None) -> dict:
    """Scores at batch ``len(conditions)`` (with plan − ξ rms and start error where the
    task reports them: what the network adds over its prior), both timings and the
    denoiser calls per plan of each level."""
    sampler = {"sample_steps": k, "start_step": start, "upper_steps": upper,
               "upper_eta": upper_eta, "select_n": select_n}
    result = plan_tasks(planner, conditions, seed=seed, **sampler)
    scores = planner.task.score(result["plans"], closed_loop=False)
    return {"success_rate": scores["success_rate"], "velocity_mae": scores.get("velocity_mae"),
            "roughness": scores["roughness"],
            "key_in_wall": scores.get("waypoint_collision_rate"),
            "prior_rms": scores.get("plan_prior_rms"),
            "start_error": scores.get("start_error"),
            "batch1_s": batch1_seconds(planner, one, repeats, seed, **sampler),
            "batchn_s": float(result["seconds_per_plan"]),
            **denoiser_calls(planner, result, k, upper)}


def denoiser_calls(planner, result: dict, k: int | None, upper: int | None) -> dict:
    """Denoiser calls per plan: upper level (key sets drawn × its chain; a rule: 0) and
    lower level (trajectories drawn × its chain; gp_mean: 0)."""
    up = getattr(planner, "upper", None)
    up_chain = 0 if up is None or up.diffusion is None else (upper or up.diffusion.n_steps)
    low_chain = (k or planner.diffusion.n_steps) if planner.trainable else 0
    return {"upper_denoiser_calls": result["upper_samples"] * up_chain,
            "lower_denoiser_calls": result["lower_samples"] * low_chain}


def add(rows: list[dict], method: str, calls: int, sampler: str, upper: str, m: dict,
        n: int) -> None:
    rows.append({"method": method, "calls": calls, "sampler": sampler, "upper_calls": upper,
                 **m})
    print(f"{method:<18} calls {calls:>4} ({sampler:<16}) upper {upper:>4}  "
          f"success {m['success_rate']:.2f}  "
          f"AR {m['roughness']:.4f}  batch1 {m['batch1_s'] * 1e3:7.1f} ms  batch{n} "
          f"{m['batchn_s'] * 1e3:6.1f} ms/plan", flush=True)


def plot(rows: list[dict], path: Path, title: str, ref: dict) -> Path:
    """Left: success against lower-level calls, upper level at its full chain.  Right:
    success against planning time at batch 1, every upper-level setting (marker)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.6))
    uppers = sorted({r["upper_calls"] for r in rows} - {"-"},
                    key=lambda u: -1e9 if u == "full" else -int(u))
    markers = dict(zip(uppers, "os^vDP*X", strict=False))
    for method in order_methods(list({r["method"] for r in rows})):
        mine = [r for r in rows if r["method"] == method]
        color = COLORS.get(method)
        for upper, sampler in sorted({(r["upper_calls"], r["sampler"]) for r in mine}):
            with_full = (sampler, "ancestral") if sampler == "ddim" else (sampler,)
            series = sorted((r for r in mine if r["upper_calls"] == upper
                             and r["sampler"] in with_full), key=lambda r: r["calls"])
            ls = "-" if sampler in ("ddim", "none") else ":"
            name = method_label(method) + ("" if ls == "-" else f" ({sampler})")
            if sampler != "ancestral" and upper in ("full", "-"):
                if sampler == "none":
                    ax.axhline(series[0]["success_rate"], color="gray", ls="--", lw=1,
                               label=name)
                else:
                    ax.plot([r["calls"] for r in series], [r["success_rate"] for r in series],
                            marker="o", color=color, ls=ls, label=name)
            if sampler == "ancestral" or (sampler == "none" and upper != uppers[0]):
                continue
            if sampler == "none":     # gp_mean: one point per upper setting
                series = sorted((r for r in mine), key=lambda r: r["batch1_s"])
            bx.plot([r["batch1_s"] * 1e3 for r in series], [r["success_rate"] for r in series],
                    color=color or "gray", ls=ls, lw=1, alpha=0.8,
                    label=name if upper in (uppers[0], "-") else None)
            for r in series:
                bx.plot(r["batch1_s"] * 1e3, r["success_rate"], ls="none",
                        marker=markers.get(r["upper_calls"], "o"), color=color or "gray",
                        mfc="none" if sampler.startswith("ddim from") else None)
    for upper, marker in markers.items():
        bx.plot([], [], ls="none", marker=marker, color="k", label=f"upper level: {upper}")
    bx.axvline(ref["batch1_s"] * 1e3 / 8, color="k", ls="--", lw=0.8,
               label="8× faster than Diffuser's full chain")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("lower-level denoiser calls per plan (upper level: full chain)")
    bx.set_xscale("log")
    bx.set_xlabel("planning time per plan at batch 1 (ms; line: fewer calls to the left)")
    for a in (ax, bx):
        a.set_ylabel("open-loop success rate")
        a.set_ylim(-0.02, 1.02)
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(title)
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
    p.add_argument("--upper-calls", nargs="+", default=["full"],
                   help="upper-level calls of the hierarchical methods: full or k (DDIM)")
    p.add_argument("--upper-eta", type=float, default=1.0,
                   help="DDIM noise scale of the few-step upper level")
    p.add_argument("--data-dir", type=Path, default=Path("data"),
                   help="datasets, for the upper level's held-out windows")
    p.add_argument("--upper-windows", type=int, default=1000,
                   help="held-out windows for the upper level's errors (0: skip)")
    p.add_argument("--truncate", type=int, default=None, metavar="I0",
                   help="also hgpmp's truncated chain from step I0 at every k <= I0")
    p.add_argument("--select-n", nargs="+", type=int, default=[],
                   help="also plan every method with planner.select_n=N (full chains)")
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
    selected: list[dict] = []
    heldout: list[dict] | None = None
    conditions = one = None
    for method in order_methods(list(jobs)):
        planner = load_with_upper(jobs[method].run_id, cfg)
        if method == "diffuser":
            reference = planner
        if conditions is None:
            conditions = planner.task.eval_conditions(args.n_tasks)
            one = {k: v[:1] for k, v in conditions.items()}
        n_steps = planner.diffusion.n_steps if planner.trainable else 0
        ks = ["0"] if not planner.trainable else args.calls
        learned_upper = planner.needs_upper and planner.upper.diffusion is not None
        uppers = args.upper_calls if learned_upper else ["-"]   # a key rule takes no calls
        for upper, k in ((u, k) for u in uppers for k in ks):
            steps = None if k == "full" else int(k)
            if steps is not None and steps > n_steps and planner.trainable:
                continue
            up = None if upper in ("full", "-") else int(upper)
            m = measure(planner, conditions, one, steps, args.latency_repeats, int(args.seed),
                        upper=up, upper_eta=args.upper_eta)
            sampler = {"full": "ancestral", "0": "none"}.get(k, "ddim")
            add(rows, method, n_steps if k == "full" else int(k), sampler, upper, m,
                args.n_tasks)
            if method == "hgpmp" and args.truncate and steps and steps <= args.truncate:
                m = measure(planner, conditions, one, steps, args.latency_repeats,
                            int(args.seed), start=args.truncate, upper=up,
                            upper_eta=args.upper_eta)
                add(rows, method, steps, f"ddim from i0={args.truncate}", upper, m,
                    args.n_tasks)
        for n in args.select_n:
            m = measure(planner, conditions, one, None, args.latency_repeats, int(args.seed),
                        select_n=n)
            selected.append({"method": method, "select_n": n, **m})
            print(f"{method:<18} best of {n:>3}: success {m['success_rate']:.2f}, "
                  f"{m['batch1_s'] * 1e3:.1f} ms at batch 1, denoiser calls per plan: upper "
                  f"{m['upper_denoiser_calls']}, lower {m['lower_denoiser_calls']}", flush=True)
        if learned_upper and heldout is None and args.upper_windows > 0:
            heldout = upper_heldout(planner.upper, args)
    ref = next(r for r in rows if r["method"] == "diffuser" and r["sampler"] == "ancestral")
    again = batch1_seconds(reference, one, args.latency_repeats, int(args.seed))
    print(f"Diffuser's full chain at batch 1: {ref['batch1_s'] * 1e3:.1f} ms first, "
          f"{again * 1e3:.1f} ms at the end of the run", flush=True)
    ref["batch1_first_s"], ref["batch1_last_s"] = ref["batch1_s"], again
    ref["batch1_s"] = min(ref["batch1_s"], again)
    for r in rows:
        r["speedup_batch1"] = ref["batch1_s"] / r["batch1_s"]
        r["speedup_batchn"] = ref["batchn_s"] / r["batchn_s"]
    write(rows, heldout or [], args, ref, runs.tracking_uri, selected)


def upper_heldout(upper, args) -> list[dict]:
    """The upper level's errors on held-out windows at each ``--upper-calls`` setting,
    the few-step ones with η = 0 and η = 1 (and ``--upper-eta``)."""
    out = []
    etas = sorted({0.0, 1.0, args.upper_eta})
    for calls in args.upper_calls:
        for eta in [1.0] if calls == "full" else etas:
            steps = None if calls == "full" else int(calls)
            metrics, _ = assess_upper(upper.eval(), args.data_dir, args.upper_windows,
                                      seed=int(args.seed), sample_steps=steps, eta=eta)
            summary = {k: v for k, v in metrics.items() if not k[-1].isdigit()}
            out.append({"upper_calls": calls, "eta": "—" if steps is None else eta, **summary})
            print(f"upper level, {calls} calls, eta {out[-1]['eta']}: " + ", ".join(
                f"{k} {v:.3g}" for k, v in summary.items()), flush=True)
    return out


def write_heldout(heldout: list[dict], args) -> Path:
    keys = [k for k in heldout[0] if k not in ("upper_calls", "eta")]
    lines = [f"### {args.task}, seed {args.seed}: the upper level on {args.upper_windows} "
             "held-out windows (4 samples each)", "",
             "Its ancestral chain ('full') against DDIM with k calls and noise scale η "
             "(`upper/*` of `hdiff.pipeline.upper_report`).", "",
             "| Upper calls | η | " + " | ".join(keys) + " |",
             "|---|---|" + "---|" * len(keys)]
    for r in heldout:
        lines.append(f"| {r['upper_calls']} | {r['eta']} | "
                     + " | ".join(f"{r[k]:.4g}" for k in keys) + " |")
    path = args.out / "upper_heldout.md"
    path.write_text("\n".join(lines) + "\n")
    return path


SELECTION_KEYS = ["method", "select_n", "success_rate", "velocity_mae", "roughness",
                  "key_in_wall", "upper_denoiser_calls", "lower_denoiser_calls", "batch1_s",
                  "batchn_s"]


def write_selection(selected: list[dict], args, ref: dict) -> list[Path]:
    """``selection.csv``, ``selection.md`` and ``selection.png`` (success against N, and
    against the denoiser calls per plan of both levels together)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = args.out
    with (out / "selection.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=SELECTION_KEYS)
        w.writeheader()
        w.writerows({k: r[k] for k in SELECTION_KEYS} for r in selected)
    lines = [f"### {args.task}, seed {args.seed}, {args.scale}: the best of N candidates "
             "(planner.select_n)", "",
             f"{args.n_tasks} evaluation tasks, open loop, full chains. Hierarchical methods "
             "with a GP prior select among N key sets by their ξ (no lower-level call); the "
             "others among N full plans. Calls are denoiser calls per plan; the speed-up is "
             f"against Diffuser's full chain at batch 1 ({ref['batch1_s'] * 1e3:.0f} ms), "
             "same run.", "",
             "| Method | N | Success | Key in wall | Upper calls | Lower calls | ms/plan, "
             "batch 1 | speed-up |", "|---|---|---|---|---|---|---|---|"]
    for r in selected:
        wall = "—" if r["key_in_wall"] is None else f"{r['key_in_wall']:.2f}"
        lines.append(f"| {method_label(r['method'])} | {r['select_n']} | "
                     f"{r['success_rate']:.2f} | {wall} | {r['upper_denoiser_calls']} | "
                     f"{r['lower_denoiser_calls']} | {r['batch1_s'] * 1e3:.1f} | "
                     f"{ref['batch1_s'] / r['batch1_s']:.1f}× |")
    (out / "selection.md").write_text("\n".join(lines) + "\n")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for method in order_methods(list({r["method"] for r in selected})):
        mine = sorted((r for r in selected if r["method"] == method), key=lambda r: r["select_n"])
        kw = {"marker": "o", "color": COLORS.get(method), "label": method_label(method)}
        ax.plot([r["select_n"] for r in mine], [r["success_rate"] for r in mine], **kw)
        bx.plot([max(1, r["upper_denoiser_calls"] + r["lower_denoiser_calls"]) for r in mine],
                [r["success_rate"] for r in mine], **kw)
    ax.set_xlabel("candidates per task N (planner.select_n)")
    bx.set_xlabel("denoiser calls per plan, both levels (gp_mean: upper level only)")
    for a in (ax, bx):
        a.set_xscale("log", base=2)
        a.set_ylabel(f"open-loop success ({args.n_tasks} tasks)")
        a.set_ylim(-0.02, 1.02)
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"{args.task}, seed {args.seed}: selection by the scorer's wall check")
    fig.tight_layout()
    fig.savefig(out / "selection.png", dpi=130)
    plt.close(fig)
    return [out / "selection.csv", out / "selection.md", out / "selection.png"]


def write(rows: list[dict], heldout: list[dict], args, ref: dict, uri: str,
          selected: list[dict]) -> None:
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    keys = ["method", "calls", "sampler", "upper_calls", "success_rate", "velocity_mae",
            "roughness", "key_in_wall", "prior_rms", "start_error", "batch1_s", "batchn_s",
            "speedup_batch1", "speedup_batchn", "upper_denoiser_calls",
            "lower_denoiser_calls"]
    with (out / "sampling.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows({k: r[k] for k in keys} for r in rows)
    title = (f"{args.task}, seed {args.seed}, {args.scale}: success against denoiser calls "
             f"(few-step upper level: η = {args.upper_eta:g})")
    lines = [f"### {title}", "",
             f"Runs of `{args.experiment or args.sweep}`, {args.n_tasks} evaluation tasks, "
             "open loop. Speed-up = "
             f"Diffuser's full chain ({ref['calls']} calls: {ref['batch1_s'] * 1e3:.0f} ms per "
             f"plan at batch 1, the faster of {ref['batch1_first_s'] * 1e3:.0f} ms timed "
             f"first and {ref['batch1_last_s'] * 1e3:.0f} ms timed last; "
             f"{ref['batchn_s'] * 1e3:.1f} ms at batch {args.n_tasks}) / "
             "this row's time, same run; times include the upper level, sampled with "
             "'Upper calls' calls (full: its ancestral chain; k: DDIM). 'Key in wall': "
             "plans whose upper-level waypoints touch a wall. 'Plan − ξ rms': the plans' rms "
             "distance from their GP mean (what the network adds over gp_mean); 'Start "
             "error': distance of the first state from the task's start.", "",
             "| Method | Calls | Sampler | Upper calls | Success | Velocity MAE | AR | "
             "Key in wall | Plan − ξ rms | Start error | ms/plan, batch 1 | speed-up | "
             f"ms/plan, batch {args.n_tasks} | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def cell(value, fmt: str) -> str:
        return "—" if value is None else format(value, fmt)

    for r in rows:
        lines.append(f"| {method_label(r['method'])} | {r['calls']} | {r['sampler']} | "
                     f"{r['upper_calls']} | {r['success_rate']:.2f} | "
                     f"{cell(r['velocity_mae'], '.3f')} | {r['roughness']:.4f} | "
                     f"{cell(r['key_in_wall'], '.2f')} | {cell(r['prior_rms'], '.3f')} | "
                     f"{cell(r['start_error'], '.2g')} | "
                     f"{r['batch1_s'] * 1e3:.1f} | {r['speedup_batch1']:.1f}× | "
                     f"{r['batchn_s'] * 1e3:.2f} | {r['speedup_batchn']:.1f}× |")
    (out / "sampling.md").write_text("\n".join(lines) + "\n")
    fig = plot(rows, out / "sampling.png", title, ref)
    mlc = client(uri)
    exp = get_or_create_experiment("hdiff-bench", uri)
    run = mlc.create_run(exp, run_name=f"sampling/{args.task}/s{args.seed}",
                         tags={"hdiff.role": "bench", "hdiff.task": args.task,
                               "hdiff.source": args.experiment or args.sweep,
                               "hdiff.scale": args.scale}).info.run_id
    def name(r):
        sampler = {"ancestral": "", "ddim": "", "none": ""}.get(
            r["sampler"], f"/i0_{args.truncate}")
        upper = "" if r["upper_calls"] in ("full", "-") else f"/upper{r['upper_calls']}"
        method = r["method"].replace("+", ".")   # MLflow names: no '+' (hgpmp+graph keys)
        return f"sampling/{method}/k{r['calls']}{sampler}{upper}"

    metrics = {f"{name(r)}/{k}": r[k] for r in rows for k in keys[4:] if r[k] is not None}
    log_metrics(mlc, run, metrics)
    files = [out / "sampling.csv", out / "sampling.md", fig]
    if heldout:
        files.append(write_heldout(heldout, args))
        def prefix(r):
            full = r["upper_calls"] == "full"
            return "upper_heldout/full" if full else \
                f"upper_heldout/k{r['upper_calls']}/eta{r['eta']:g}"

        log_metrics(mlc, run, {f"{prefix(r)}/{k}": v for r in heldout for k, v in r.items()
                               if k not in ("upper_calls", "eta")})
    if selected:
        files += write_selection(selected, args, ref)
        log_metrics(mlc, run, {f"selection/{r['method'].replace('+', '.')}/n{r['select_n']}/{k}":
                               r[k] for r in selected for k in SELECTION_KEYS[2:]
                               if r[k] is not None})
    for path in files:
        log_file(mlc, run, path)
    mlc.set_terminated(run)
    print(f"wrote {out / 'sampling.md'}, {out / 'sampling.csv'}, {fig}; MLflow run {run}")


if __name__ == "__main__":
    main()
