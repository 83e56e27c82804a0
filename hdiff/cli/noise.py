"""Third-party noise the CLIs filter, each by its message or logger, nothing wholesale.

- gymnasium-robotics prints a notice about the Adroit environments (unused here) on import;
- minari warns that ``eval_env`` and ``env_spec`` are None when a dataset is written from
  buffers (as ``hdiff-datagen`` does on purpose);
- Lightning logs a tip about its ``litlogger`` and triggers torch's ``LeafSpec``
  deprecation, and its ``lightning`` logger has a handler of its own while also
  propagating to the root logger that Hydra configures: every line came twice;
- MLflow logs a failed database statement with its traceback before it raises the error,
  which the CLIs then report in one line (:mod:`hdiff.cli.errors`).
"""

from __future__ import annotations

import logging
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


def quiet_third_party() -> None:
    """Install the filters; call before the third-party packages are imported."""
    _drop_adroit_notice()
    for message in MINARI:
        warnings.filterwarnings("ignore", message=message, category=UserWarning,
                                module="minari")
    warnings.filterwarnings("ignore", message=LEAFSPEC, category=FutureWarning)
    logging.getLogger("lightning").propagate = False  # its own handler prints each line once
    logging.getLogger("lightning.pytorch.utilities.rank_zero").addFilter(
        lambda record: LITLOGGER not in record.getMessage())
    logging.getLogger("mlflow.store.db.utils").addFilter(
        lambda record: not record.getMessage().startswith(MLFLOW_DB_ERROR))
