from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest
import torch

from hdiff.tasks.maze2d import storage
from hdiff.tasks.maze2d.datagen import SUCCESS_RADIUS, Episode
from hdiff.tasks.maze2d.geometry import wall_distance
from hdiff.tasks.maze2d.metrics import max_penetration, step_penetration
from hdiff.tasks.maze2d.physics import DT
from hdiff.tasks.maze2d.windows import KeySpec, WindowDataset

from .conftest import SMALL_STEPS, make_task

SMALL_ID = storage.generated_id("umaze", 0, SMALL_STEPS)


def test_stream_physics_walls_and_episode_ends(small_data):
    task, data_dir = small_data
    episodes = task.episodes(data_dir)
    assert sum(len(e.actions) for e in episodes) == SMALL_STEPS
    states = np.concatenate([e.states for e in episodes])
    for e in episodes:   # semi-implicit Euler: p_{t+1} = p_t + dt v_{t+1}
        np.testing.assert_allclose(np.diff(e.states[:, :2], axis=0), DT * e.states[1:, 2:],
                                   atol=1e-12)
        assert np.abs(e.actions).max() <= 1.0
    assert wall_distance(task.maze, states[:, :2]).min() > 0.0     # centres never in a wall
    reached = [e for e in episodes if e.success]
    assert len(episodes) - len(reached) <= 16                     # at most one open per chunk
    for e in reached:
        assert np.linalg.norm(e.states[-1, :2] - e.goal) <= SUCCESS_RADIUS
        assert np.linalg.norm(e.states[-2, :2] - e.goal) > SUCCESS_RADIUS
    stats = task.statistics(data_dir)
    assert stats["n_episodes"] == len(episodes)
    assert 0.01 < stats["dataset_roughness"] < 0.05


def test_windows_items_and_stats(small_data):
    task, data_dir = small_data
    ds = task.dataset(data_dir, "train")
    val = task.dataset(data_dir, "val")
    assert len(ds) > 10 * len(val) > 0
    item = ds[123]
    h = task.horizon
    assert item["traj"].shape == (h, 4) and item["traj"].dtype == torch.float32
    t = item["key_times"]
    assert t.dtype == torch.int64 and t[0] == 0 and t[-1] == h - 1 and len(t) == 10
    torch.testing.assert_close(item["key_values"], item["traj"][t])
    torch.testing.assert_close(item["upper_target"], item["traj"][t[1:-1]])
    torch.testing.assert_close(item["upper_cond"], torch.cat([item["traj"][0],
                                                              item["traj"][-1, :2]]))
    assert torch.isinf(item["key_var"][-1, 2:]).all() and torch.isfinite(item["key_var"][:-1]).all()
    assert item["inpaint_mask"].sum() == 6
    torch.testing.assert_close(item["inpaint_values"][item["inpaint_mask"]],
                               item["traj"][item["inpaint_mask"]])
    assert np.all(ds.stats["min"] <= item["traj"].numpy().min(0))
    assert np.all(ds.stats["max"] >= item["traj"].numpy().max(0))
    # windows are continuous physics, also across goal changes
    traj = item["traj"].double().numpy()
    np.testing.assert_allclose(np.diff(traj[:, :2], axis=0), DT * traj[1:, 2:], atol=1e-5)


def test_checksum_round_trips_through_minari(small_data):
    task, data_dir = small_data
    ds_id = SMALL_ID
    meta = storage.read_metadata(data_dir, ds_id)["hdiff"]
    assert meta["seed"] == 0 and meta["n_steps"] == SMALL_STEPS and "mujoco" in meta["versions"]
    slow = storage.read_episodes(data_dir, ds_id, fast=False)        # minari.load_dataset path
    assert storage.checksum(slow) == meta["checksum"]
    assert storage.checksum(task.episodes(data_dir)) == meta["checksum"]


def test_generation_is_deterministic_and_worker_independent(small_data, tmp_path):
    task, data_dir = small_data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        task.generate_dataset(tmp_path, 0, {"n_steps": SMALL_STEPS, "workers": 2})
        other = task.generate_dataset(tmp_path, 1, {"n_steps": SMALL_STEPS, "workers": 1})
    ds_id = SMALL_ID
    assert (storage.read_metadata(tmp_path, ds_id)["hdiff"]["checksum"]
            == storage.read_metadata(data_dir, ds_id)["hdiff"]["checksum"])
    assert other.name.startswith("maze2d-umaze-seed1-")             # both seeds coexist
    # regenerating an existing dataset verifies and keeps it
    assert task.generate_dataset(tmp_path, 0, {"n_steps": SMALL_STEPS}) == \
        storage.dataset_dir(tmp_path, ds_id)


def test_missing_corrupt_and_foreign_datasets_raise_clear_errors(small_data, tmp_path):
    task, data_dir = small_data
    with pytest.raises(FileNotFoundError, match="hdiff-datagen task=maze2d_umaze seed=0 "
                                                f"n_steps={SMALL_STEPS} data_dir="):
        make_task().dataset(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="hdiff-datagen task=maze2d_medium"):
        make_task("medium").dataset(data_dir)
    # an umaze dataset offered to the medium task
    foreign = make_task("medium", **{"dataset.source": "minari",
                                     "dataset.minari_id": SMALL_ID})
    with pytest.raises(ValueError, match="maze 'umaze'"):
        foreign.dataset(data_dir)
    # flip bytes in one episode file
    copy = tmp_path / "copy"
    shutil.copytree(data_dir, copy)
    part = sorted((storage.dataset_dir(copy, SMALL_ID) / "data" / "3").glob("*.arrow"))
    raw = bytearray(part[0].read_bytes())
    raw[-200:-150] = bytes(50)
    part[0].write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="corrupt.*hdiff-datagen task=maze2d_umaze"):
        make_task().dataset(copy)


