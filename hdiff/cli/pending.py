"""Console scripts whose work arrives with a later issue: they print ``--help`` and say so."""

from __future__ import annotations

import argparse
import sys


def _pending(prog: str, summary: str, issue: int) -> None:
    parser = argparse.ArgumentParser(prog=prog, description=f"{summary} Arrives with issue "
                                     f"#{issue}; until then the command only prints this help.")
    parser.parse_known_args()
    sys.exit(f"{prog} is not available yet: it arrives with issue #{issue}.")


def report() -> None:
    _pending("hdiff-report", "Turn MLflow sweep runs into the paper's tables and figures.", 6)

