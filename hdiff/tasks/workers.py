"""Worker pools for dataset generation.

Forked workers ignore SIGINT, so a Ctrl-C reaches only the parent: it leaves the pool's
``with`` block, which terminates the workers at once (a pool whose workers also got the
signal printed each one's traceback and ran on for about 25 s).

A worker's result reaches the parent as the name of a file it pickled the result to,
never through the pool's pipe.  CPython's ``Pool.terminate`` can hang for ever when it
kills a worker halfway through sending a result larger than the pipe buffer (64 KiB): the
pool's result thread, draining the pipe, blocks reading the rest of that message, and
``terminate`` joins that thread (caught with faulthandler in a stress test of 4 MiB
results with the pool left early: 2 exits of 400 hung; most likely also the Ctrl-C
datagen test the one time it timed out, a maze chunk being megabytes).  A message of at
most :data:`MAX_CHUNK` file names stays under ``PIPE_BUF`` (4096 bytes), which a pipe
writes whole or not at all, so no message is ever cut (0 of 300 exits hung).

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


#: the most results one message of the pool may carry: 64 names of 32 characters pickle
#: to 2.3 KB (measured), under PIPE_BUF
MAX_CHUNK = 64


def _spooled(func: Callable, spool: Path, job: Any) -> str:
    """Run ``func(job)`` in a worker, pickle its result to a new file under ``spool`` and
    return the file's name."""
    result = func(job)
    name = uuid.uuid4().hex
    with open(spool / name, "wb") as fh:
        pickle.dump(result, fh, protocol=pickle.HIGHEST_PROTOCOL)
    return name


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
        if not 1 <= chunksize <= MAX_CHUNK:
            raise ValueError(f"chunksize={chunksize}: a worker pool sends at most {MAX_CHUNK} "
                             "results a message (hdiff/tasks/workers.py); pass a smaller one")
        names = self._pool.imap(functools.partial(_spooled, func, self.spool), jobs,
                                chunksize=chunksize)
        return (_unspooled(self.spool / name) for name in names)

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
