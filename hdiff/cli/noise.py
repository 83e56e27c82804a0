"""Third-party noise the CLIs filter, each by its message or logger, nothing wholesale.

- gymnasium-robotics prints a notice about the Adroit environments (unused here) on import;
- minari warns that ``eval_env`` and ``env_spec`` are None when a dataset is written from
  buffers (as ``hdiff-datagen`` does on purpose);
- Lightning logs a tip about its ``litlogger`` and triggers torch's ``LeafSpec``
  deprecation, and its ``lightning`` logger has a handler of its own while also
  propagating to the root logger that Hydra configures: every line came twice;
- pybullet's C module prints its build time on import: it is imported once here with
  file descriptors 1 and 2 pointed at /dev/null for that import only;
- MLflow logs a failed database statement with its traceback before it raises the error,
  which the CLIs then report in one line (:mod:`hdiff.cli.errors`).
"""

from __future__ import annotations

import ctypes
import importlib
import logging
import os
import sys
import warnings

ADROIT = "Adroit"
MINARI = (r"`eval_env` is set to None", r"env_spec is None")
LEAFSPEC = r"`isinstance\(treespec, LeafSpec\)` is deprecated"
LITLOGGER = "litlogger"
MLFLOW_DB_ERROR = "SQLAlchemy database error"


def _drop_adroit_notice() -> None:
    try:
        from farama_notifications import notifications
    except ImportError:
        return
    versions = notifications.get("gymnasium_robotics", {})
    for version in [v for v, text in versions.items() if ADROIT in text]:
        del versions[version]


def _flush_c_streams() -> None:
    libc = ctypes.CDLL(None)
    for names in (("stdout", "stderr"), ("__stdoutp", "__stderrp")):      # glibc; macOS
        try:
            for name in names:
                libc.fflush(ctypes.c_void_p.in_dll(libc, name))
            return
        except ValueError:
            continue


def _import_pybullet_silently() -> None:
    """Import pybullet with file descriptors 1 and 2 on /dev/null (its C module writes the
    build-time line there, and C stdio holds it while they are pipes)."""
    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    null = os.open(os.devnull, os.O_WRONLY)
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        for fd in saved:
            os.dup2(null, fd)
        importlib.import_module("pybullet")
    except ImportError:
        pass
    finally:
        _flush_c_streams()
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


def quiet_third_party() -> None:
    """Install the filters; call before the third-party packages are imported."""
    _drop_adroit_notice()
    _import_pybullet_silently()
    for message in MINARI:
        warnings.filterwarnings("ignore", message=message, category=UserWarning,
                                module="minari")
    warnings.filterwarnings("ignore", message=LEAFSPEC, category=FutureWarning)
    logging.getLogger("lightning").propagate = False  # its own handler prints each line once
    logging.getLogger("lightning.pytorch.utilities.rank_zero").addFilter(
        lambda record: LITLOGGER not in record.getMessage())
    logging.getLogger("mlflow.store.db.utils").addFilter(
        lambda record: not record.getMessage().startswith(MLFLOW_DB_ERROR))
