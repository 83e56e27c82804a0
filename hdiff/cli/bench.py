"""usage: hdiff-bench NAME [args] -- run benchmarks/NAME.py (``hdiff-bench --list`` lists them).

A benchmark is an hdiff job like the others: it takes its fair share of the cores
(:mod:`hdiff.pipeline.fair_share`) unless it sets its own threads."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

from hdiff.cli.errors import reported
from hdiff.cli.noise import quiet_third_party
from hdiff.pipeline import fair_share

BENCH_DIR = Path(__file__).resolve().parents[2] / "benchmarks"


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    quiet_third_party()
    names = sorted(p.stem for p in BENCH_DIR.glob("*.py"))
    if not argv or argv[0] in {"-h", "--help", "--list"}:
        print(__doc__.strip())
        print("benchmarks: " + ", ".join(names))
        return
    name, rest = argv[0], argv[1:]
    if name not in names:
        sys.exit(f"unknown benchmark {name!r}; choose one of: {', '.join(names)}")
    fair_share.apply()
    sys.argv = [str(BENCH_DIR / f"{name}.py"), *rest]
    with reported():   # a user error or Ctrl-C: one line (exit 2 or 130)
        runpy.run_path(sys.argv[0], run_name="__main__")


if __name__ == "__main__":
    main()
