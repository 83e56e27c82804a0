"""KUKA iiwa block stacking (paper Sec. V-A(ii)): pybullet demos, contact-flag key states.

Layouts (world units: rad, m):

* ``traj`` (H, 7): joint positions; the GP state is (7 positions, 7 velocities),
  ``key_dims`` = positions, diffused positions-only.
* keys n = 3: [initial state at t = 0, grasp config at the first 0→1 flag,
  release config at the first 1→0 flag]; times are timing-bin steps
  (:func:`keys.bin_steps`: 6, 19, 32, 44, 57, 70, 83, 96, 108, 121 for H = 128).
* ``upper_target`` (H,): contact flag of the grasped block.
* ``upper_cond`` (57,) = [q0 (7), block poses at t = 0 (4 × xyz+quat xyzw = 28),
  one-hot grasp block (4), one-hot release block (4), IK grasp config (7),
  IK release config (7)] (for n_blocks = 4; generally 7 + 7·nb + 2·nb + 14).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from hdiff.tasks import register_task
from hdiff.tasks.base import Task
from hdiff.tasks.kuka import plans as plan_lib
from hdiff.tasks.kuka import storage, viz
from hdiff.tasks.kuka.datagen import generate_to
from hdiff.tasks.kuka.demos import (
    DemoConfig,
    grasp_place_points,
    key_configs,
    sample_layout,
    sample_q0,
    script_motion,
    single_demo,
)
from hdiff.tasks.kuka.keys import (
    bin_steps,
    contact_times,
    perturb_timing_and_values,
    select_targets,
    snap_flags,
    step_bin,
    uniform_shifts,
)
from hdiff.tasks.kuka.kinematics import ee_position, ee_position_np
from hdiff.tasks.kuka.scene import Scene


def upper_cond_vector(q0: np.ndarray, blocks: np.ndarray, grasp: int, release: int,
                      q_grasp: np.ndarray, q_release: np.ndarray) -> np.ndarray:
    """The upper level's condition (see module docstring), float32."""
    nb = len(blocks)
    return np.concatenate([q0, blocks.reshape(-1), np.eye(nb)[grasp], np.eye(nb)[release],
                           q_grasp, q_release]).astype(np.float32)


def score(plans: dict[str, np.ndarray], executed: bool = False) -> dict[str, float]:
    """Metrics of a KUKA ``plans`` dict (see :mod:`plans`): the paper's geometric
    ``success_rate`` (with the plan's snapped ``flags``), ``grasp_rate``, ``place_rate``,
    ``success_rate_raw`` (the planner's raw thresholded flags, when the plans carry
    ``raw_flags``), ``key_fallback_rate``, ``roughness`` (AR, rad), ``dataset_roughness``
    when the plans carry it, ``start_error`` = mean ‖q_0 − q0‖ (rad, with ``q0``),
    ``plan_prior_rms`` = mean over plans of (mean_t ‖q_t − ξ_t‖²)^½ (rad, with
    ``prior_mean``: how far a network moved its plans from the GP mean; 0 for gp_mean),
    and with ``executed`` the pybullet replay's ``executed_success_rate`` and
    ``executed_grasp_rate``."""
    need = {"joints", "flags", "grasp_point", "place_point"}
    if not need <= set(plans):
        raise ValueError(f"plans lack {sorted(need - set(plans))}; build them with "
                         "KukaTask.make_plans")
    joints = np.asarray(plans["joints"])
    if joints.ndim != 3 or joints.shape[-1] != 7:
        raise ValueError(f"plans['joints'] has shape {joints.shape}; expected (B, H, 7) joint "
                         "positions in radians")
    tols = (float(plans.get("grasp_tol", plan_lib.GRASP_TOL)),
            float(plans.get("place_tol", plan_lib.PLACE_TOL)))
    g_pt, p_pt = np.asarray(plans["grasp_point"]), np.asarray(plans["place_point"])
    ev = plan_lib.evaluate(joints, np.asarray(plans["flags"]), g_pt, p_pt, *tols)
    out = {"success_rate": float(ev["success"].mean()),
           "grasp_rate": float(ev["grasp_ok"].mean()),
           "place_rate": float(ev["place_ok"].mean()),
           "roughness": plan_lib.roughness(joints)}
    if "raw_flags" in plans:
        raw = plan_lib.evaluate(joints, np.asarray(plans["raw_flags"]), g_pt, p_pt, *tols)
        out["success_rate_raw"] = float(raw["success"].mean())
    if "key_fallback" in plans:
        out["key_fallback_rate"] = float(np.mean(plans["key_fallback"]))
    for key in ("grasp_delay", "release_delay"):
        if key in plans:
            out[key] = float(np.mean(plans[key]))
    if "dataset_roughness" in plans:
        out["dataset_roughness"] = float(plans["dataset_roughness"])
    if "q0" in plans:
        out["start_error"] = float(np.linalg.norm(joints[:, 0] - plans["q0"], axis=-1).mean())
    if "prior_mean" in plans:
        sq = ((joints - np.asarray(plans["prior_mean"])) ** 2).sum(-1)
        out["plan_prior_rms"] = float(np.sqrt(sq.mean(-1)).mean())
    if executed:   # kept in the plans dict too, so plans.npz carries the per-plan result
        ex = plan_lib.execute_plans(plans)
        if isinstance(plans, dict):
            plans.update(ex)
        out["executed_success_rate"] = float(ex["executed_success"].mean())
        out["executed_grasp_rate"] = float(ex["executed_grasped"].mean())
    return out


