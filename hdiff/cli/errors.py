"""User errors as one line on stderr (``error: ...``, exit status 2), not a traceback;
Ctrl-C as one line too (``interrupted ...``, exit status 130, the shell's 128 + SIGINT).

``HYDRA_FULL_ERROR=1`` re-raises them, so Hydra prints the full trace; so does a
multirun job, whose launcher reports each failed job itself.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager

EXIT_STATUS = 2
INTERRUPTED_STATUS = 130
READONLY = "attempt to write a readonly database"


def _user_errors() -> tuple[type[BaseException], ...]:
    from mlflow.exceptions import MlflowException
    from omegaconf.errors import OmegaConfBaseException

    return (ValueError, FileNotFoundError, FileExistsError, NotADirectoryError,
            IsADirectoryError, PermissionError, MlflowException, OmegaConfBaseException)


def one_line(err: BaseException, tracking_uri: str | None = None) -> str:
    """The message of ``err`` as one line; a read-only MLflow store names the store and fix."""
    text = str(err)
    if READONLY in text:
        from hdiff.tracking import resolve_tracking_uri

        try:
            store = resolve_tracking_uri(tracking_uri)
        except ValueError:
            store = tracking_uri
        return (f"the MLflow store {store} is read-only ({READONLY}); make the database file "
                "and its folder writable, or pass tracking_uri=<a writable store>")
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0] if lines else type(err).__name__


@contextmanager
def reported(tracking_uri: str | None = None, multirun: bool = False):
    """Turn a user error raised in the block into ``error: <one line>`` and exit 2."""
    try:
        yield
    except KeyboardInterrupt:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print("interrupted (Ctrl-C); what was saved is kept, nothing half-written",
              file=sys.stderr)
        sys.exit(INTERRUPTED_STATUS)
    except _user_errors() as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1" or multirun:
            raise
        print(f"error: {one_line(err, tracking_uri)}", file=sys.stderr)
        sys.exit(EXIT_STATUS)
