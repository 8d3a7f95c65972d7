"""`lerobot-jiti-train`: LeRobot's own `lerobot-train`, with the dataset's non-video columns read from memory.

Why: on a low-dimensional dataset (state observations, no cameras) `lerobot-train` is bound by
`DatasetReader._query_hf_dataset`, which asks the Hugging Face dataset for one column per delta-timestamp key
and sample; each such query builds a `datasets.Column` and deep-copies the dataset's features. Measured on
this project's 81 617-frame LIBERO-Elegant state dataset (diffusion, n_obs_steps 2, horizon 16, 2-core CPU):
3.7 ms per sample, i.e. 240 ms of loading per 64-sample batch against 61 ms for the model's forward and
backward pass. Reading the same rows from a tensor per column, built once per process, takes 0.26 ms.

What changes: only where those rows come from. Items are bit-identical to LeRobot's (the tests compare
every key of sampled items), videos are decoded by LeRobot as before, every `lerobot-train` option, the
checkpoints, `--resume` and the logs are LeRobot's. The columns cost `frames x (sum of the queried feature
sizes) x 4` bytes per data-loader process (81 617 x 60 floats = 20 MB here). Nothing is patched unless this
command runs: importing the plugin leaves LeRobot untouched.
"""

from __future__ import annotations

import logging
from typing import Any

import torch
from lerobot.datasets.dataset_reader import DatasetReader

logger = logging.getLogger(__name__)

_COLUMNS_ATTRIBUTE = "_lerobot_jiti_columns"


class InMemoryColumnsReader(DatasetReader):
    """LeRobot's `DatasetReader` whose delta-timestamp queries read in-memory column tensors.

    A module-level subclass (not a patched method) so that a dataset pickled into `spawn` data-loader
    workers, LeRobot's default, keeps this behaviour there: unpickling imports this module.
    """

    def _column(self, key: str) -> torch.Tensor | None:
        """The whole column `key` as one tensor (rows in the hf_dataset's order), built on first use; None
        (remembered, so it is tried once) for a column that cannot be stacked into one tensor (e.g. strings)."""
        columns: dict[str, torch.Tensor | None] = self.__dict__.setdefault(_COLUMNS_ATTRIBUTE, {})
        if key not in columns:
            try:
                columns[key] = torch.stack(list(self.hf_dataset[key]))
            except (TypeError, RuntimeError):
                columns[key] = None
                logger.debug("column %s cannot be held as one tensor: LeRobot's query reads it", key)
        return columns[key]

    def _query_hf_dataset(self, query_indices: dict[str, list[int]]) -> dict[str, Any]:
        """The rows LeRobot's query returns, read from the column tensors.

        Video keys are skipped as LeRobot skips them; a column that cannot be stacked into one tensor is read
        by LeRobot's own query.
        """
        result: dict[str, Any] = {}
        for key, absolute in query_indices.items():
            if key in self._meta.video_keys:
                continue
            column = self._column(key)
            if column is None:
                result.update(super()._query_hf_dataset({key: absolute}))
                continue
            relative = absolute if self._absolute_to_relative_idx is None else [
                self._absolute_to_relative_idx[index] for index in absolute
            ]
            result[key] = column[relative]
        return result


def read_from_memory(reader: DatasetReader) -> None:
    """Turn one LeRobot `DatasetReader` (already built) into an `InMemoryColumnsReader`."""
    reader.__class__ = InMemoryColumnsReader


_original_init = DatasetReader.__init__


def _init_in_memory(self: DatasetReader, *args: Any, **kwargs: Any) -> None:
    _original_init(self, *args, **kwargs)
    if type(self) is DatasetReader:
        read_from_memory(self)


def install() -> None:
    """Make every `DatasetReader` created from now on in this process an `InMemoryColumnsReader`."""
    DatasetReader.__init__ = _init_in_memory  # type: ignore[method-assign]


def main() -> None:
    """Run `lerobot-train` (same arguments, see `lerobot-train --help`) with in-memory column reads."""
    from lerobot.scripts.lerobot_train import main as lerobot_train_main
    from lerobot.utils.utils import init_logging

    install()
    init_logging()  # LeRobot's own setup (lerobot-train repeats it, replacing the handlers)
    logger.info("lerobot-jiti-train: lerobot-train with the dataset's table columns read from memory")
    lerobot_train_main()


if __name__ == "__main__":
    main()
