"""Session-wide settings of the suite.

- The test session is an hdiff job like any other: it takes its fair share of the cores
  (:mod:`hdiff.pipeline.fair_share`), so a suite beside a training job, or the CLIs the
  suite starts, never oversubscribe the machine; it leaves the count while it waits for a
  CLI it started (``tests/cli/conftest.py``).
- ``slow``: the end-to-end modules below (real CLI subprocesses, sweeps, trained
  models); ``make test-fast`` (``pytest -m "not slow"``) leaves them out, ``make test``
  runs everything.
"""

from pathlib import Path

import pytest

from hdiff.pipeline import fair_share

SLOW_MODULES = {
    "tests/cli/test_contract.py", "tests/cli/test_ddp.py", "tests/cli/test_determinism.py",
    "tests/cli/test_integrity.py", "tests/cli/test_interrupt.py",
    "tests/cli/test_reevaluation.py", "tests/cli/test_user_errors.py",
    "tests/planners/test_pipeline_kuka.py", "tests/planners/test_pipeline_kuka_tower.py",
    "tests/sweeps/test_sweeps.py",
}
ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "slow: end-to-end, left out by make test-fast")
    fair_share.apply()


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        if Path(item.fspath).resolve().relative_to(ROOT).as_posix() in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)


def pytest_runtest_setup(item) -> None:
    fair_share.resize(fair_share.fixed_threads())
