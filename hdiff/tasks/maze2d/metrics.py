"""Maze2D metrics of a ``plans`` dict (paper Sec. V-C) and the closed-loop evaluation.

* success: |p_{H-1} - goal| <= goal tolerance (0.5) and the swept ball (radius 0.1) never
  penetrates a wall by more than ``collision_tolerance``.  The polyline of positions is
  checked every ``check_spacing`` = 0.005 world units (:func:`geometry.densify`), so a plan
  cannot cut a corner between two states by more than 0.0025 unnoticed.
* roughness (AR): mean ||p_{t+1} - p_t|| (world units per step).
* velocity_mae: mean over plans, steps and both axes of |v_t - (p_{t+1} - p_t) / dt|,
  in world units per second (dt = 0.01; v_t is the plan's velocity channel).
* start_error: mean |p_0 - start| (world units), for every method.
* waypoint_collision_rate (hierarchical plans, which carry ``waypoints``): the fraction of
  plans with an upper-level waypoint where the ball penetrates a wall, a plan the lower
  level can only follow into the wall or leave; ``success_rate_wp_in_wall`` and
  ``success_rate_wp_free`` split the success rate by it (NaN when a group is empty).
* plan_prior_rms (plans drawn around a GP mean, which carry ``prior_positions``): the rms
  distance sqrt(mean_t |p_t - ξ_t|²) between plan and prior, averaged over plans: how far
  the network moved from ξ.
* closed loop: the plan is tracked in the MuJoCo PointMaze with Diffuser's controller
  a_t = (p*_{t+1} - p_t) + (v*_{t+1} - v_t) (beyond the plan: its last position at rest)
  for D4RL's episode length (300 / 600 / 800); the return R counts the steps ending within
  0.5 of the goal, the D4RL-normalised score is 100 (R - min) / (max - min).
"""

from __future__ import annotations

import numpy as np

from hdiff.tasks.maze2d.geometry import densify, penetration
from hdiff.tasks.maze2d.layouts import MAX_EPISODE_STEPS, REF_SCORES, Maze
from hdiff.tasks.maze2d.physics import BALL_RADIUS, DT, PointMass

GOAL_TOLERANCE = 0.5
COLLISION_TOLERANCE = 0.0
CHECK_SPACING = 0.005
#: the waypoint polylines' check: coarser than a plan's (a wall is 1 unit thick, the ball
#: 0.2 wide, so a crossing leaves many checked points inside), 10x cheaper on held-out sets
SEGMENT_SPACING = 0.05


def maze_of(plans: dict[str, np.ndarray]) -> Maze:
    if "maze" not in plans:
        raise ValueError("plans has no 'maze' entry; build it with Maze2DTask.make_plans")
    return Maze(str(np.asarray(plans["maze"]).item()))


def max_penetration(maze: Maze, positions: np.ndarray, spacing: float = CHECK_SPACING,
                    radius: float = BALL_RADIUS) -> np.ndarray:
    """(B,) deepest wall penetration of the swept ball along each (H, 2) path."""
    return np.array([penetration(maze, densify(p, spacing), radius).max() for p in positions])


def step_penetration(maze: Maze, positions: np.ndarray, spacing: float = CHECK_SPACING,
                     radius: float = BALL_RADIUS, chunk: int = 50_000) -> np.ndarray:
    """(L-1,) deepest wall penetration of the swept ball along each step p_t -> p_{t+1}
    of one long (L, 2) path (a data segment), checked every ``spacing`` as in
    :func:`max_penetration`; the max over a window's steps is that window's."""
    pos = np.asarray(positions, dtype=np.float64)
    out = np.empty(max(len(pos) - 1, 0))
    for a in range(0, len(out), chunk):
        part = pos[a:a + chunk + 1]
        pts = densify(part, spacing)
        n_sub = (len(pts) - 1) // (len(part) - 1)
        pen = penetration(maze, pts, radius)
        rows = pen[:-1].reshape(len(part) - 1, n_sub)
        ends = np.r_[rows[1:, 0], pen[-1]]                        # each step's endpoint
        out[a:a + len(part) - 1] = np.maximum(rows.max(axis=1), ends)
    return out


