"""Key states, timing bins, test-time target heuristics and key perturbation (KUKA).

Bins: the horizon H is cut into ``n_bins`` equal bins; bin b covers steps
[b·H/n, (b+1)·H/n) and is represented by step ⌊(b + ½)·H/n⌋ (its centre).  Key times are
always representative steps, so only C(n, 2) (grasp, release) timing pairs exist
(paper Sec. IV remark: 45 GP factors for n = 10).
"""

from __future__ import annotations

import numpy as np
import torch

from hdiff.tasks.kuka.scene import is_on_top


def bin_steps(horizon: int, n_bins: int) -> np.ndarray:
    """Representative step (n_bins,) int64 of each bin: ⌊(b + ½)·H/n_bins⌋."""
    return np.floor((np.arange(n_bins) + 0.5) * horizon / n_bins).astype(np.int64)


def step_bin(t: np.ndarray | int, horizon: int, n_bins: int) -> np.ndarray:
    """Bin index of step(s) t: ⌊t·n_bins/H⌋, clipped to [0, n_bins - 1]."""
    return np.clip(np.asarray(t) * n_bins // horizon, 0, n_bins - 1).astype(np.int64)


def contact_times(flags: np.ndarray, threshold: float = 0.5
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First 0→1 step (grasp) and the first 1→0 step after it (release) of flags (B, H).

    Returns (grasp (B,), release (B,), found (B,) bool); where no grasp or no later
    release exists, the entries are -1 and ``found`` is False."""
    f = np.asarray(flags) > threshold
    rise = f[:, 1:] & ~f[:, :-1]
    fall = ~f[:, 1:] & f[:, :-1]
    n, horizon = f.shape
    grasp = np.full(n, -1, dtype=np.int64)
    release = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        r = np.flatnonzero(rise[i])
        if len(r) == 0:
            continue
        grasp[i] = r[0] + 1
        d = np.flatnonzero(fall[i, grasp[i]:])
        if len(d):
            release[i] = grasp[i] + d[0] + 1
    found = (grasp >= 0) & (release >= 0)
    return grasp, release, found


def contact_interval(flags: np.ndarray, threshold: float = 0.5
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start and end (exclusive) of the longest run of flags (B, H) above ``threshold``
    that ends before the horizon: the contact phase, robust to short blips before or
    after it.  Returns (grasp (B,), release (B,), found (B,)); -1 where no run ends
    inside the horizon.  On a single clean run this equals :func:`contact_times`."""
    f = np.asarray(flags) > threshold
    n, horizon = f.shape
    grasp = np.full(n, -1, dtype=np.int64)
    release = np.full(n, -1, dtype=np.int64)
    pad = np.zeros((n, 1), dtype=bool)
    edges = np.diff(np.concatenate([pad, f, pad], 1).astype(np.int8), axis=1)
    for i in range(n):
        starts, ends = np.flatnonzero(edges[i] == 1), np.flatnonzero(edges[i] == -1)
        inside = ends < horizon
        if inside.any():
            k = int(np.argmax(np.where(inside, ends - starts, -1)))
            grasp[i], release[i] = starts[k], ends[k]
    return grasp, release, grasp >= 0


def snap_flags(flags: np.ndarray, horizon: int, n_bins: int, default_bins: tuple[int, int],
               threshold: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one flag-to-timing path of every method: the contact phase
    (:func:`contact_interval`) snapped to bin steps (:func:`snap_pair`).  Returns grasp
    and release steps (B,), (B,) and ``fallback`` (B,): no contact phase was found and
    ``default_bins`` were used."""
    tg, tr, found = contact_interval(flags, threshold)
    bg, br = snap_pair(tg, tr, found, horizon, n_bins, default_bins)
    steps = bin_steps(horizon, n_bins)
    return steps[bg], steps[br], ~found


def snap_pair(grasp: np.ndarray, release: np.ndarray, found: np.ndarray, horizon: int,
              n_bins: int, default_bins: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Grasp/release bins (B,), (B,) with grasp < release: each time goes to its bin;
    not-found pairs take ``default_bins``; a release in or before the grasp bin moves to
    the next bin (the grasp moves back one bin when it is already in the last)."""
    bg = np.where(found, step_bin(np.maximum(grasp, 0), horizon, n_bins), default_bins[0])
    br = np.where(found, step_bin(np.maximum(release, 0), horizon, n_bins), default_bins[1])
    bg = np.minimum(bg, n_bins - 2)
    br = np.maximum(br, bg + 1)
    return bg.astype(np.int64), br.astype(np.int64)


def select_targets(blocks: np.ndarray, ee0: np.ndarray, held: int | None = None,
                   tie_tol: float = 1e-3) -> tuple[int, int]:
    """The paper's four test-time rules (Sec. V-A(ii)); returns (grasp, release).

    1. a held block is the grasp target;
    2. release = the highest block other than the held one (ties: lowest index);
    3. otherwise grasp = the block closest to the initial tool position ``ee0``;
    4. if that block already sits on the release block, or cannot be picked because
       another block is on it, take the next closest.
    """
    nb = len(blocks)
    if held is not None and not 0 <= held < nb:
        raise ValueError(f"held block {held} out of range 0..{nb - 1}; pass None when no "
                         "block is held")
    cand = [i for i in range(nb) if i != held]
    z = blocks[cand, 2]
    release = int(cand[int(np.flatnonzero(z >= z.max() - tie_tol)[0])])
    if held is not None:
        return held, release
    dist = np.linalg.norm(blocks[:, :3] - ee0[None], axis=-1)
    for g in np.argsort(dist, kind="stable"):
        g = int(g)
        covered = any(is_on_top(blocks[j], blocks[g]) for j in range(nb) if j != g)
        if g != release and not covered and not is_on_top(blocks[g], blocks[release]):
            return g, release
    raise ValueError("no block can be grasped in this scene (all are covered or the "
                     "release target); use a layout with at least two free blocks")


def uniform_shifts(shift_prob: float, max_shift: int) -> np.ndarray:
    """Bin-shift distribution (2, 2·max_shift + 1) over shifts −max_shift..max_shift for
    grasp and release: no shift with probability 1 − ``shift_prob``, else a uniform
    non-zero shift (the config's fixed dC)."""
    probs = np.full(2 * max_shift + 1, shift_prob / max(2 * max_shift, 1))
    probs[max_shift] = 1.0 - shift_prob if max_shift else 1.0
    return np.stack([probs, probs])


def perturb_timing_and_values(key_times: torch.Tensor, key_values: torch.Tensor,
                              generator: torch.Generator, horizon: int, n_bins: int,
                              shift_probs: np.ndarray, value_std: float | np.ndarray
                              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Alg. 2's (dC, dY) for keys [initial, grasp, release] (B, 3) / (B, 3, 7).

    dC: grasp and release each move by a whole number of bins s ∈ [−m, m] drawn from
    ``shift_probs`` (2, 2m + 1) (row 0 grasp, row 1 release; the upper level's measured
    bin errors, or :func:`uniform_shifts`), clamped to the horizon; samples whose shifted
    pair would break grasp bin < release bin keep their timings.  dY: N(0, σ²) on the
    grasp and release joint values with σ = ``value_std`` (scalar or (2, 7)), never on the
    initial state, which inpainting fixes."""
    b = key_times.shape[0]
    dev = key_times.device
    probs = torch.as_tensor(np.asarray(shift_probs), dtype=torch.float64)
    m = (probs.shape[1] - 1) // 2
    steps = torch.as_tensor(bin_steps(horizon, n_bins), device=dev)
    bins = torch.clamp(key_times[:, 1:] * n_bins // horizon, 0, n_bins - 1)
    shift = torch.stack([torch.multinomial(probs[k], b, replacement=True, generator=generator)
                         for k in range(2)], 1).to(dev) - m
    new = torch.clamp(bins + shift, 0, n_bins - 1)
    ok = new[:, 0] < new[:, 1]
    new = torch.where(ok[:, None], new, bins)
    times = key_times.clone()
    times[:, 1:] = torch.where(ok[:, None], steps[new], key_times[:, 1:])
    noise = torch.randn(key_values[:, 1:].shape, generator=generator, dtype=key_values.dtype)
    std = torch.as_tensor(np.asarray(value_std), dtype=key_values.dtype)
    values = key_values.clone()
    values[:, 1:] = values[:, 1:] + (std * noise).to(key_values.device)
    return times, values
