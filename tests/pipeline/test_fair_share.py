"""The fair share of the cores: live jobs counted by their locks, dead ones dropped, the
pool resized while jobs come and go."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from hdiff.pipeline import fair_share
from hdiff.pipeline.callbacks import FairShare

HOLDER = ("import sys, time; from hdiff.pipeline import fair_share; fair_share.register(); "
          "print('registered', flush=True); time.sleep(60)")


@pytest.fixture
def jobs_dir(tmp_path, monkeypatch):
    """An empty registry of jobs for this test; the session's own entry is restored."""
    threads = torch.get_num_threads()
    fair_share.unregister()
    monkeypatch.setattr(fair_share, "JOBS_DIR", tmp_path)
    yield tmp_path
    fair_share.unregister()
    monkeypatch.undo()
    fair_share.apply()
    torch.set_num_threads(threads)


def _holder(jobs_dir) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "HDIFF_JOBS_DIR": str(jobs_dir)})
    assert proc.stdout.readline().strip() == "registered"
    return proc


def test_jobs_are_counted_while_alive_and_dropped_when_dead(jobs_dir):
    assert fair_share.live_jobs() == 0
    fair_share.register()
    fair_share.register()                                    # idempotent
    assert fair_share.live_jobs() == 1
    other = _holder(jobs_dir)
    assert fair_share.live_jobs() == 2
    assert fair_share.fair_threads() == max(1, fair_share.cores() // 2)
    with fair_share.idle():                                  # waiting: not counted
        assert fair_share.live_jobs() == 1
    assert fair_share.live_jobs() == 2
    other.send_signal(signal.SIGKILL)                        # no clean-up of its own
    other.wait()
    assert fair_share.live_jobs() == 1
    assert [p.name for p in jobs_dir.glob("*.job")] == [f"{os.getpid()}.job"]


def test_the_training_callback_narrows_and_widens_the_pool(jobs_dir):
    fair_share.register()
    fair_share.resize()
    alone = torch.get_num_threads()
    assert alone == fair_share.cores()
    callback = FairShare(recheck_s=0.0)
    other = _holder(jobs_dir)
    callback.on_train_batch_start()
    assert torch.get_num_threads() == max(1, fair_share.cores() // 2)
    other.terminate()
    other.wait()
    time.sleep(0.1)
    callback.on_train_batch_start()
    assert torch.get_num_threads() == alone


def test_the_users_thread_count_wins(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert fair_share.fixed_threads(None) is None
    assert fair_share.fixed_threads(3) == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert fair_share.fixed_threads(None) == 1
    assert fair_share.fixed_threads(2) == 2


LOCK_HOLDER = ("import sys, time; from pathlib import Path; "
               "from hdiff.pipeline.sweep import exclusive\n"
               "with exclusive(Path(sys.argv[1]), 'k', 'the test lock'):\n"
               "    print('holding', flush=True); time.sleep(3)")


def test_a_job_waiting_on_a_lock_says_for_what_and_who_holds_it(jobs_dir, capsys):
    from hdiff.pipeline.sweep import exclusive

    holder = subprocess.Popen([sys.executable, "-c", LOCK_HOLDER, str(jobs_dir / "locks")],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "holding"
    fair_share.register()
    with exclusive(jobs_dir / "locks", "k", "the test lock", every_s=1.0):
        out = capsys.readouterr().out
        assert fair_share.live_jobs() == 1
    holder.wait()
    assert f"waiting 0 s for the test lock: {jobs_dir / 'locks' / 'k.lock'} is held by pid " \
           f"{holder.pid}" in out
    assert "waiting 1 s for the test lock" in out and "got the test lock after" in out


def test_progress_lines_give_step_rate_eta_and_threads():
    from hdiff.pipeline.callbacks import LogProgress

    progress = LogProgress("lower maze2d_umaze/hgpmp s0", every_s=20.0)
    progress._t0, progress._step0 = 100.0, 200
    line = progress.status(1200, 3000, 120.0)                  # 1000 steps in 20 s
    assert line.startswith("step 1200/3000 (40%), 50.0 steps/s, ETA 36 s, ")
    assert line.endswith(f"{torch.get_num_threads()} torch threads")