def velocity_mae_per_plan(positions: np.ndarray, velocities: np.ndarray, dt: float = DT
                          ) -> np.ndarray:
    """(B,) mean over steps and axes of |v_t - (p_{t+1} - p_t) / dt| for each plan."""
    fd = np.diff(np.asarray(positions, dtype=np.float64), axis=1) / float(dt)
    return np.abs(np.asarray(velocities, dtype=np.float64)[:, :-1] - fd).mean(axis=(1, 2))


def success(plans: dict[str, np.ndarray], goal_tolerance: float = GOAL_TOLERANCE,
            collision_tolerance: float = COLLISION_TOLERANCE) -> np.ndarray:
    """(B,) bool: goal reached and collision-free."""
    pos = np.asarray(plans["positions"], dtype=np.float64)
    at_goal = np.linalg.norm(pos[:, -1] - plans["goals"], axis=-1) <= goal_tolerance
    free = max_penetration(maze_of(plans), pos) <= collision_tolerance
    return at_goal & free


def run_closed_loop(plans: dict[str, np.ndarray], goal_tolerance: float = GOAL_TOLERANCE,
                n_steps: int | None = None) -> dict[str, np.ndarray]:
    """Track every plan from its start state; per plan ``return``, ``final_distance``,
    ``success`` (final distance within tolerance) and ``normalized_score``."""
    maze = maze_of(plans)
    n_steps = n_steps or MAX_EPISODE_STEPS[maze.name]
    ball = PointMass(maze)
    pos, vel = np.asarray(plans["positions"]), np.asarray(plans["velocities"])
    goals = np.asarray(plans["goals"], dtype=np.float64)
    returns, final = np.zeros(len(pos)), np.zeros(len(pos))
    for b in range(len(pos)):
        target = np.concatenate([pos[b], vel[b]], axis=-1).astype(np.float64)
        target = np.vstack([target[1:], np.r_[target[-1, :2], 0.0, 0.0]])
        state = ball.reset(np.asarray(plans["starts"][b], dtype=np.float64))
        for t in range(n_steps):
            w = target[min(t, len(target) - 1)]
            state = ball.step((w[:2] - state[:2]) + (w[2:] - state[2:]))
            returns[b] += np.linalg.norm(state[:2] - goals[b]) <= GOAL_TOLERANCE
        final[b] = np.linalg.norm(state[:2] - goals[b])
    lo, hi = REF_SCORES[maze.name]
    return {"return": returns, "final_distance": final, "success": final <= goal_tolerance,
            "normalized_score": 100.0 * (returns - lo) / (hi - lo)}


def score(plans: dict[str, np.ndarray], goal_tolerance: float = GOAL_TOLERANCE,
          collision_tolerance: float = COLLISION_TOLERANCE, closed_loop: bool = False,
          dataset_roughness: float | None = None) -> dict[str, float]:
    """Metrics of a ``plans.npz`` dict (see the module docstring)."""
    pos = np.asarray(plans["positions"], dtype=np.float64)
    vel = np.asarray(plans["velocities"], dtype=np.float64)
    maze = maze_of(plans)
    dist = np.linalg.norm(pos[:, -1] - plans["goals"], axis=-1)
    pen = max_penetration(maze, pos)
    ok = (dist <= goal_tolerance) & (pen <= collision_tolerance)
    out = {
        "success_rate": float(ok.mean()),
        "n_success": float(ok.sum()),
        "goal_rate": float((dist <= goal_tolerance).mean()),
        "collision_rate": float((pen > collision_tolerance).mean()),
        "final_distance": float(dist.mean()),
        "max_penetration": float(pen.max()),
        "roughness": float(np.linalg.norm(np.diff(pos, axis=1), axis=-1).mean()),
        "velocity_mae": float(velocity_mae_per_plan(pos, vel).mean()),
    }
    out["start_error"] = float(np.linalg.norm(pos[:, 0] - plans["starts"][:, :2], axis=-1)
                               .mean())
    if "waypoints" in plans:
        wp = np.asarray(plans["waypoints"], dtype=np.float64)[..., :2]
        in_wall = np.array([penetration(maze, w).max() > collision_tolerance for w in wp])
        out["waypoint_collision_rate"] = float(in_wall.mean())
        out["success_rate_wp_in_wall"] = float(ok[in_wall].mean()) if in_wall.any() else np.nan
        out["success_rate_wp_free"] = float(ok[~in_wall].mean()) if (~in_wall).any() else np.nan
    if "prior_positions" in plans:
        prior = np.asarray(plans["prior_positions"], dtype=np.float64)
        out["plan_prior_rms"] = float(np.sqrt(((pos - prior) ** 2).sum(-1).mean(-1)).mean())
    if dataset_roughness is not None:
        out["dataset_roughness"] = float(dataset_roughness)
    if closed_loop:
        cl = run_closed_loop(plans, goal_tolerance)
        out["closed_loop_success_rate"] = float(cl["success"].mean())
        out["closed_loop_return"] = float(cl["return"].mean())
        out["normalized_score"] = float(cl["normalized_score"].mean())
    return out


