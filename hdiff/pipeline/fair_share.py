"""A fair share of the CPU cores for every hdiff job on one machine.

Two jobs that each run an OpenMP pool as wide as the machine spin against each other:
on this 2-core machine one ``cpu`` UNet training step took 46 ms alone and about 5 s in
each of two jobs side by side (``hdiff-bench contention`` measures it through the real
training loop).  A passive OpenMP wait policy avoids the collapse but doubles a lone
job's step (92 ms), and one thread costs a lone job a third (63 ms); so the pool is
sized to the jobs that are running, and resized while they come and go:

- every hdiff process that computes (a CLI's task, the demo, a benchmark, the test
  session) :func:`register` s itself: a file in :data:`JOBS_DIR` it holds an exclusive
  lock on for its lifetime, so a crashed job never counts;
- a job whose threads the user did not fix (``threads=``, ``$OMP_NUM_THREADS``) runs
  ``max(1, cores // live jobs)`` torch threads (:func:`apply`); the training callback
  ``FairShare`` re-checks it, so a job that ran alone narrows its pool within seconds
  of a second job starting and widens it when that job ends;
- a job that waits (on another job's lock, on a subprocess) leaves the count while it
  waits (:func:`idle`), so a sweep job queued behind a shared upper level does not
  halve the one that trains it.

Parallel launchers need nothing more: their jobs register as they start, so n jobs on
c cores get c // n threads each.
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

#: where live jobs hold their lock files (``$HDIFF_JOBS_DIR`` overrides it)
JOBS_DIR = Path(os.environ.get("HDIFF_JOBS_DIR") or Path(tempfile.gettempdir()) / "hdiff-jobs")
#: seconds between two re-checks of the job count during training
RECHECK_S = 3.0

_held = None   # this process's open, locked job file


def _mine() -> bool:
    """Whether this process holds a job file (a forked child inherits the parent's)."""
    return _held is not None and _held["pid"] == os.getpid()


def register() -> None:
    """Count this process as a live job (idempotent; released when the process exits)."""
    global _held
    if _mine():
        return
    JOBS_DIR.mkdir(parents=True, exist_ok=True)
    final = JOBS_DIR / f"{os.getpid()}.job"
    tmp = JOBS_DIR / f".{os.getpid()}.new"
    fh = open(tmp, "w")
    fcntl.flock(fh, fcntl.LOCK_EX)   # locked before it is visible: never taken for stale
    fh.write(" ".join(sys.argv)[:500])
    fh.flush()
    tmp.replace(final)
    _held = {"pid": os.getpid(), "file": fh, "path": final}


def unregister() -> None:
    """Stop counting this process (see :func:`idle`)."""
    global _held
    if not _mine():
        _held = None
        return
    _held["path"].unlink(missing_ok=True)
    _held["file"].close()
    _held = None


@contextmanager
def idle():
    """Leave the job count while the block waits (on a lock, a subprocess)."""
    was = _mine()
    unregister()
    try:
        yield
    finally:
        if was:
            register()


def live_jobs() -> int:
    """The hdiff jobs alive on this machine (this one included, if registered); the files
    of dead ones are removed on the way."""
    if not JOBS_DIR.is_dir():
        return 0
    count = 0
    for path in JOBS_DIR.glob("*.job"):
        if _held is not None and path == _held["path"]:
            count += 1
            continue
        try:
            with open(path) as fh:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    count += 1
                    continue
                path.unlink(missing_ok=True)   # nobody holds it: its job has ended
        except FileNotFoundError:
            continue
    return count


def cores() -> int:
    """The cores this process may run on (a SLURM or taskset allocation included)."""
    return len(os.sched_getaffinity(0))


def fair_threads() -> int:
    """``max(1, cores // live jobs)``."""
    return max(1, cores() // max(1, live_jobs()))


def fixed_threads(threads: int | None = None) -> int | None:
    """The user's own thread count: ``threads=`` first, then ``$OMP_NUM_THREADS``."""
    if threads:
        return int(threads)
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(env) if env.isdigit() and int(env) > 0 else None


def torch_threads() -> int:
    import torch

    return torch.get_num_threads()


def resize(n: int | None = None) -> int:
    """Set torch's intra-op threads to ``n`` (default: the fair share) if they differ."""
    import torch

    n = n or fair_threads()
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


def apply(threads: int | None = None) -> int:
    """Register this job and set torch's threads: the user's count, else the fair share."""
    register()
    return resize(fixed_threads(threads))

