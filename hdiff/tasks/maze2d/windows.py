"""Training windows of horizon H and their key states (paper Sec. V-A(i), Alg. 2).

Episodes end at goal arrivals, but the ball is never reset, so consecutive episodes whose
boundary states coincide are joined into continuous *segments* (ours: one per generated
chunk; official datasets: wherever Minari did not reset).  A window is ``H`` consecutive
states of a segment (every start index that fits, as Diffuser does); its start state is
its first state and its goal its last position.  A segment shorter than H (only possible
after a reset) gives one window padded by holding its last position at zero velocity.

Key states at the fixed times C = round(linspace(0, H-1, n_wp + 2)): the start (all four
dims), ``n_wp`` waypoints and the goal (position only; its velocity has ``key_var = inf``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hdiff.tasks.maze2d.datagen import Episode

_CONTINUITY_TOL = 1e-9


def key_times(horizon: int, n_waypoints: int) -> np.ndarray:
    """C: (n_wp + 2,) int64 step indices [0, waypoints..., H-1]."""
    if not 0 < n_waypoints <= horizon - 2:
        raise ValueError(f"n_waypoints={n_waypoints} must lie in [1, H-2={horizon - 2}]; "
                         "set task.n_waypoints accordingly")
    times = np.round(np.linspace(0, horizon - 1, n_waypoints + 2)).astype(np.int64)
    return times


def segments(episodes: list[Episode]) -> list[np.ndarray]:
    """Join physically continuous consecutive episodes into (L, 4) state arrays."""
    out: list[list[np.ndarray]] = []
    for e in episodes:
        if out and np.abs(out[-1][-1][-1] - e.states[0]).max() <= _CONTINUITY_TOL:
            out[-1].append(e.states[1:])
        else:
            out.append([e.states])
    return [np.concatenate(parts) for parts in out]


def split_segments(segs: list[np.ndarray], split: str, val_fraction: float) -> list[np.ndarray]:
    """``train``: the first (1 - f) of every segment; ``val``: the rest; ``all``: both."""
    if split == "all":
        return segs
    if split not in ("train", "val"):
        raise ValueError(f"unknown split {split!r}; use 'train', 'val' or 'all'")
    cut = [int(round(len(s) * (1.0 - val_fraction))) for s in segs]
    if split == "train":
        return [s[:c] for s, c in zip(segs, cut, strict=True) if c > 0]
    return [s[c:] for s, c in zip(segs, cut, strict=True) if len(s) - c > 0]


def roughness(episodes: list[Episode]) -> float:
    """Dataset AR: mean ||p_{t+1} - p_t|| over all consecutive states of all episodes."""
    steps = np.concatenate([np.linalg.norm(np.diff(e.states[:, :2], axis=0), axis=-1)
                            for e in episodes])
    return float(steps.mean())


def velocity_mae(episodes: list[Episode], dt: float = 0.01) -> float:
    """The metric's value on the data: mean |v_t - (p_{t+1} - p_t) / dt| (units/s); for
    semi-implicit Euler data this is mean |v_t - v_{t+1}|, i.e. dt times the acceleration."""
    err = np.concatenate([np.abs(e.states[:-1, 2:] - np.diff(e.states[:, :2], axis=0) / dt)
                          for e in episodes])
    return float(err.mean())


@dataclass(frozen=True)
class KeySpec:
    """Key-state layout and the diagonal K_y of each kind of key state."""

    horizon: int
    n_waypoints: int
    start_var: float
    waypoint_pos_var: float
    waypoint_vel_var: float
    goal_pos_var: float

    @property
    def times(self) -> np.ndarray:
        return key_times(self.horizon, self.n_waypoints)

    def key_var(self) -> np.ndarray:
        """(n, 4) diagonal of K_y; the goal velocity is unobserved (inf)."""
        n = self.n_waypoints + 2
        var = np.empty((n, 4), dtype=np.float32)
        var[0] = self.start_var
        var[1:-1, :2] = self.waypoint_pos_var
        var[1:-1, 2:] = self.waypoint_vel_var
        var[-1, :2] = self.goal_pos_var
        var[-1, 2:] = np.inf
        return var

    def inpainting(self, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Diffuser's conditions for batched starts (..., 4) and goals (..., 2):
        mask and values (..., H, 4) fixing all of t = 0 and the position at t = H-1."""
        batch = start.shape[:-1]
        mask = np.zeros((*batch, self.horizon, 4), dtype=bool)
        values = np.zeros((*batch, self.horizon, 4), dtype=np.float32)
        mask[..., 0, :] = True
        mask[..., -1, :2] = True
        values[..., 0, :] = start
        values[..., -1, :2] = goal
        return mask, values

    def window_item(self, traj: np.ndarray) -> dict[str, np.ndarray]:
        """All window-item arrays (see :mod:`hdiff.tasks.base`) of one (H, 4) window."""
        times = self.times
        mask, values = self.inpainting(traj[0], traj[-1, :2])
        return {
            "traj": traj.astype(np.float32),
            "key_times": times,
            "key_values": traj[times].astype(np.float32),
            "key_var": self.key_var(),
            "upper_target": traj[times[1:-1]].astype(np.float32),
            "upper_cond": np.concatenate([traj[0], traj[-1, :2]]).astype(np.float32),
            "inpaint_mask": mask,
            "inpaint_values": values,
        }


