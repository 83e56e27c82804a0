"""Dataset folders appear whole or not at all; worker pools take the fair share."""

from __future__ import annotations

import pytest

from hdiff.pipeline import fair_share
from hdiff.tasks.workers import n_workers, staged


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