def test_official_minari_layout_is_read(tmp_path):
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(3):          # three reset-separated episodes of an "official" dataset
        states = np.cumsum(rng.normal(0, 0.01, (51, 4)), axis=0) + [1.0, 1.0, 0.0, 0.0]
        episodes.append(Episode(states, rng.uniform(-1, 1, (50, 2)).astype(np.float32),
                                states[-1, :2], True))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        storage.write(episodes, tmp_path, "D4RL/pointmaze/umaze-v2", {"maze": "umaze"})
    meta_path = storage.dataset_dir(tmp_path, "D4RL/pointmaze/umaze-v2") / "data" / "metadata.json"
    meta = storage.read_metadata(tmp_path, "D4RL/pointmaze/umaze-v2")
    del meta["hdiff"]                                   # official datasets carry no hdiff key
    import json
    meta_path.write_text(json.dumps(meta))
    task = make_task(**{"dataset.source": "minari", "horizon": 32})
    read = task.episodes(tmp_path)
    assert storage.checksum(read) == storage.checksum(episodes)
    ds = task.dataset(tmp_path, "all")
    assert len(ds) == 3 * (51 - 32 + 1)                 # no window crosses a reset
    assert task.statistics(tmp_path)["n_episodes"] == 3


def test_many_episodes_keep_minari_episode_order(tmp_path):
    """Minari's reader maps record batches to episodes; > 131072 rows used to break that."""
    rng = np.random.default_rng(0)
    episodes = [Episode(rng.normal(size=(101, 4)), rng.normal(size=(100, 2)).astype(np.float32),
                        rng.normal(size=2), False) for _ in range(1400)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        storage.write(episodes, tmp_path, "hdiff/order-v0", {"maze": "umaze"})
    assert storage.checksum(storage.read_episodes(tmp_path, "hdiff/order-v0", fast=False)) == \
        storage.checksum(episodes)


def test_which_generated_size_is_loaded(small_data, tmp_path):
    task, data_dir = small_data
    big = make_task(**{"datagen.n_steps": 1_000_000})
    assert big.dataset(data_dir).stats["dataset_id"] == SMALL_ID        # the only size there
    shutil.copytree(data_dir, tmp_path, dirs_exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        task.generate_dataset(tmp_path, 0, {"n_steps": 3000, "workers": 1})
    assert make_task().dataset(tmp_path).stats["dataset_id"] == SMALL_ID  # datagen.n_steps
    with pytest.raises(ValueError, match=r"n_steps \[3000, 20000\].*task.dataset.n_steps"):
        big.dataset(tmp_path)
    pinned = make_task(**{"datagen.n_steps": 1_000_000, "dataset.n_steps": 3000})
    assert pinned.dataset(tmp_path, "all").stats["dataset_id"].endswith("-n3000-v0")


def test_interrupted_generation_is_reported(small_data, tmp_path):
    task, data_dir = small_data
    shutil.copytree(data_dir, tmp_path, dirs_exist_ok=True)
    meta_file = storage.dataset_dir(tmp_path, SMALL_ID) / "data" / "metadata.json"
    meta_file.unlink()
    with pytest.raises(ValueError, match="interrupted hdiff-datagen"):
        task.generate_dataset(tmp_path, 0, {"n_steps": SMALL_STEPS})


def test_window_maxima_and_subset_match_brute_force():
    h = 8
    spec = KeySpec(h, 2, 1e-4, 1e-2, 0.25, 1e-4)
    rng = np.random.default_rng(0)
    segs = [rng.normal(size=(n, 4)) for n in (20, 5, 8)]       # 13 + 1 (padded) + 1 windows
    ds = WindowDataset(segs, spec, {})
    vals = [rng.random(len(s) - 1) for s in segs]
    got = ds.window_maxima(vals)
    want = [vals[i][a:a + h - 1].max() for i, a in ds.index]
    np.testing.assert_array_equal(got, want)
    keep = got > np.median(got)
    sub = ds.subset(keep)
    assert len(sub) == keep.sum() == sub.stats["n_windows"]
    assert sub.stats["min"] is ds.stats["min"]                 # normalisation unchanged
    torch.testing.assert_close(sub[0]["traj"], ds[int(np.flatnonzero(keep)[0])]["traj"])
    with pytest.raises(ValueError, match="no window is kept"):
        ds.subset(np.zeros(len(ds), bool))
    with pytest.raises(ValueError, match="step values"):
        ds.window_maxima([v[:-1] for v in vals])


def test_contact_free_keeps_exactly_the_windows_the_scorer_passes(small_data):
    task, data_dir = small_data
    ds = task.dataset(data_dir, "train")
    free = task.contact_free(ds)
    assert 0 < len(free) < len(ds)                             # the data grazes walls
    kept = {tuple(r) for r in free.index}
    mine = ds.window_maxima([step_penetration(task.maze, s[:, :2]) for s in ds.segments])
    picks = np.random.default_rng(1).choice(len(ds), 300, replace=False)
    pos = np.stack([ds[int(i)]["traj"][:, :2].double().numpy() for i in picks])
    scorer = max_penetration(task.maze, pos)                   # the dense reference
    np.testing.assert_allclose(mine[picks], scorer, atol=2.5e-3)   # samples 0.005 apart
    is_kept = np.array([tuple(ds.index[i]) in kept for i in picks])
    np.testing.assert_array_equal(is_kept, mine[picks] <= 0.0)
    assert is_kept.any() and (~is_kept).any() and scorer[~is_kept].max() > 0.01
