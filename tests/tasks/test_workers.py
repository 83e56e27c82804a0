"""Dataset folders appear whole or not at all; worker pools take the fair share and hand
results back through files."""

from __future__ import annotations

import multiprocessing as mp
import signal

import numpy as np
import pytest

from hdiff.pipeline import fair_share
from hdiff.tasks.workers import MAX_CHUNK, WorkerPool, n_workers, staged


def test_a_staged_folder_appears_only_when_complete(tmp_path):
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "old.txt").write_text("old")
    with pytest.raises(KeyboardInterrupt), staged(tmp_path, "ds") as root:
        (root / "ds").mkdir(parents=True)
        (root / "ds" / "half.txt").write_text("half")
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]       # no partial folder
    assert [p.name for p in (tmp_path / "ds").iterdir()] == ["old.txt"]   # old copy kept
    with staged(tmp_path, "ds") as root:
        (root / "ds").mkdir(parents=True)
        (root / "ds" / "new.txt").write_text("new")
        assert not (tmp_path / "ds" / "new.txt").exists()
    assert [p.name for p in (tmp_path / "ds").iterdir()] == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_workers_default_to_the_fair_share():
    assert n_workers(3) == 3
    assert n_workers(None) == fair_share.fair_threads()


def _big(k: int) -> tuple[int, np.ndarray]:
    """A result far larger than a pipe's 64 KiB buffer, which the pool must not send."""
    return k, np.full(200_000, k, dtype=np.float64)


def _sigint_disposition(k: int) -> bool:
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_a_worker_pool_returns_large_results_in_order_through_files_it_removes():
    with WorkerPool(2) as pool:
        spool = pool.spool
        got = list(pool.imap(_big, range(7)))
        assert list(spool.iterdir()) == []                        # each file read and removed
        assert all(pool.imap(_sigint_disposition, range(4)))      # Ctrl-C reaches the parent only
    assert [k for k, _ in got] == list(range(7))
    assert all(a.shape == (200_000,) and (a == k).all() for k, a in got)
    assert not spool.exists()


def test_leaving_a_worker_pool_early_ends_its_workers_and_removes_unread_results():
    before = set(mp.active_children())
    with pytest.raises(KeyboardInterrupt), WorkerPool(2) as pool:
        spool = pool.spool
        for k, _ in pool.imap(_big, range(10_000)):
            if k == 3:
                raise KeyboardInterrupt            # what a Ctrl-C in the parent raises
    assert not spool.exists()
    assert set(mp.active_children()) == before


def test_a_worker_pool_refuses_messages_too_long_to_cross_a_pipe_whole():
    with WorkerPool(2) as pool:
        assert list(pool.imap(_sigint_disposition, range(3), chunksize=MAX_CHUNK)) == [True] * 3
        with pytest.raises(ValueError, match=f"at most {MAX_CHUNK} results a message"):
            pool.imap(_big, range(3), chunksize=MAX_CHUNK + 1)
