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


def perturb_timing_and_values(key_times: torch.Tensor, key_values: torch.Tensor,
                              generator: torch.Generator, horizon: int, n_bins: int,
                              shift_prob: float, max_shift: int, value_std: float
                              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Alg. 2's (dC, dY) for keys [initial, grasp, release] (B, 3) / (B, 3, 7).

    dC: each of grasp and release moves, with probability ``shift_prob``, by a uniform
    non-zero whole number of bins in [-max_shift, max_shift], clamped to the horizon;
    samples whose shifted pair would break grasp bin < release bin keep their
    timings.  dY: N(0, value_std²) on the grasp and release joint values (never on the
    initial state, which inpainting fixes)."""
    b = key_times.shape[0]
    steps = torch.as_tensor(bin_steps(horizon, n_bins), device=key_times.device)
    bins = torch.clamp(key_times[:, 1:] * n_bins // horizon, 0, n_bins - 1)
    mag = torch.randint(1, max_shift + 1, (b, 2), generator=generator).to(key_times.device)
    sign = torch.where(torch.rand(b, 2, generator=generator) < 0.5, -1, 1).to(key_times.device)
    do = (torch.rand(b, 2, generator=generator) < shift_prob).to(key_times.device)
    new = torch.clamp(bins + do * sign * mag, 0, n_bins - 1)
    ok = new[:, 0] < new[:, 1]
    new = torch.where(ok[:, None], new, bins)
    times = key_times.clone()
    times[:, 1:] = torch.where(ok[:, None], steps[new], key_times[:, 1:])
    noise = torch.randn(key_values[:, 1:].shape, generator=generator, dtype=key_values.dtype)
    values = key_values.clone()
    values[:, 1:] = values[:, 1:] + value_std * noise.to(key_values.device)
    return times, values