class KukaDataset(torch.utils.data.Dataset):
    """One window per demo (horizon = demo length).  ``stats`` holds per-dim ``traj_min`` /
    ``traj_max`` (7,), ``upper_min`` / ``upper_max`` (scalars), ``cond_min`` / ``cond_max``
    (c,), ``roughness`` (dataset AR) and the generator ``meta``."""

    def __init__(self, arrays: dict[str, np.ndarray], idx: np.ndarray, key_var: np.ndarray,
                 meta: dict[str, Any]):
        n = len(idx)
        j = arrays["joints"][idx].astype(np.float32)
        g, r = arrays["grasp_block"][idx], arrays["release_block"][idx]
        tg, tr = arrays["grasp_t"][idx], arrays["release_t"][idx]
        rows = np.arange(n)
        self.traj = torch.from_numpy(j)
        self.key_times = torch.from_numpy(np.stack([np.zeros(n, np.int64), tg, tr], 1))
        self.key_values = torch.from_numpy(np.stack([j[:, 0], j[rows, tg], j[rows, tr]], 1))
        self.key_var = torch.as_tensor(key_var, dtype=torch.float32)
        self.upper_target = torch.from_numpy(
            arrays["flags"][idx][rows, :, g].astype(np.float32))
        blocks0 = arrays["block_poses"][idx][:, 0]
        self.upper_cond = torch.from_numpy(np.stack([
            upper_cond_vector(j[i, 0], blocks0[i], int(g[i]), int(r[i]), j[i, tg[i]],
                              j[i, tr[i]]) for i in range(n)]))
        mask = np.zeros(j.shape[1:], dtype=bool)
        mask[0] = True
        self.inpaint_mask = torch.from_numpy(mask)
        self.stats = {
            "traj_min": j.reshape(-1, 7).min(0), "traj_max": j.reshape(-1, 7).max(0),
            "upper_min": 0.0, "upper_max": 1.0,
            "cond_min": self.upper_cond.numpy().min(0),
            "cond_max": self.upper_cond.numpy().max(0),
            "roughness": plan_lib.roughness(j), "meta": meta}

    def __len__(self) -> int:
        return len(self.traj)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        values = torch.zeros_like(self.traj[i])
        values[0] = self.traj[i, 0]
        return {"traj": self.traj[i], "key_times": self.key_times[i],
                "key_values": self.key_values[i], "key_var": self.key_var,
                "upper_target": self.upper_target[i], "upper_cond": self.upper_cond[i],
                "inpaint_mask": self.inpaint_mask, "inpaint_values": values}