def spread_detection(positions: np.ndarray, in_wall: np.ndarray) -> dict[str, float]:
    """Does the upper level know where it errs?  For sampled waypoint positions (B, S, n, 2)
    of B tasks, S samples each, the spread of a waypoint is its distance to the mean of its
    task's S samples at that index, |ŷ_sk − mean_s ŷ_sk|, a per-key uncertainty that needs no
    map.  Returns its mean over the waypoints inside a wall (``in_wall``, (B, S, n) bool) and
    over the free ones, and ``spread_auc`` = P(spread of an in-wall waypoint > that of a free
    one) (ties ½, the Mann–Whitney statistic): 0.5 when the spread says nothing, 1 when it
    ranks every in-wall waypoint above every free one.  With S = 2 both samples of a key
    have the same spread: it says that they disagree, not which one is wrong.  NaN without
    S ≥ 2 or both groups."""
    from scipy.stats import rankdata

    nan = {"spread_in_wall": float("nan"), "spread_free": float("nan"),
           "spread_auc": float("nan")}
    positions, in_wall = np.asarray(positions, np.float64), np.asarray(in_wall, bool)
    if positions.shape[1] < 2:
        return nan
    spread = np.linalg.norm(positions - positions.mean(axis=1, keepdims=True), axis=-1)
    spread = np.round(spread, 9)                   # equal in exact arithmetic: a tie
    hit, free = spread[in_wall], spread[~in_wall]
    if not len(hit) or not len(free):
        return nan
    ranks = rankdata(np.r_[hit, free])[:len(hit)]              # average ranks for ties
    auc = (ranks.sum() - len(hit) * (len(hit) + 1) / 2) / (len(hit) * len(free))
    return {"spread_in_wall": float(hit.mean()), "spread_free": float(free.mean()),
            "spread_auc": float(auc)}


def _segments_in_wall(maze: Maze, sets: np.ndarray, start: np.ndarray, goal: np.ndarray,
                      tolerance: float) -> float:
    """Share of waypoint sets (B, S, n_wp, ≥2) whose polyline from ``start`` (B, 1, 2)
    through the waypoints to ``goal`` (B, 1, 2) crosses a wall."""
    b, n = sets.shape[:2]
    ends = [np.broadcast_to(p[:, None], (b, n, 1, 2)) for p in (start, goal)]
    lines = np.concatenate([ends[0], sets[..., :2], ends[1]], axis=2).reshape(b * n, -1, 2)
    return float((max_penetration(maze, lines, SEGMENT_SPACING) > tolerance).mean())


#: Φ⁻¹(3/4): the median of |e| for e ~ N(0, σ²) is σ · MAD_NORMAL
MAD_NORMAL = 0.6744897501960817


def median_variance(err: np.ndarray) -> np.ndarray:
    """Per key index and dimension, the variance of the Gaussian that fits the bulk of the
    errors ``err`` (…, n, d): σ² = (median |e| / Φ⁻¹(3/4))², the median over all leading
    axes.  For e ~ N(0, σ²) it estimates σ² as the mean square does.  A share ε < 1/2 of
    gross errors (a waypoint on another route, or in a wall) scales it by
    (Φ⁻¹(½ + ¼/(1 − ε)) / Φ⁻¹(¾))² (1.13 at ε = 0.05, 1.73 at 0.2) whatever their size,
    where they add ε times their mean square to the mean square."""
    med = np.median(np.abs(np.asarray(err, np.float64)), axis=tuple(range(err.ndim - 2)))
    return (med / MAD_NORMAL) ** 2


#: whole waypoint error sets a calibration keeps for ``method.perturb = errors``
ERROR_SETS = 512


