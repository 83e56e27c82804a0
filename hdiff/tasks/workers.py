"""Worker pools for dataset generation.

Forked workers ignore SIGINT, so a Ctrl-C reaches only the parent: it leaves the pool's
``with`` block, which terminates the workers at once (a pool whose workers also got the
signal printed each one's traceback and ran on for about 25 s).  Without an explicit
count a pool takes the job's fair share of the cores (:mod:`hdiff.pipeline.fair_share`).
A dataset is written beside its place and moved there when complete (:func:`staged`), so
an interrupted generation leaves nothing half-written.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from multiprocessing.pool import Pool
from pathlib import Path


def n_workers(workers: int | None) -> int:
    """``workers`` if given, else this job's fair share of the cores."""
    from hdiff.pipeline import fair_share

    return int(workers) if workers else fair_share.fair_threads()


def _init(initializer: Callable | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if initializer is not None:
        initializer(*initargs)


def worker_pool(workers: int, initializer: Callable | None = None,
                initargs: tuple = ()) -> Pool:
    """A forked ``multiprocessing`` pool of ``workers`` processes that ignore SIGINT."""
    return mp.get_context("fork").Pool(workers, _init, (initializer, initargs))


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
