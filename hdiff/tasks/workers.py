"""Worker pools for dataset generation.

Forked workers ignore SIGINT, so a Ctrl-C reaches only the parent: it leaves the pool's
``with`` block, which terminates the workers at once (a pool whose workers also got the
signal printed each one's traceback and ran on for about 25 s).

A worker's result reaches the parent as the path of a file it pickled the result to,
never through the pool's pipe.  CPython's ``Pool.terminate`` can deadlock when a worker is
killed while it sends a result larger than the pipe buffer (64 KiB): the killed worker
still holds the queue's write lock, and the pool's task thread waits on it for ever.  A
maze chunk is megabytes, so a Ctrl-C that met a chunk on its way hung ``hdiff-datagen``
(about 1 run in 100 of a stress test, and once in the test suite); a path is sent whole
into the pipe's free space and releases the lock at once.

Without an explicit count a pool takes the job's fair share of the cores
(:mod:`hdiff.pipeline.fair_share`).  A dataset is written beside its place and moved
there when complete (:func:`staged`), so an interrupted generation leaves nothing
half-written.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import pickle
import shutil
import signal
import tempfile
import uuid
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def n_workers(workers: int | None) -> int:
    """``workers`` if given, else this job's fair share of the cores."""
    from hdiff.pipeline import fair_share

    return int(workers) if workers else fair_share.fair_threads()


def _init(initializer: Callable | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if initializer is not None:
        initializer(*initargs)


def _spooled(func: Callable, spool: Path, job: Any) -> Path:
    """Run ``func(job)`` in a worker and pickle its result to a new file under ``spool``."""
    result = func(job)
    path = spool / f"{uuid.uuid4().hex}.pkl"
    with open(path, "wb") as fh:
        pickle.dump(result, fh, protocol=pickle.HIGHEST_PROTOCOL)
    return path


def _unspooled(path: Path) -> Any:
    with open(path, "rb") as fh:
        result = pickle.load(fh)
    path.unlink()
    return result


class WorkerPool:
    """A forked pool of ``workers`` processes that ignore SIGINT, whose results come back
    through files under ``spool`` (see the module's docstring); leaving the ``with`` block
    terminates the workers and removes ``spool`` with the results nobody read."""

    def __init__(self, workers: int, initializer: Callable | None = None,
                 initargs: tuple = ()):
        self.spool = Path(tempfile.mkdtemp(prefix="hdiff-pool-"))
        try:
            self._pool = mp.get_context("fork").Pool(workers, _init, (initializer, initargs))
        except BaseException:
            shutil.rmtree(self.spool, ignore_errors=True)
            raise

    def imap(self, func: Callable, jobs: Iterable, chunksize: int = 1) -> Iterator[Any]:
        """``func(job)`` for each job, in the jobs' order (``Pool.imap``)."""
        paths = self._pool.imap(functools.partial(_spooled, func, self.spool), jobs,
                                chunksize=chunksize)
        return (_unspooled(path) for path in paths)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        try:
            self._pool.terminate()
        finally:
            shutil.rmtree(self.spool, ignore_errors=True)


@contextmanager
def staged(root: Path, relative: str) -> Iterator[Path]:
    """Write ``root / relative`` whole or not at all: the block writes ``<tmp> /
    relative`` under a temporary root beside it (yielded), which is moved into place when
    the block ends; an error or Ctrl-C removes it, and an existing copy stays until the
    new one is complete."""
    root = Path(root)
    tmp = root / f".partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        yield tmp
        final = root / relative
        final.parent.mkdir(parents=True, exist_ok=True)
        if final.exists():
            shutil.rmtree(final)
        (tmp / relative).replace(final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