def error_calibration(err: np.ndarray, key_var: np.ndarray, source: str) -> dict:
    """K_y's waypoint rows and the dY scale from the errors ``err`` (…, n_wp, 4) of sampled
    waypoints: by the mean square (``key_var``, ``perturb_std``) and, under ``median``, by
    :func:`median_variance` (``method.ky_estimator = median``); start and goal rows keep
    the task config's ``key_var``.  ``errors``: :data:`ERROR_SETS` of the whole error sets
    (n_wp, 4), evenly spaced over the samples, that ``method.perturb = errors`` resamples
    as dY."""
    def rows(var: np.ndarray) -> dict:
        full = np.asarray(key_var, np.float64).copy()
        full[1:-1] = var
        return {"key_var": full.tolist(), "perturb_std": np.sqrt(var).tolist()}

    err = np.asarray(err, np.float64)
    mse = (err ** 2).mean(axis=tuple(range(err.ndim - 2)))
    sets = err.reshape(-1, *err.shape[-2:])
    keep = np.unique(np.linspace(0, len(sets) - 1, min(ERROR_SETS, len(sets))).round().astype(int))
    return {"source": source, **rows(mse), "median": rows(median_variance(err)),
            "errors": sets[keep].astype(np.float32).tolist()}


def waypoint_report(maze: Maze, samples: np.ndarray, true: np.ndarray, cond: np.ndarray,
                    times: np.ndarray, collision_tolerance: float = COLLISION_TOLERANCE
                    ) -> tuple[dict[str, float], np.ndarray]:
    """Upper-level waypoint samples (B, S, n_wp, 4) of held-out windows against their true
    waypoints (B, n_wp, 4); ``cond`` (B, 6) = (start state, goal position), ``times`` the
    key times [0, t_1..t_n, H-1].  Returns the metrics and the errors ŷ − y (B, S, n_wp, 4)
    (the calibration of K_y, :func:`error_calibration`):

    * ``pos_error_<k>`` / ``pos_error``: mean |ŷ_k - y_k| of the positions, per index and
      over all; ``vel_error``: the same for velocities (units/s);
    * ``line_error_<k>`` / ``line_error``: the same for the straight line from start to
      goal at the key times (a learning-free reference the upper level must beat);
    * ``waypoint_collision_rate``: share of sampled waypoint sets with a waypoint inside
      a wall (the ball penetrating it), and ``data_waypoint_collision_rate`` for the
      true waypoints;
    * ``segment_collision_rate``: share of sampled sets whose polyline start → waypoints
      → goal crosses a wall (the swept ball, checked every :data:`SEGMENT_SPACING`), and
      ``data_segment_collision_rate`` for the true waypoints (the data curves between
      them, so its rate is a floor, not zero);
    * ``spread_in_wall`` / ``spread_free`` and ``spread_auc``: whether the samples' own
      spread could say which waypoints are wrong, with no map (:func:`spread_detection`).
    """
    samples, true = np.asarray(samples, np.float64), np.asarray(true, np.float64)
    err = samples - true[:, None]
    pos_err = np.linalg.norm(err[..., :2], axis=-1).mean(axis=(0, 1))
    frac = (np.asarray(times[1:-1], np.float64) / float(times[-1]))[None, :, None]
    start, goal = np.asarray(cond[:, None, :2], np.float64), np.asarray(cond[:, None, 4:6])
    line = start + frac * (goal - start)
    line_err = np.linalg.norm(line - true[..., :2], axis=-1).mean(axis=0)

    sample_in_wall = penetration(maze, samples[..., :2]) > collision_tolerance  # (B, S, n_wp)
    true_in_wall = penetration(maze, true[..., :2]) > collision_tolerance
    out = {"pos_error": float(pos_err.mean()), "line_error": float(line_err.mean()),
           "vel_error": float(np.linalg.norm(err[..., 2:], axis=-1).mean()),
           "waypoint_collision_rate": float(sample_in_wall.any(axis=-1).mean()),
           "data_waypoint_collision_rate": float(true_in_wall.any(axis=-1).mean()),
           "segment_collision_rate": _segments_in_wall(maze, samples, start, goal,
                                                       collision_tolerance),
           "data_segment_collision_rate": _segments_in_wall(maze, true[:, None], start, goal,
                                                            collision_tolerance),
           **spread_detection(samples[..., :2], sample_in_wall)}
    for k, (e, ell) in enumerate(zip(pos_err, line_err, strict=True)):
        out[f"pos_error_{k}"], out[f"line_error_{k}"] = float(e), float(ell)
    return out, err
