"""The contract between a benchmark task and the planners.

A task owns its environment, data, key states, metrics, costs and pictures; the planners
never look inside it.  Every array that crosses this boundary is in **world units**
(the planners normalise), float32 unless said otherwise, and batched along dim 0.

Window items (what ``Task.dataset(...)[i]`` returns, one window of horizon H):

==================  ==========  ===========================================================
key                 shape       meaning
==================  ==========  ===========================================================
``traj``            (H, d)      what the lower level diffuses (Maze2D: x, y, vx, vy;
                                KUKA: 7 joint positions)
``key_times``       (n,) int64  C: step index of each key state (paper eqs. 8-9)
``key_values``      (n, m)      Y: key-state values on the GP state dims ``key_dims``
``key_var``         (n, m)      diagonal of K_y per element; ``inf`` = that element is
                                not observed (zero precision)
``upper_target``    task shape  what the upper-level DDPM generates (Maze2D: the
                                waypoints (n_wp, m); KUKA: the contact flags (H,))
``upper_cond``      (c,)        what the upper level conditions on
``inpaint_mask``    (H, d) bool entries of ``traj`` that Diffuser-style inpainting fixes
``inpaint_values``  (H, d)      their values
==================  ==========  ===========================================================

The GP state of a task is ``[positions (dof), velocities (dof)]`` (see :mod:`hdiff.gp`).
When the lower level diffuses positions only (``lower_positions_only``), ``traj`` holds
the first ``dof`` state dims and the planner uses the positions-only prior view.

When ``single_level_extra`` is set, planners without an upper level diffuse
``upper_target`` as extra channels of the trajectory and hand them to :meth:`make_plans`
as ``extras["upper"]`` (KUKA: the contact flags, as in Diffuser's KUKA state), so every
method is scored on plans of the same content.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig


class Task(ABC):
    """One benchmark.  Subclasses register with :func:`hdiff.tasks.register_task`."""

    #: number of degrees of freedom of the GP prior (Maze2D: 2, KUKA: 7)
    dof: int
    #: GP time step between consecutive trajectory steps
    dt: float
    #: horizon H of a window
    horizon: int
    #: GP state dims that key states observe (indices into [pos, vel])
    key_dims: tuple[int, ...]
    #: whether the lower level diffuses positions only (velocities marginalised)
    lower_positions_only: bool
    #: whether single-level planners also diffuse ``upper_target`` (see module docstring)
    single_level_extra: bool = False
    #: whether single-level planners' denoisers see the task vector ``upper_cond`` (the
    #: scene and targets that inpainting cannot impose; KUKA)
    single_level_cond: bool = False
    #: stages per episode: with more than one, :func:`hdiff.pipeline.evaluate.plan_tasks`
    #: plans stage by stage from the executed state (``eval_conditions`` then gives
    #: episodes and the task defines ``start_state``, ``stage_conditions``,
    #: ``execute_stage`` and ``merge_stages``; KUKA towers)
    n_stages: int = 1

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg

    # ---- data ------------------------------------------------------------------------
    @abstractmethod
    def generate_dataset(self, data_dir: Path, seed: int, overrides: dict[str, Any]) -> Path:
        """Build this task's dataset under ``data_dir`` (``hdiff-datagen``); return its path."""

    @abstractmethod
    def dataset(self, data_dir: Path, split: str = "train") -> torch.utils.data.Dataset:
        """Windows as dicts with the keys in the module docstring.

        A missing, corrupt or foreign dataset raises ``FileNotFoundError``/``ValueError``
        whose message names the ``hdiff-datagen`` command that builds the right one.
        """

    @abstractmethod
    def dataset_roughness(self, data_dir: Path) -> float:
        """Average roughness of the training data: the reference line of the AR curves."""

    def with_upper_keys(self, batch: dict[str, torch.Tensor], upper: torch.Tensor
                        ) -> dict[str, torch.Tensor]:
        """The batch with its key states replaced by upper-level samples ``upper`` (world
        units, the shape of ``upper_target``): ``method.perturb = upper``.  Default: none."""
        raise ValueError(f"method.perturb=upper is not available on task {self.name}; use "
                         "method.perturb=true (Alg. 2's dC, dY)")

    def contact_free(self, dataset: torch.utils.data.Dataset) -> torch.utils.data.Dataset:
        """The windows of ``dataset`` that the task's own collision check passes
        (``method.train_windows = contact_free``).  Default: none."""
        raise ValueError(f"method.train_windows=contact_free is not available on task "
                         f"{self.name} (it has no collision check of training windows); use "
                         "method.train_windows=all")

    def with_error_keys(self, batch: dict[str, torch.Tensor], generator: torch.Generator,
                        errors: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch with dY drawn from the upper level's measured error sets ``errors``
        (S, *key shape): ``method.perturb = errors``.  Default: none."""
        raise ValueError(f"method.perturb=errors is not available on task {self.name} (its "
                         "calibration keeps no error sets); use method.perturb=true")

    @abstractmethod
    def perturb_keys(self, batch: dict[str, torch.Tensor], generator: torch.Generator,
                     calibration: dict[str, Any] | None = None) -> dict[str, torch.Tensor]:
        """Apply the (dC, dY) perturbation of Alg. 2 to a collated batch: the configured
        one, or dY drawn from the upper level's measured errors (``calibration``)."""

    def upper_report(self, samples: np.ndarray, items: dict[str, np.ndarray]
                     ) -> tuple[dict[str, float], dict[str, Any] | None]:
        """Metrics of upper-level samples (B, S, *target shape) of held-out windows
        ``items`` (stacked window items), and the calibration of the lower level's K_y:
        ``{"key_var": (n, m) diagonal of K_y per key, ...}``, or None to keep the task
        config's (see :mod:`hdiff.pipeline.upper_report`).  Default: the target's rms
        error, no calibration."""
        err = samples - np.asarray(items["upper_target"])[:, None]
        return {"target_rmse": float(np.sqrt(np.mean(err ** 2)))}, None

    def neighbour_features(self, upper_cond: np.ndarray) -> np.ndarray | None:
        """Features (B, f) of task vectors in which nearly equal tasks are near (for the
        ``nearest`` calibration, :mod:`hdiff.pipeline.upper_report`), or None: the task
        has no such calibration.  Default: None."""
        return None

    def nearest_calibration(self, samples: np.ndarray, items: dict[str, np.ndarray],
                            demos: np.ndarray) -> tuple[dict[str, float], dict[str, Any]]:
        """Metrics and calibration of upper-level samples (B, S, *target) against the
        nearest of the windows' own and the demonstrated key sets ``demos`` (B, k,
        *target).  Only called when :meth:`neighbour_features` is not None."""
        raise TypeError(f"task {self.name} defines neighbour_features, so it must also "
                        "define nearest_calibration (or return None from neighbour_features)")

    def rule_keys(self, rule: str, upper_cond: np.ndarray) -> np.ndarray:
        """Upper-level targets (B, *target shape) from the rule ``rule`` instead of a
        network, for task vectors ``upper_cond`` (``upper_run=<rule>``).  Default: none."""
        raise ValueError(f"task {self.name} has no rule {rule!r} for its key states; use a "
                         "learned upper level (leave upper_run unset, or pass a run id)")

    # ---- evaluation ------------------------------------------------------------------
    @abstractmethod
    def eval_conditions(self, n: int, seed: int | None = None) -> dict[str, np.ndarray]:
        """The fixed, seeded evaluation tasks: at least ``upper_cond``, ``inpaint_mask`` and
        ``inpaint_values`` (batched), plus whatever :meth:`keys_from_upper`, :meth:`cost`
        and :meth:`make_plans` need."""

    @abstractmethod
    def keys_from_upper(self, upper: np.ndarray, conditions: dict[str, np.ndarray]
                        ) -> dict[str, np.ndarray]:
        """Turn upper-level samples (world units) into ``key_times``, ``key_values``,
        ``key_var`` for the lower level (test-time half of Alg. 3)."""

    @abstractmethod
    def make_plans(self, traj: np.ndarray, conditions: dict[str, np.ndarray],
                   extras: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Assemble the task's ``plans.npz`` dict from generated trajectories (world units);
        ``extras`` carries e.g. the upper-level output.  Fills ``success``."""

    @abstractmethod
    def score(self, plans: dict[str, np.ndarray], closed_loop: bool | None = None
              ) -> dict[str, float]:
        """Metrics of a ``plans`` dict: at least ``success_rate``, ``roughness``; with
        ``closed_loop`` also the metrics of executing the plans in the simulator
        (``None``: the task config's default)."""

    @abstractmethod
    def cost(self, traj: torch.Tensor, conditions: dict[str, torch.Tensor]) -> torch.Tensor:
        """Differentiable task cost (B,) of world-unit trajectories (EDMP guidance)."""

    def selection_cost(self, traj: np.ndarray, conditions: dict[str, np.ndarray]) -> np.ndarray:
        """(B,) what ``planner.select_n`` minimises over candidate trajectories (world units,
        :mod:`hdiff.pipeline.selection`); default: :meth:`cost`, EDMP's."""
        with torch.no_grad():
            return self.cost(torch.as_tensor(traj, dtype=torch.float32), conditions).numpy()

    # ---- pictures --------------------------------------------------------------------
    @abstractmethod
    def trajectory_points(self, traj: np.ndarray) -> np.ndarray:
        """Points that draw trajectories (..., H, d) → (..., H, 2|3) (Maze2D: positions;
        KUKA: the end-effector path), e.g. for the denoising chain in Rerun."""

    @abstractmethod
    def plot_plans(self, plans: dict[str, np.ndarray], path: Path, max_plans: int = 8) -> Path:
        """Save a PNG of a selection of plans; return its path."""

    @abstractmethod
    def log_rerun(self, plans: dict[str, np.ndarray], recording: Any) -> None:
        """Log the scene and plans to a ``rerun.RecordingStream``."""
