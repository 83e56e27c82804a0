"""Maze2D datasets on disk: Minari datasets under ``data_dir`` (``MINARI_DATASETS_PATH``).

Ours are ``hdiff/maze2d-<maze>-seed<S>-n<N>-v0`` in Minari's ``arrow`` format with the
observation dict of ``PointMaze_*-v3`` (``observation`` (T+1, 4), ``achieved_goal``,
``desired_goal``), float32 actions, sparse rewards (|p - goal| <= 0.45), and truncation
at each goal arrival.  The metadata key ``hdiff`` holds the generator config, seed,
package versions, statistics and the sha256 ``checksum`` of the arrays.

Minari writes episodes one at a time and re-measures the whole folder after each, which
is quadratic in the episode count (27 s for 900 episodes here); we therefore let
``minari.create_dataset_from_buffers`` create the dataset and its metadata and write all
episodes at once in the same on-disk layout (one ``data/<episode_id>/`` partition each,
with its ``metadata.json``).  ``minari.load_dataset(id).iterate_episodes()`` reads them
(tested), and so does the official ``D4RL/pointmaze/*`` path of :func:`read_episodes`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.dataset as pads
from gymnasium import spaces

from hdiff.tasks.maze2d.datagen import SUCCESS_RADIUS, Episode
from hdiff.tasks.workers import staged

FORMAT_VERSION = 0
METADATA_KEY = "hdiff"


def generated_id(maze: str, seed: int, n_steps: int) -> str:
    """Minari id of our dataset for one (maze, seed, size): several seeds coexist."""
    return f"hdiff/maze2d-{maze}-seed{seed}-n{n_steps}-v{FORMAT_VERSION}"


def generated_sizes(data_dir: Path, maze: str, seed: int) -> list[int]:
    """The ``n_steps`` of our datasets of one (maze, seed) present under ``data_dir``."""
    prefix = f"maze2d-{maze}-seed{seed}-n"
    suffix = f"-v{FORMAT_VERSION}"
    names = [p.name for p in (Path(data_dir) / "hdiff").glob(f"{prefix}*{suffix}")]
    return sorted(int(n[len(prefix):-len(suffix)]) for n in names
                  if n[len(prefix):-len(suffix)].isdigit())


def dataset_dir(data_dir: Path, ds_id: str) -> Path:
    return Path(data_dir) / ds_id


@contextmanager
def minari_root(data_dir: Path) -> Iterator[None]:
    """Point ``MINARI_DATASETS_PATH`` at ``data_dir`` for the duration of the block."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(data_dir).resolve())
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def observation_space() -> spaces.Dict:
    box = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
    return spaces.Dict({"achieved_goal": box, "desired_goal": box,
                        "observation": spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float64)})


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def checksum(episodes: list[Episode]) -> str:
    """sha256 over episode lengths, states (float64), actions (float32) and goals."""
    h = hashlib.sha256()
    h.update(np.array([len(e.actions) for e in episodes], dtype=np.int64).tobytes())
    for e in episodes:
        h.update(np.ascontiguousarray(e.states, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(e.actions, dtype=np.float32).tobytes())
        h.update(np.ascontiguousarray(e.goal, dtype=np.float64).tobytes())
    return h.hexdigest()


def _fixed_list(values: np.ndarray, dtype: Any) -> pa.FixedSizeListArray:
    values = np.ascontiguousarray(values, dtype=dtype)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def _episode_table(episodes: list[Episode]) -> pa.Table:
    """All episodes in Minari's arrow layout (actions etc. padded by one row), one record
    batch per episode: Minari's reader maps the i-th batch to the i-th episode."""
    lengths = np.array([len(e.actions) for e in episodes])
    states = np.concatenate([e.states for e in episodes])
    goals = np.concatenate([np.repeat(e.goal[None], len(e.states), 0) for e in episodes])
    actions = np.concatenate([np.vstack([e.actions, np.zeros((1, 2))]) for e in episodes])
    dist = np.linalg.norm(states[:, :2] - goals, axis=-1)
    last = np.cumsum(lengths + 1) - 1                      # the padding row of each episode
    rewards = (dist <= SUCCESS_RADIUS).astype(np.float64)
    rewards = np.r_[rewards[1:], 0.0]                       # reward of the step into t + 1
    rewards[last] = 0.0
    truncations = np.zeros(len(states), dtype=bool)
    truncations[last - 1] = True
    obs = pa.StructArray.from_arrays(
        [_fixed_list(states[:, :2], np.float64), _fixed_list(goals, np.float64),
         _fixed_list(states, np.float64)],
        names=["achieved_goal", "desired_goal", "observation"])
    batch = pa.RecordBatch.from_pydict({
        "episode_id": np.repeat(np.arange(len(episodes), dtype=np.int32), lengths + 1),
        "observations": obs,
        "actions": _fixed_list(actions, np.float32),
        "rewards": rewards,
        "terminations": np.zeros(len(states), dtype=bool),
        "truncations": truncations,
    })
    starts = np.r_[0, np.cumsum(lengths + 1)[:-1]]
    return pa.Table.from_batches([batch.slice(a, n + 1) for a, n in zip(starts, lengths,
                                                                        strict=True)])


def write(episodes: list[Episode], data_dir: Path, ds_id: str, meta: dict[str, Any]) -> Path:
    """Create the Minari dataset ``ds_id`` under ``data_dir``, whole or not at all
    (:func:`~hdiff.tasks.workers.staged`); ``meta`` goes under ``hdiff``."""
    with staged(Path(data_dir), ds_id) as root:
        _write(episodes, root, ds_id, meta)
    return dataset_dir(data_dir, ds_id)


def _write(episodes: list[Episode], data_dir: Path, ds_id: str, meta: dict[str, Any]) -> None:
    import minari

    with minari_root(data_dir):
        ds = minari.create_dataset_from_buffers(
            ds_id, [], observation_space=observation_space(), action_space=action_space(),
            algorithm_name="BFS cell path + PD waypoint controller (D4RL maze2d recipe)",
            author="hdiff", author_email="hdiff@localhost",
            code_permalink="hdiff/tasks/maze2d/datagen.py",
            description=f"Maze2D {meta['maze']} stream, gymnasium-robotics PointMaze physics",
            data_format="arrow")
    storage = ds.storage
    pads.write_dataset(_episode_table(episodes), storage.data_path, format="arrow",
                       partitioning=["episode_id"], max_partitions=len(episodes) + 1,
                       existing_data_behavior="overwrite_or_ignore", use_threads=False)
    for i, e in enumerate(episodes):
        with open(storage.data_path / str(i) / "metadata.json", "w") as f:
            json.dump({"id": i, "total_steps": len(e.actions)}, f)
    storage.update_metadata({
        "total_episodes": len(episodes),
        "total_steps": int(sum(len(e.actions) for e in episodes)),
        "dataset_size": float(storage.get_size()),
        METADATA_KEY: meta,
    })


def read_metadata(data_dir: Path, ds_id: str) -> dict[str, Any]:
    """The raw Minari metadata of a local dataset."""
    with open(dataset_dir(data_dir, ds_id) / "data" / "metadata.json") as f:
        return json.load(f)


def _read_arrow(data_path: Path) -> list[Episode]:
    part = pads.partitioning(pa.schema([("episode_id", pa.int32())]))
    table = pads.dataset(str(data_path), format="arrow", partitioning=part,
                         ignore_prefixes=["_", ".", "metadata.json"]).to_table()
    ep = table["episode_id"].to_numpy()
    order = np.argsort(ep, kind="stable")
    obs = table["observations"].combine_chunks()

    def col(arr: pa.Array, width: int, dtype: Any) -> np.ndarray:
        flat = pa.concat_arrays(arr.chunks) if isinstance(arr, pa.ChunkedArray) else arr
        return flat.flatten().to_numpy().astype(dtype).reshape(-1, width)[order]

    states = col(obs.field("observation"), 4, np.float64)
    goals = col(obs.field("desired_goal"), 2, np.float64)
    actions = col(table["actions"], 2, np.float32)
    bounds = np.r_[0, np.cumsum(np.bincount(ep[order]))]
    return [Episode(states[a:b], actions[a:b - 1], goals[b - 1],
                    bool(np.linalg.norm(states[b - 1, :2] - goals[b - 1]) <= SUCCESS_RADIUS))
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _read_minari(data_dir: Path, ds_id: str) -> list[Episode]:
    import minari

    with minari_root(data_dir):
        ds = minari.load_dataset(ds_id)
        episodes = []
        for e in ds.iterate_episodes():
            obs = e.observations
            states = np.asarray(obs["observation"], dtype=np.float64)
            goal = np.asarray(obs["desired_goal"][-1], dtype=np.float64)
            episodes.append(Episode(states, np.asarray(e.actions, dtype=np.float32), goal,
                                    bool(np.linalg.norm(states[-1, :2] - goal)
                                         <= SUCCESS_RADIUS)))
    return episodes


def read_episodes(data_dir: Path, ds_id: str, fast: bool = True) -> list[Episode]:
    """All episodes of a local Minari dataset; ``fast`` reads arrow datasets in one pass,
    otherwise (and for hdf5 datasets such as the official ones) through Minari."""
    meta = read_metadata(data_dir, ds_id)
    if fast and meta.get("data_format") == "arrow":
        return _read_arrow(dataset_dir(data_dir, ds_id) / "data")
    return _read_minari(data_dir, ds_id)
