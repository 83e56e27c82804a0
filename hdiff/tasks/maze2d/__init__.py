"""Maze2D goal reaching on gymnasium-robotics' PointMaze (paper Sec. V-A(i)).

GP state (x, y, vx, vy) in world units and units/s, dt = 0.01; see ``docs/maze2d.md``
for the coordinate frame, the data and evaluation protocols and the official datasets.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from hdiff.tasks import register_task
from hdiff.tasks.base import Task
from hdiff.tasks.maze2d import storage
from hdiff.tasks.maze2d.cost import collision_cost
from hdiff.tasks.maze2d.datagen import Episode, GeneratorConfig, simulate, split_episodes
from hdiff.tasks.maze2d.graph_keys import graph_waypoints
from hdiff.tasks.maze2d.layouts import Maze
from hdiff.tasks.maze2d.metrics import (
    error_calibration,
    max_penetration,
    run_closed_loop,
    score,
    step_penetration,
    success,
    waypoint_report,
)
from hdiff.tasks.maze2d.physics import DT
from hdiff.tasks.maze2d.plotting import draw_maze, log_rerun, plot_plans
from hdiff.tasks.maze2d.windows import (
    KeySpec,
    WindowDataset,
    roughness,
    segments,
    split_segments,
    velocity_mae,
    window,
)
from hdiff.tasks.workers import n_workers

__all__ = ["Maze2DTask", "Maze", "score", "success", "run_closed_loop", "draw_maze", "plot_plans",
           "log_rerun", "collision_cost"]

_GEN_FIELDS = ("n_chunks", "p_gain", "d_gain", "action_noise", "waypoint_threshold",
               "waypoint_jitter", "goal_noise")
_EVAL_CACHE: dict[tuple, dict[str, np.ndarray]] = {}
#: the rules :meth:`Maze2DTask.rule_keys` knows
RULES = ("graph",)


def _versions() -> dict[str, str]:
    names = ("hdiff", "mujoco", "gymnasium", "gymnasium-robotics", "minari", "numpy", "pyarrow")
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


@register_task("maze2d")
class Maze2DTask(Task):
    """Point-mass goal reaching; key states = start, ``n_waypoints`` waypoints, goal."""

    dof = 2
    dt = DT
    key_dims = (0, 1, 2, 3)
    lower_positions_only = False

    def __init__(self, cfg: DictConfig):
        super().__init__(cfg)
        self.maze = Maze(str(cfg.maze))
        self.name = str(cfg.name)
        self.horizon = int(cfg.horizon)
        k = cfg.key_var
        self.spec = KeySpec(self.horizon, int(cfg.n_waypoints), float(k.start_var),
                            float(k.waypoint_pos_var), float(k.waypoint_vel_var),
                            float(k.goal_pos_var))
        self._episodes: dict[tuple[str, str], list[Episode]] = {}

    # ---- data ------------------------------------------------------------------------
    def generator_config(self, n_steps: int) -> GeneratorConfig:
        gen = self.cfg.datagen
        return GeneratorConfig(maze=self.maze.name, n_steps=int(n_steps),
                               **{f: type(getattr(GeneratorConfig, f))(gen[f])
                                  for f in _GEN_FIELDS})

    def datagen_command(self, data_dir: Path, seed: int, n_steps: int) -> str:
        return (f"hdiff-datagen task={self.name} seed={seed} n_steps={n_steps} "
                f"data_dir={shlex.quote(str(data_dir))}")

    def generate_dataset(self, data_dir: Path, seed: int, overrides: dict[str, Any]) -> Path:
        """Simulate the stream (issue 3 §2) and store it as a Minari dataset."""
        n_steps = int(overrides.get("n_steps") or self.cfg.datagen.n_steps)
        workers = n_workers(overrides.get("workers") or self.cfg.datagen.workers)
        gen = self.generator_config(n_steps)
        ds_id = storage.generated_id(self.maze.name, seed, n_steps)
        path = storage.dataset_dir(data_dir, ds_id)
        if path.exists():
            meta = self._verified_metadata(Path(data_dir), ds_id)
            if meta["generator"] != gen.as_dict():
                raise ValueError(
                    f"{path} was generated with {meta['generator']}, the config now asks for "
                    f"{gen.as_dict()}; delete {path} and rerun "
                    f"`{self.datagen_command(data_dir, seed, n_steps)}`")
            print(f"{ds_id} already exists at {path} and its checksum verifies; kept it")
            return path
        episodes = split_episodes(simulate(gen, seed, workers=workers))
        meta = {
            "task": self.name, "maze": self.maze.name, "seed": int(seed),
            "n_steps": n_steps, "generator": gen.as_dict(), "versions": _versions(),
            "checksum": storage.checksum(episodes), **self._statistics(episodes),
        }
        return storage.write(episodes, Path(data_dir), ds_id, meta)

    @staticmethod
    def _statistics(episodes: list[Episode]) -> dict[str, float]:
        lengths = np.array([len(e.actions) for e in episodes])
        return {"n_episodes": int(len(episodes)),
                "n_successful_episodes": int(sum(e.success for e in episodes)),
                "mean_episode_length": float(lengths.mean()),
                "dataset_roughness": roughness(episodes),
                "dataset_velocity_mae": velocity_mae(episodes)}

    def _generated_choice(self, data_dir: Path) -> tuple[int, int]:
        """(seed, n_steps) of the generated dataset to load: ``dataset.n_steps`` if set,
        else ``datagen.n_steps`` if present (or nothing is), else the only size present."""
        ds = self.cfg.dataset
        seed = int(ds.seed)
        if ds.get("n_steps") is not None:
            return seed, int(ds.n_steps)
        default = int(self.cfg.datagen.n_steps)
        sizes = storage.generated_sizes(data_dir, self.maze.name, seed)
        if not sizes or default in sizes:
            return seed, default
        if len(sizes) == 1:
            return seed, sizes[0]
        raise ValueError(f"{data_dir} holds {self.maze.name} datasets of seed {seed} with "
                         f"n_steps {sizes} but none of datagen.n_steps={default}; pick one with "
                         f"task.dataset.n_steps=<n>")

    def _dataset_id(self, data_dir: Path) -> str:
        ds = self.cfg.dataset
        if ds.source == "generated":
            return storage.generated_id(self.maze.name, *self._generated_choice(data_dir))
        if ds.source == "minari":
            return str(ds.minari_id)
        raise ValueError(f"task.dataset.source={ds.source!r}; use 'generated' or 'minari'")

    def _missing_message(self, data_dir: Path, ds_id: str) -> str:
        if self.cfg.dataset.source == "generated":
            fix = f"`{self.datagen_command(data_dir, *self._generated_choice(data_dir))}`"
        else:
            fix = (f"`MINARI_DATASETS_PATH={shlex.quote(str(Path(data_dir).resolve()))} "
                   f"minari download {ds_id}` (needs network and, for hdf5 data, h5py)")
        return f"dataset {ds_id} not found under {data_dir}; create it with {fix}"

    def _verified_metadata(self, data_dir: Path, ds_id: str) -> dict[str, Any]:
        """Our metadata after checking the maze and the checksum (caches the episodes);
        raises ValueError naming the command that rebuilds the dataset."""
        path = storage.dataset_dir(data_dir, ds_id)
        meta_file = path / "data" / "metadata.json"
        meta = (storage.read_metadata(data_dir, ds_id).get(storage.METADATA_KEY)
                if meta_file.exists() else None)
        if meta is None:   # written last, so missing after an interrupted hdiff-datagen
            raise ValueError(f"{path} lacks hdiff's '{storage.METADATA_KEY}' metadata: an "
                             f"interrupted hdiff-datagen run or not our dataset; delete it and "
                             f"rerun `hdiff-datagen task={self.name} ...`, or set "
                             "task.dataset.source=minari to read it as an official dataset")
        redo = (f"delete {storage.dataset_dir(data_dir, ds_id)} and rerun "
                f"`{self.datagen_command(data_dir, meta['seed'], meta['n_steps'])}`")
        if meta.get("maze") != self.maze.name:
            raise ValueError(f"{ds_id} holds maze {meta.get('maze')!r} but task {self.name} "
                             f"uses {self.maze.name!r}; pick the matching task config "
                             f"(task=maze2d_{meta.get('maze')}) or point task.dataset at a "
                             f"{self.maze.name} dataset")
        try:
            episodes = storage.read_episodes(data_dir, ds_id)
        except Exception as err:  # noqa: BLE001 - any read failure means a corrupt file
            raise ValueError(f"{ds_id} is corrupt ({type(err).__name__}: {err}); {redo}") from err
        if storage.checksum(episodes) != meta["checksum"]:
            raise ValueError(f"{ds_id} is corrupt: its content checksum does not match the "
                             f"one in its metadata; {redo}")
        self._episodes[(str(data_dir), ds_id)] = episodes
        return meta

    def _check_official_maze(self, data_dir: Path, ds_id: str) -> None:
        spec = storage.read_metadata(data_dir, ds_id).get("env_spec")
        maze_map = json.loads(spec).get("kwargs", {}).get("maze_map") if spec else None
        walls = None if maze_map is None else np.array([[str(c) == "1" for c in row]
                                                          for row in maze_map])
        if walls is not None and not np.array_equal(walls, self.maze.walls):
            raise ValueError(f"{ds_id} was recorded on another maze than {self.maze.name!r}; "
                             f"set task.dataset.minari_id to the {self.maze.name} dataset")

    def episodes(self, data_dir: Path) -> list[Episode]:
        """The verified episodes of the configured dataset (cached per data_dir)."""
        data_dir = Path(data_dir)
        ds_id = self._dataset_id(data_dir)
        key = (str(data_dir), ds_id)
        if key in self._episodes:
            return self._episodes[key]
        if not (storage.dataset_dir(data_dir, ds_id) / "data" / "metadata.json").exists():
            raise FileNotFoundError(self._missing_message(data_dir, ds_id))
        if storage.METADATA_KEY in storage.read_metadata(data_dir, ds_id):
            self._verified_metadata(data_dir, ds_id)
        else:
            self._check_official_maze(data_dir, ds_id)
            self._episodes[key] = storage.read_episodes(data_dir, ds_id)
        return self._episodes[key]

    def statistics(self, data_dir: Path) -> dict[str, float]:
        """n_episodes, n_successful_episodes, mean_episode_length, dataset_roughness (AR)
        and dataset_velocity_mae (the velocity MAE of the data itself, units/s)."""
        raw = storage.read_metadata(Path(data_dir), self._dataset_id(Path(data_dir)))
        if storage.METADATA_KEY in raw:
            self.episodes(data_dir)
            meta = raw[storage.METADATA_KEY]
            return {k: meta[k] for k in ("n_episodes", "n_successful_episodes",
                                         "mean_episode_length", "dataset_roughness",
                                         "dataset_velocity_mae")}
        return self._statistics(self.episodes(data_dir))

    def dataset_roughness(self, data_dir: Path) -> float:
        """AR of the dataset, the reference line of the roughness plot."""
        return float(self.statistics(data_dir)["dataset_roughness"])

    def dataset(self, data_dir: Path, split: str = "train") -> WindowDataset:
        segs = split_segments(segments(self.episodes(data_dir)), split,
                              float(self.cfg.dataset.val_fraction))
        stats = {**self.statistics(data_dir), "dataset_id": self._dataset_id(Path(data_dir))}
        return WindowDataset(segs, self.spec, stats)

    def contact_free(self, dataset: WindowDataset) -> WindowDataset:
        """The windows whose swept ball never penetrates a wall by more than
        ``eval.collision_tolerance``: the scorer's own rule (:func:`metrics.success`,
        checked every 0.005 units along each step), so the lower level learns only from
        windows that would pass it as plans (``method.train_windows = contact_free``)."""
        pen = dataset.window_maxima([step_penetration(self.maze, seg[:, :2])
                                     for seg in dataset.segments])
        return dataset.subset(pen <= float(self.cfg.eval.collision_tolerance))

    def with_upper_keys(self, batch: dict[str, torch.Tensor], upper: torch.Tensor
                        ) -> dict[str, torch.Tensor]:
        """The waypoints (positions and velocities) replaced by ``upper`` (B, n_wp, 4); the
        start, the goal and the key times stay."""
        out = dict(batch)
        out["key_values"] = batch["key_values"].clone()
        out["key_values"][:, 1:-1] = upper.to(batch["key_values"])
        return out

    def perturb_keys(self, batch: dict[str, torch.Tensor], generator: torch.Generator,
                     calibration: dict[str, Any] | None = None) -> dict[str, torch.Tensor]:
        """(C + dC, Y + dY) on the waypoints (Alg. 2); start and goal stay untouched.

        dC ~ U{-j..j} per waypoint, then clipped to [1, H-2] and made strictly increasing
        (t_k >= t_{k-1} + 1 forwards, t_k <= H-2-(n_wp-k) backwards); dY ~ N(0, σ²) per
        waypoint and dimension, σ the upper level's measured rms error
        (``calibration["perturb_std"]``, (n_wp, 4)) or, without one, the config's
        ``perturb.pos_std`` / ``perturb.vel_std``.
        """
        p = self.cfg.perturb
        values = batch["key_values"]
        out = self._jitter_key_times(batch, generator)
        noise = torch.randn((values.shape[0], values.shape[1] - 2, 4), generator=generator,
                            device=values.device, dtype=values.dtype)
        if calibration is not None:
            scale = torch.as_tensor(calibration["perturb_std"], dtype=values.dtype,
                                    device=values.device)
        else:
            scale = torch.tensor([p.pos_std] * 2 + [p.vel_std] * 2, dtype=values.dtype,
                                 device=values.device)
        out["key_values"] = values.clone()
        out["key_values"][:, 1:-1] += noise * scale
        return out

    def with_error_keys(self, batch: dict[str, torch.Tensor], generator: torch.Generator,
                        errors: np.ndarray) -> dict[str, torch.Tensor]:
        """``method.perturb = errors``: dC as in :meth:`perturb_keys`; dY one whole measured
        error set of the upper level (``errors`` (S, n_wp, 4), drawn uniformly per window),
        so the lower level trains on waypoints that are off as the upper level's are: most
        near, a few a wall away, jointly across the waypoints of a set."""
        values = batch["key_values"]
        sets = torch.as_tensor(np.asarray(errors), dtype=values.dtype, device=values.device)
        if sets.shape[1:] != values[:, 1:-1].shape[1:]:
            raise ValueError(f"the upper level's error sets have shape {tuple(sets.shape)}, "
                             f"expected (S, {values.shape[1] - 2}, {values.shape[2]})")
        pick = torch.randint(len(sets), (values.shape[0],), generator=generator)
        out = self._jitter_key_times(batch, generator)
        out["key_values"] = values.clone()
        out["key_values"][:, 1:-1] += sets[pick.to(values.device)]
        return out

    def _jitter_key_times(self, batch: dict[str, torch.Tensor], generator: torch.Generator
                          ) -> dict[str, torch.Tensor]:
        """The batch with Alg. 2's dC on the waypoint times (:meth:`perturb_keys`)."""
        times = batch["key_times"]
        b, n = times.shape
        m = n - 2
        jit = int(self.cfg.perturb.time_jitter)
        k = torch.arange(1, m + 1, device=times.device)
        t = times[:, 1:-1] + torch.randint(-jit, jit + 1, (b, m), generator=generator,
                                           device=times.device, dtype=times.dtype)
        t = t.clamp(1, self.horizon - 2)
        t = torch.cummax(t - k, dim=1).values + k
        t = torch.minimum(t, self.horizon - 2 - (m - k))
        out = dict(batch)
        out["key_times"] = torch.cat([times[:, :1], t, times[:, -1:]], dim=1)
        return out

    def upper_report(self, samples: np.ndarray, items: dict[str, np.ndarray]
                     ) -> tuple[dict[str, float], dict[str, Any]]:
        """:func:`metrics.waypoint_report` on held-out windows; the calibration replaces
        the waypoint rows of K_y by the samples' errors against the true waypoints, per
        waypoint index and dimension (:func:`metrics.error_calibration`: the mean square,
        and the median estimate under ``median``; start and goal keep the config's)."""
        ev = self.cfg.eval
        metrics, err = waypoint_report(self.maze, samples, items["upper_target"],
                                       items["upper_cond"], self.spec.times,
                                       float(ev.collision_tolerance))
        calibration = error_calibration(err, self.spec.key_var(),
                                        "errors of upper-level samples against the true "
                                        "waypoints of held-out windows")
        calibration.update(n_windows=int(samples.shape[0]),
                           samples_per_window=int(samples.shape[1]))
        return metrics, calibration

    def neighbour_features(self, upper_cond: np.ndarray) -> np.ndarray:
        """[start position, 0.1 · start velocity, goal] (world units): near tasks start
        near each other, at similar speed, and end near each other."""
        c = np.asarray(upper_cond, np.float64)
        return np.concatenate([c[:, :2], 0.1 * c[:, 2:4], c[:, 4:6]], axis=1)

    def nearest_calibration(self, samples: np.ndarray, items: dict[str, np.ndarray],
                            demos: np.ndarray) -> tuple[dict[str, float], dict[str, Any]]:
        """Each sampled waypoint set against the demonstrated set (the window's own or a
        neighbour's) whose positions are nearest to it: ``nearest_pos_error`` (mean |ŷ − y*|
        of positions) and ``nearest_truth_share`` (how often y* is the window's own); the
        calibration from those errors, as in :meth:`upper_report`.

        ``data_pos_error``: the data's own answer on the scale of ``pos_error``, the mean
        position error of the S (samples per window) nearest training windows' waypoints
        against the held-out window's, |y_j − y| for j = 1..S.  Each is a route the data
        takes for nearly the same task, so a sampler of the data's own routes is off by about
        this much; it is the reference for ``pos_error`` that the straight line is not."""
        samples = np.asarray(samples, np.float64)
        truth, demos = (np.asarray(a, np.float64) for a in (items["upper_target"], demos))
        cand = np.concatenate([truth[:, None], demos], axis=1)             # (B, 1 + k, n, 4)
        dist = ((samples[:, :, None, :, :2] - cand[:, None, :, :, :2]) ** 2).sum((-1, -2))
        best = dist.argmin(axis=-1)                                        # (B, S)
        nearest = np.take_along_axis(cand[:, None], best[:, :, None, None, None], 2)[:, :, 0]
        err = samples - nearest
        metrics = {"nearest_pos_error": float(np.linalg.norm(err[..., :2], axis=-1).mean()),
                   "nearest_truth_share": float((best == 0).mean()),
                   "data_pos_error": float(np.linalg.norm(
                       demos[:, :samples.shape[1], :, :2] - truth[:, None, :, :2],
                       axis=-1).mean())}
        return metrics, error_calibration(
            err, self.spec.key_var(),
            "errors of upper-level samples against the nearest demonstrated waypoint set of "
            f"the task (the window's own or one of its {demos.shape[1]} nearest training "
            "windows')")

    # ---- evaluation ------------------------------------------------------------------
    def eval_conditions(self, n: int | None = None, seed: int | None = None
                        ) -> dict[str, np.ndarray]:
        """``n`` tasks from a held-out stream (seed ``eval.seed``, never a training seed;
        one chunk of ``stream_factor * n * H`` steps): its consecutive non-overlapping
        H-step windows, kept when |start - goal| >= ``eval.min_distance``.  Each task is
        reachable within H at the data's speeds because the data reached it.  Besides the
        contract's arrays it returns ``starts`` (n, 4), ``goals`` (n, 2), ``key_times``,
        ``key_var`` and the held-out windows themselves as ``reference`` (n, H, 4)."""
        ev = self.cfg.eval
        n = int(n if n is not None else ev.n_tasks)
        seed = int(seed if seed is not None else ev.seed)
        h, min_dist = self.horizon, float(ev.min_distance)
        gen = dataclasses.replace(self.generator_config(int(ev.stream_factor) * n * h), n_chunks=1)
        key = (gen, seed, n, h, min_dist)
        if key not in _EVAL_CACHE:
            segs = segments(split_episodes(simulate(gen, seed, workers=1, progress=False)))
            wins = [window(s, a, h) for s in segs for a in range(0, len(s) - h + 1, h)]
            wins = [w for w in wins if np.linalg.norm(w[-1, :2] - w[0, :2]) >= min_dist][:n]
            if len(wins) < n:
                raise ValueError(f"only {len(wins)} of {n} held-out windows are {min_dist} apart; "
                                 "raise task.eval.stream_factor or lower task.eval.min_distance")
            ref = np.stack(wins)
            mask, values = self.spec.inpainting(ref[:, 0], ref[:, -1, :2])
            times = np.broadcast_to(self.spec.times, (n, len(self.spec.times)))
            _EVAL_CACHE[key] = {
                "upper_cond": np.concatenate([ref[:, 0], ref[:, -1, :2]], -1).astype(np.float32),
                "inpaint_mask": mask, "inpaint_values": values,
                "starts": ref[:, 0].astype(np.float32), "goals": ref[:, -1, :2].astype(np.float32),
                "key_times": times.copy(),
                "key_var": np.broadcast_to(self.spec.key_var(), (n, *times.shape[1:], 4)).copy(),
                "reference": ref.astype(np.float32),
            }
        return {k: v.copy() for k, v in _EVAL_CACHE[key].items()}

    def rule_keys(self, rule: str, upper_cond: np.ndarray) -> np.ndarray:
        """``graph``: waypoints along the shortest free-cell path at constant speed
        (:mod:`hdiff.tasks.maze2d.graph_keys`); ``upper_cond`` is [start (4), goal (2)]."""
        if rule not in RULES:
            super().rule_keys(rule, upper_cond)
        cond = np.asarray(upper_cond, dtype=np.float64)
        return graph_waypoints(self.maze, cond[:, :4], cond[:, 4:6], self.spec.times[1:-1],
                               self.horizon, DT)

    def keys_from_upper(self, upper: np.ndarray, conditions: dict[str, np.ndarray]
                        ) -> dict[str, np.ndarray]:
        """Start state, the (B, n_wp, 4) upper-level waypoints, goal position."""
        upper = np.asarray(upper, dtype=np.float32)
        b = len(upper)
        if upper.shape[1:] != (self.spec.n_waypoints, 4):
            raise ValueError(f"upper has shape {upper.shape}, expected (B, {self.spec.n_waypoints}"
                             ", 4) world-unit waypoints (x, y, vx, vy)")
        goal = np.zeros((b, 1, 4), dtype=np.float32)
        goal[:, 0, :2] = conditions["goals"][:b]
        values = np.concatenate([np.asarray(conditions["starts"][:b], np.float32)[:, None],
                                 upper, goal], axis=1)
        times = np.broadcast_to(self.spec.times, (b, len(self.spec.times))).copy()
        var = np.broadcast_to(self.spec.key_var(), values.shape).copy()
        return {"key_times": times, "key_values": values, "key_var": var}

    def make_plans(self, traj: np.ndarray, conditions: dict[str, np.ndarray],
                   extras: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``plans.npz`` dict; ``extras`` may carry ``upper`` (B, n_wp, 4),
        ``waypoint_cov`` (B, n_wp, 2[, 2]) for the pictures and ``prior_mean`` (B, H, 4),
        the GP posterior mean ξ the plan was drawn around (kept as ``prior_positions``)."""
        traj = np.asarray(traj, dtype=np.float32)
        b = len(traj)
        plans = {
            "positions": traj[..., :2], "velocities": traj[..., 2:4],
            "starts": np.asarray(conditions["starts"][:b], np.float32),
            "goals": np.asarray(conditions["goals"][:b], np.float32),
            "maze": np.array(self.maze.name), "dt": np.array(self.dt),
        }
        if extras.get("upper") is not None:
            plans["waypoints"] = np.asarray(extras["upper"], np.float32)
            plans["waypoint_times"] = self.spec.times[1:-1].copy()
        if extras.get("waypoint_cov") is not None:
            plans["waypoint_cov"] = np.asarray(extras["waypoint_cov"], np.float32)
        if extras.get("prior_mean") is not None:
            plans["prior_positions"] = np.asarray(extras["prior_mean"], np.float32)[..., :2]
        ev = self.cfg.eval
        plans["success"] = success(plans, float(ev.goal_tolerance), float(ev.collision_tolerance))
        return plans

    def score(self, plans: dict[str, np.ndarray], closed_loop: bool | None = None,
              data_dir: Path | None = None) -> dict[str, float]:
        """:func:`metrics.score` with the config's tolerances; ``closed_loop`` defaults to
        ``eval.closed_loop``; with ``data_dir`` the dataset AR is added."""
        ev = self.cfg.eval
        ar = self.dataset_roughness(data_dir) if data_dir is not None else None
        cl = bool(ev.closed_loop) if closed_loop is None else bool(closed_loop)
        return score(plans, float(ev.goal_tolerance), float(ev.collision_tolerance),
                     closed_loop=cl, dataset_roughness=ar)

    def cost(self, traj: torch.Tensor, conditions: dict[str, torch.Tensor]) -> torch.Tensor:
        return collision_cost(self.maze, traj)

    def selection_cost(self, traj: np.ndarray, conditions: dict[str, np.ndarray]) -> np.ndarray:
        """The scorer's own wall check: the deepest penetration of the swept ball along
        each densified path (:func:`metrics.max_penetration`); 0 for a collision-free plan."""
        return max_penetration(self.maze, np.asarray(traj)[..., :2])

    # ---- pictures --------------------------------------------------------------------
    def trajectory_points(self, traj: np.ndarray) -> np.ndarray:
        """The 2-D points (..., H, 2) of world-unit trajectories (..., H, 4) for drawing."""
        return np.asarray(traj)[..., :2]

    def plot_plans(self, plans: dict[str, np.ndarray], path: Path, max_plans: int = 8) -> Path:
        return plot_plans(plans, path, max_plans)

    def log_rerun(self, plans: dict[str, np.ndarray], recording: Any) -> None:
        log_rerun(plans, recording)