def _softmin(d: torch.Tensor, mask: torch.Tensor, tau: float) -> torch.Tensor:
    """−τ log mean_{t ∈ mask} exp(−d_t/τ) over dim 1 (mask non-empty per row)."""
    logits = torch.where(mask, -d / tau, torch.full_like(d, -torch.inf))
    count = mask.sum(dim=1).to(d.dtype)
    return -tau * (torch.logsumexp(logits, dim=1) - torch.log(count))


@register_task("kuka")
class KukaTask(Task):
    """Block stacking with the iiwa; configured by ``conf/task/kuka_stack.yaml``."""

    dof = 7
    key_dims = tuple(range(7))
    lower_positions_only = True
    single_level_extra = True  # Diffuser/EDMP also diffuse the contact flag
    single_level_cond = True   # ... and see the task vector upper_cond (docs/kuka.md)
    #: one datagen attempt (:mod:`datagen`), and how many demos a valid one gives
    demo_attempt = staticmethod(single_demo)
    demos_per_attempt = 1

    def __init__(self, cfg: DictConfig):
        super().__init__(cfg)
        self.name = str(cfg.name)
        self.horizon = int(cfg.horizon)
        self.dt = float(cfg.dt)
        self.n_blocks = int(cfg.n_blocks)
        self.n_bins = int(cfg.n_bins)
        if self.n_bins < 2 or self.horizon < 2 * self.n_bins:
            raise ValueError(f"n_bins={self.n_bins} with horizon={self.horizon}: need "
                             "2 <= n_bins <= horizon/2 (default 10 bins for H=128)")
        var = np.asarray(OmegaConf.to_container(cfg.key_states.key_var), dtype=np.float64)
        self.key_var = np.broadcast_to(var.reshape(3, -1), (3, 7)).astype(np.float32)
        gen = OmegaConf.to_container(cfg.datagen, resolve=True)
        known = {f.name for f in fields(DemoConfig)}
        extra = set(gen) - known - {"n_demos", "workers"}
        if extra:
            raise ValueError(f"unknown datagen settings {sorted(extra)}; valid: {sorted(known)}")
        self.demo_cfg = DemoConfig(
            horizon=self.horizon, n_blocks=self.n_blocks, n_bins=self.n_bins, dt=self.dt,
            **{k: tuple(v) if isinstance(v, list) else v for k, v in gen.items() if k in known})

    # ---- data ------------------------------------------------------------------------
    def _command(self, data_dir: Path) -> str:
        return f"hdiff-datagen task={self.name} data_dir={data_dir}"

    def generate_dataset(self, data_dir: Path, seed: int, overrides: dict[str, Any]) -> Path:
        """:func:`datagen.generate_to` with this task's :attr:`demo_attempt`, which gives
        :attr:`demos_per_attempt` demos (``n_demos`` must be a multiple of it)."""
        n = overrides.get("n_demos")
        n = int(self.cfg.datagen.n_demos if n is None else n)
        if n % self.demos_per_attempt:
            raise ValueError(f"n_demos={n}: an attempt of {self.name} gives "
                             f"{self.demos_per_attempt} demos, so ask for a multiple of "
                             f"{self.demos_per_attempt}")
        workers = overrides.get("workers")
        workers = self.cfg.datagen.get("workers") if workers is None else workers
        return generate_to(Path(data_dir) / self.name, self.name, self.demo_cfg, n, int(seed),
                           workers, progress=bool(overrides.get("progress", True)),
                           attempt=type(self).demo_attempt)

    def dataset(self, data_dir: Path, split: str = "train") -> KukaDataset:
        arrays, meta = storage.read(Path(data_dir) / self.name, self.name,
                                    self._command(Path(data_dir)))
        if arrays["joints"].shape[1] != self.horizon:
            raise ValueError(f"dataset horizon {arrays['joints'].shape[1]} != config horizon "
                             f"{self.horizon}; rebuild with: {self._command(Path(data_dir))}")
        n = len(arrays["joints"])
        n_val = int(np.ceil(n * float(self.cfg.val_fraction))) if n > 1 else 0
        splits = {"train": np.arange(n - n_val), "val": np.arange(n - n_val, n),
                  "all": np.arange(n)}
        if split not in splits:
            raise ValueError(f"unknown split {split!r}; use one of {sorted(splits)}")
        return KukaDataset(arrays, splits[split], self.key_var, meta)

    def dataset_roughness(self, data_dir: Path) -> float:
        """AR of the training demos (the paper's dashed reference line)."""
        return float(self.dataset(data_dir, "train").stats["roughness"])

    def perturb_keys(self, batch: dict[str, torch.Tensor], generator: torch.Generator,
                     calibration: dict[str, Any] | None = None) -> dict[str, torch.Tensor]:
        """Alg. 2's (dC, dY).  With a calibration: dY with its σ
        (``calibration["value_std"]``) and, only when ``perturb.timing: calibrated``, dC
        drawn from the upper level's measured bin errors (``calibration["shift_probs"]``);
        by default (``perturb.timing: none``) no timing shift, because every method's flags
        follow its key times, so a shifted key never meets a flag elsewhere, while a demo
        that is not at Y at the shifted time teaches the network to miss Y (docs/kuka.md).
        Without a calibration: the config's ``perturb`` (shift_prob, max_shift, value_std)."""
        p = self.cfg.perturb
        if calibration is not None:
            timing = str(p.get("timing", "none"))
            if timing not in ("none", "calibrated"):
                raise ValueError(f"task.perturb.timing={timing!r}; use none or calibrated")
            probs = (calibration["shift_probs"] if timing == "calibrated"
                     else uniform_shifts(0.0, 1))
            std = calibration["value_std"]
        else:
            probs = uniform_shifts(float(p.shift_prob), int(p.max_shift))
            std = float(p.value_std)
        times, values = perturb_timing_and_values(
            batch["key_times"], batch["key_values"], generator, self.horizon, self.n_bins,
            probs, std)
        return {**batch, "key_times": times, "key_values": values}

    def snap(self, flags: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`keys.snap_flags` with this task's bins, default bins and threshold."""
        ks = self.cfg.key_states
        return snap_flags(flags, self.horizon, self.n_bins, tuple(ks.default_bins),
                          float(ks.flag_threshold))

    def upper_report(self, samples: np.ndarray, items: dict[str, np.ndarray]
                     ) -> tuple[dict[str, float], dict[str, Any]]:
        """The flag upper level on held-out demos, through the same snapping as at test
        time: mean |Δt| of grasp and release against the demo's (steps), the share of
        samples in the right bin, the fallback rate and the per-step flag error.

        Calibration: the upper level predicts timings only; Y (the IK configurations)
        is computed from the scene by the function the demos used, so its value error is
        zero and K_y of grasp and release is the floor ``key_states.min_var`` (dY's σ its
        square root).  The timing error becomes dC: ``shift_probs`` (2, 2m + 1), the
        measured distribution of bin errors s ∈ [−m, m] for grasp and release."""
        n, k = samples.shape[:2]
        flags = np.asarray(samples).reshape(n * k, self.horizon)
        tg, tr, fallback = self.snap(flags)
        true = np.repeat(np.asarray(items["key_times"])[:, 1:], k, axis=0)
        pred = np.stack([tg, tr], 1)
        err_bins = (step_bin(pred, self.horizon, self.n_bins)
                    - step_bin(true, self.horizon, self.n_bins))
        m = max(int(np.abs(err_bins).max()), 1)
        shift_probs = np.stack([np.bincount(err_bins[:, j] + m, minlength=2 * m + 1)
                                for j in range(2)]).astype(np.float64) / len(err_bins)
        target = np.repeat(np.asarray(items["upper_target"]).reshape(n, -1), k, axis=0)
        metrics = {"grasp_step_error": float(np.abs(pred[:, 0] - true[:, 0]).mean()),
                   "release_step_error": float(np.abs(pred[:, 1] - true[:, 1]).mean()),
                   "grasp_bin_accuracy": float((err_bins[:, 0] == 0).mean()),
                   "release_bin_accuracy": float((err_bins[:, 1] == 0).mean()),
                   "fallback_rate": float(fallback.mean()),
                   "flag_error": float(np.mean((flags > float(self.cfg.key_states.flag_threshold))
                                               != (target > 0.5)))}
        floor = float(self.cfg.key_states.min_var)
        key_var = self.key_var.astype(np.float64).copy()
        key_var[1:] = floor
        calibration = {"source": "bin errors of upper-level flag samples against held-out "
                                 "demos; K_y of the IK keys at the floor key_states.min_var",
                       "n_windows": int(n), "samples_per_window": int(k),
                       "key_var": key_var.tolist(), "shift_probs": shift_probs.tolist(),
                       "value_std": np.sqrt(key_var[1:]).tolist()}
        return metrics, calibration

    # ---- evaluation ------------------------------------------------------------------
    def eval_conditions(self, n: int | None = None, seed: int | None = None
                        ) -> dict[str, np.ndarray]:
        """``n`` (default ``eval.n_tasks``) seeded scenes: random layout and start, targets by
        :func:`keys.select_targets`, IK grasp/release configs, tool targets.  Scenes the
        demo script could not do within the horizon (IK or timing) are redrawn, so the
        tasks come from the same distribution as the demos.  ``script_times`` (n, 2) are
        the grasp and release steps of that script without slack (the fastest demo)."""
        n = int(self.cfg.eval.n_tasks if n is None else n)
        seed = int(self.cfg.eval.seed if seed is None else seed)
        rows: list[dict[str, np.ndarray]] = []
        with self.scene() as scene:
            for i in range(n):
                for k in range(1000):
                    row = self._eval_task(scene, np.random.default_rng([seed, i, k]))
                    if row is not None:
                        rows.append(row)
                        break
                else:
                    raise ValueError(f"no feasible evaluation scene for task {i} in 1000 "
                                     "draws; loosen the datagen settings in "
                                     "conf/task/kuka_stack.yaml")
        return self.stack_rows(rows)

    def stack_rows(self, rows: list[dict]) -> dict[str, np.ndarray]:
        """Condition rows (:meth:`task_row`'s) stacked, plus the inpainting of step 0 to
        each row's ``q0``."""
        out = {key: np.stack([r[key] for r in rows]) for key in rows[0]}
        mask = np.zeros((len(rows), self.horizon, 7), dtype=bool)
        mask[:, 0] = True
        values = np.zeros((len(rows), self.horizon, 7), dtype=np.float32)
        values[:, 0] = out["q0"]
        return {**out, "inpaint_mask": mask, "inpaint_values": values}

    @contextmanager
    def scene(self, scene: Scene | None = None) -> Iterator[Scene]:
        """``scene`` itself, or a new pybullet client of this task's physics, closed at the
        end of the block."""
        if scene is not None:
            yield scene
            return
        own = Scene(self.dt, self.demo_cfg.substeps, self.demo_cfg.settle_steps)
        try:
            yield own
        finally:
            own.close()

    def _eval_task(self, scene: Scene, rng: np.random.Generator) -> dict | None:
        cfg = self.demo_cfg
        blocks = sample_layout(rng, cfg)
        q0 = sample_q0(rng, scene, blocks, cfg)
        if q0 is None:
            return None
        scene.set_joints(q0)
        grasp, release = select_targets(blocks, scene.ee_pose()[0])
        row, script = self.task_row(scene, rng, blocks, q0, grasp, release)
        return None if script is None else row

    def task_row(self, scene: Scene, rng: np.random.Generator, blocks: np.ndarray,
                 q0: np.ndarray, grasp: int, release: int) -> tuple[dict, Any]:
        """The conditions of moving ``grasp`` onto ``release`` from (q0, blocks), and the
        fastest demo script for it (``script_times``), or None as the script where IK or
        timing rule it out (then ``script_times`` are the default bins' steps)."""
        cfg = self.demo_cfg
        scene.set_joints(q0)
        ee0 = scene.ee_pose()[0]
        q_g, q_r, err = key_configs(scene, blocks, grasp, release, cfg.grasp_gap)
        script = None
        if err <= cfg.ik_tol:
            fastest = replace(cfg, slack=(0, 0), short_segment=(cfg.short_segment[0],) * 2)
            script = script_motion(scene, rng, fastest, blocks, q0, grasp, release)[0]
        if script is None:
            times = bin_steps(self.horizon, self.n_bins)[list(self.cfg.key_states.default_bins)]
        else:
            tg, tr, _ = contact_times(script.flags[None])
            times = np.array([tg[0], tr[0]])
        g_pt, p_pt = grasp_place_points(blocks, grasp, release, cfg.grasp_gap)
        row = {"upper_cond": upper_cond_vector(q0, blocks, grasp, release, q_g, q_r),
               "q0": np.asarray(q0, np.float32), "blocks": np.asarray(blocks, np.float32),
               "grasp_block": np.int64(grasp), "release_block": np.int64(release),
               "grasp_q": q_g.astype(np.float32), "release_q": q_r.astype(np.float32),
               "grasp_point": g_pt.astype(np.float32), "place_point": p_pt.astype(np.float32),
               "ee0": ee0.astype(np.float32), "script_times": times.astype(np.int64)}
        return row, script

    def keys_from_upper(self, upper: np.ndarray, conditions: dict[str, np.ndarray]
                        ) -> dict[str, np.ndarray]:
        """Flags (B, H) [or (B, H, 1)] → grasp/release times by :meth:`snap` (the contact
        phase snapped to bin steps); Y = [q0, IK grasp, IK release].  Sequences without a
        contact phase take ``key_states.default_bins`` and are marked in ``key_fallback``."""
        upper = np.asarray(upper)
        if upper.ndim == 3 and upper.shape[-1] == 1:
            upper = upper[..., 0]
        b = len(conditions["q0"])
        if upper.shape != (b, self.horizon):
            raise ValueError(f"upper has shape {upper.shape}; expected flags ({b}, "
                             f"{self.horizon}) matching the {b} conditions")
        tg, tr, fallback = self.snap(upper)
        times = np.stack([np.zeros(b, np.int64), tg, tr], 1)
        values = np.stack([conditions["q0"], conditions["grasp_q"], conditions["release_q"]],
                          1).astype(np.float32)
        return {"key_times": times, "key_values": values,
                "key_var": np.broadcast_to(self.key_var, (b, 3, 7)).copy(),
                "key_fallback": fallback}

    def make_plans(self, traj: np.ndarray, conditions: dict[str, np.ndarray],
                   extras: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``plans.npz``: joints, flags, raw_flags, blocks, grasp/release block, tool
        targets and tolerances, ee path, timings, success.  Every planner predicts its
        flags (``extras['upper']``: the upper level's, or the single-level ones' extra
        channel; else ``extras['key_times']``).  ``raw_flags`` are those thresholded;
        ``flags`` are the same flags through :meth:`snap`, the path that gives
        hierarchical planners their key times, so every method is scored on snapped flags
        (``success_rate``) and on raw ones (``success_rate_raw``).  ``grasp_delay`` /
        ``release_delay``: snapped steps minus the conditions' ``script_times``."""
        traj = np.asarray(traj, dtype=np.float32)
        b = len(conditions["q0"])
        if traj.shape != (b, self.horizon, 7):
            raise ValueError(f"traj has shape {traj.shape}; expected ({b}, {self.horizon}, 7) "
                             "joint positions (rad) for the evaluation conditions")
        gtol, ptol = float(self.cfg.eval.grasp_tol), float(self.cfg.eval.place_tol)
        g_pt, p_pt = np.asarray(conditions["grasp_point"]), np.asarray(conditions["place_point"])
        extra: dict[str, np.ndarray] = {}
        if "upper" in extras:
            up = np.asarray(extras["upper"]).reshape(b, self.horizon)
            raw = (up > float(self.cfg.key_states.flag_threshold)).astype(np.float32)
            tg, tr, fallback = self.snap(up)
            extra = {"raw_flags": raw, "key_fallback": fallback}
            source = "upper"
        elif "key_times" in extras:
            kt = np.asarray(extras["key_times"])
            tg, tr = kt[:, 1], kt[:, 2]
            source = "key_times"
        else:
            raise ValueError("KUKA plans need contact flags: pass extras['upper'] (predicted "
                             "flags, (B, H)) or extras['key_times'] (B, 3).")
        flags = plan_lib.flags_from_times(tg, tr, self.horizon)
        if "script_times" in conditions:
            st = np.asarray(conditions["script_times"])
            extra.update(grasp_delay=tg - st[:, 0], release_delay=tr - st[:, 1])
        ev = plan_lib.evaluate(traj, flags, g_pt, p_pt, gtol, ptol)
        plans = {"joints": traj, "flags": flags,
                 "blocks": np.asarray(conditions["blocks"], np.float32),
                 "grasp_block": np.asarray(conditions["grasp_block"]),
                 "release_block": np.asarray(conditions["release_block"]),
                 "grasp_point": g_pt, "place_point": p_pt, "q0": np.asarray(conditions["q0"]),
                 "grasp_tol": np.float32(gtol), "place_tol": np.float32(ptol),
                 "grasp_gap": np.float32(self.demo_cfg.grasp_gap),
                 "dt": np.float32(self.dt), "substeps": np.int64(self.demo_cfg.substeps),
                 "settle_steps": np.int64(self.demo_cfg.settle_steps),
                 "flag_source": np.array(source), **ev, **extra}
        for key in ("key_times", "key_fallback", "upper", "prior_mean"):
            if key in extras:
                plans[key] = np.asarray(extras[key])
        return plans

    def score(self, plans: dict[str, np.ndarray], closed_loop: bool = False
              ) -> dict[str, float]:
        """``closed_loop``: also replay the plans in pybullet (executed success; the
        final evaluations of the cpu and paper scales)."""
        return score(plans, executed=closed_loop)

    def cost(self, traj: torch.Tensor, conditions: dict[str, torch.Tensor]) -> torch.Tensor:
        """EDMP cost (B,): d_g + d_p with d = ‖ee(q_t) − target‖ through the differentiable
        FK.  With ``key_times`` in ``conditions`` the distances are taken at the grasp and
        release steps; otherwise d_g = softmin_t ‖ee_t − g‖ and d_p = softmin over steps
        from the grasp argmin on of ‖ee_t − p‖, with softmin_τ(d) = −τ log mean_t exp(−d_t/τ)
        (≥ min_t d_t, → min as τ → 0)."""
        if traj.ndim != 3 or traj.shape[-1] != 7:
            raise ValueError(f"traj has shape {tuple(traj.shape)}; expected (B, H, 7) joints")
        opts = {"dtype": traj.dtype, "device": traj.device}
        g = torch.as_tensor(conditions["grasp_point"], **opts)
        p = torch.as_tensor(conditions["place_point"], **opts)
        ee = ee_position(traj)
        d_g = torch.linalg.norm(ee - g[:, None], dim=-1)
        d_p = torch.linalg.norm(ee - p[:, None], dim=-1)
        if "key_times" in conditions:
            kt = torch.as_tensor(conditions["key_times"], device=traj.device).long()
            rows = torch.arange(len(traj), device=traj.device)
            return d_g[rows, kt[:, 1]] + d_p[rows, kt[:, 2]]
        tau = float(self.cfg.cost.softmin_temp)
        t = torch.arange(traj.shape[1], device=traj.device)
        after = t[None] >= d_g.detach().argmin(dim=1, keepdim=True)
        return _softmin(d_g, torch.ones_like(after), tau) + _softmin(d_p, after, tau)

    # ---- pictures --------------------------------------------------------------------
    def trajectory_points(self, traj: np.ndarray) -> np.ndarray:
        """End-effector positions (..., H, 3) of joint trajectories (..., H, 7)."""
        traj = np.asarray(traj)
        flat = traj.reshape(-1, traj.shape[-2], traj.shape[-1])
        return ee_position_np(flat).reshape(traj.shape[:-1] + (3,))

    def plot_plans(self, plans: dict[str, np.ndarray], path: Path, max_plans: int = 8) -> Path:
        return viz.plot_plans(plans, path, max_plans)

    def log_rerun(self, plans: dict[str, np.ndarray], recording: Any) -> None:
        viz.log_rerun(plans, recording)


__all__ = ["KukaDataset", "KukaTask", "score", "upper_cond_vector"]