def window(segment: np.ndarray, start: int, horizon: int) -> np.ndarray:
    """States [start, start + H) of a segment, padded by holding the last position."""
    traj = segment[start:start + horizon]
    if len(traj) < horizon:
        hold = np.zeros((horizon - len(traj), 4))
        hold[:, :2] = traj[-1, :2]
        traj = np.concatenate([traj, hold])
    return traj


class WindowDataset(torch.utils.data.Dataset):
    """All windows of a list of segments, as float32 tensors (int64 key times, bool masks).

    ``stats`` holds per-dimension ``min``/``max`` of ``traj`` (4,), ``upper_min``/``upper_max``
    (4,) of the waypoints, ``cond_min``/``cond_max`` (6,), and the dataset statistics
    ``n_episodes``, ``mean_episode_length``, ``dataset_roughness`` and ``n_windows``.
    """

    def __init__(self, segs: list[np.ndarray], spec: KeySpec, stats: dict[str, float]):
        if not segs:
            raise ValueError("no data in this split; generate more steps (n_steps=...) or "
                             "lower task.dataset.val_fraction")
        self.segments = segs
        self.spec = spec
        h = spec.horizon
        self.index = np.concatenate([
            np.stack([np.full(max(len(seg) - h, 0) + 1, i), np.arange(max(len(seg) - h, 0) + 1)],
                     axis=1) for i, seg in enumerate(segs)]).astype(np.int64)
        states = np.concatenate(segs)
        lo, hi = states.min(axis=0), states.max(axis=0)
        lo[2:], hi[2:] = np.minimum(lo[2:], 0.0), np.maximum(hi[2:], 0.0)   # padding holds
        self.stats = {"min": lo.astype(np.float32), "max": hi.astype(np.float32),
                      "upper_min": lo.astype(np.float32), "upper_max": hi.astype(np.float32),
                      "cond_min": np.r_[lo, lo[:2]].astype(np.float32),
                      "cond_max": np.r_[hi, hi[:2]].astype(np.float32),
                      "n_windows": len(self.index), **stats}

    def window_maxima(self, step_values: list[np.ndarray]) -> np.ndarray:
        """(N,) per window, in index order, the max of a per-step quantity over its H - 1
        steps; ``step_values[i]`` (len(segment i) - 1,) belongs to the steps t -> t+1 of
        segment i (a padded window takes all of its segment's steps: the hold adds none)."""
        h = self.spec.horizon
        per_seg = []
        for seg, vals in zip(self.segments, step_values, strict=True):
            vals = np.asarray(vals, dtype=np.float64)
            if len(vals) != len(seg) - 1:
                raise ValueError(f"{len(vals)} step values for a segment of {len(seg)} states")
            if len(seg) < h:
                per_seg.append(np.array([vals.max(initial=-np.inf)]))
            else:
                per_seg.append(np.lib.stride_tricks.sliding_window_view(vals, h - 1).max(1))
        return np.concatenate(per_seg)

    def subset(self, keep: np.ndarray) -> WindowDataset:
        """The windows where the (N,) bool ``keep`` holds; the statistics stay the full
        dataset's (so normalisation does not change), ``n_windows`` becomes the kept count."""
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (len(self.index),):
            raise ValueError(f"keep has shape {keep.shape}, expected ({len(self.index)},)")
        if not keep.any():
            raise ValueError("no window is kept; check the filter (e.g. its tolerance)")
        out = object.__new__(WindowDataset)
        out.segments, out.spec = self.segments, self.spec
        out.index = self.index[keep]
        out.stats = {**self.stats, "n_windows": int(keep.sum())}
        return out

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        seg, start = self.index[i]
        item = self.spec.window_item(window(self.segments[seg], int(start), self.spec.horizon))
        return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in item.items()}
