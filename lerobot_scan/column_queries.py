"""LeRobot's fix of its delta queries (huggingface/lerobot#4314, after 0.6.1), for the LeRobot we run.

A training sample of a window policy reads W + 1 frames of every image key and W of ``action``
(``delta_timestamps``). LeRobot 0.6.1 reads each key's rows as ``hf_dataset[key][rows]``; since
``datasets`` 4.4 a custom format (LeRobot always sets ``hf_transform_to_torch``) turns that into
``hf_dataset[rows]``, which decodes every column of those rows: an image dataset decodes every camera's PNG
once per queried key, 162 PNGs for a sample of the image recipe (3 cameras, 6 delta keys, 9 rows) where 30
are needed. The fix reads each key through a cached ``select_columns`` view (a zero-copy projection that
keeps the column-wise transform): the same tensors at a fifth of the cost (``benchmarks/dataset_queries.py``).

:func:`install` (from the plugin's import and :mod:`lerobot_scan.training`) adds the fix to LeRobot's
``DatasetReader`` only where it lacks it; the methods below are upstream's, unchanged in behaviour.
``lerobot-train`` loads batches in *spawned* worker processes (its default context), fresh interpreters
that never import the plugin: a patched reader therefore pickles through :func:`_rebuild`, whose import in
the worker installs the fix there too.
"""

from __future__ import annotations

import datasets
import torch
from lerobot.datasets.dataset_reader import DatasetReader


def _column_view(self: DatasetReader, key: str) -> datasets.Dataset:
    """A cached single-column view of ``hf_dataset`` (rebuilt if ``hf_dataset`` was reloaded)."""
    if getattr(self, "_column_views_source", None) is not self.hf_dataset:
        self._column_views = {}
        self._column_views_source = self.hf_dataset
    if key not in self._column_views:
        self._column_views[key] = self.hf_dataset.select_columns(key)
    return self._column_views[key]


def _relative(self: DatasetReader, indices: list[int]) -> list[int]:
    """Rows of ``hf_dataset`` (an episode-filtered dataset holds a subset) of absolute frame indices."""
    mapping = self._absolute_to_relative_idx
    return indices if mapping is None else [mapping[i] for i in indices]


def _get_query_timestamps(
    self: DatasetReader, current_ts: float, query_indices: dict[str, list[int]] | None = None
) -> dict[str, list[float]]:
    query_timestamps = {}
    for key in self._meta.video_keys:
        if query_indices is not None and key in query_indices:
            rows = _relative(self, query_indices[key])
            query_timestamps[key] = torch.stack(_column_view(self, "timestamp")[rows]["timestamp"]).tolist()
        else:
            query_timestamps[key] = [current_ts]
    return query_timestamps


def _query_hf_dataset(self: DatasetReader, query_indices: dict[str, list[int]]) -> dict:
    """Query dataset for indices across keys, skipping video keys."""
    return {
        key: torch.stack(_column_view(self, key)[_relative(self, q_idx)][key])
        for key, q_idx in query_indices.items()
        if key not in self._meta.video_keys
    }


def _reduce_ex(self: DatasetReader, protocol: int) -> tuple:
    state = dict(self.__dict__)
    state.pop("_column_views", None)  # rebuilt on first use
    state.pop("_column_views_source", None)
    return _rebuild, (type(self), state)


def _rebuild(cls: type, state: dict) -> DatasetReader:
    """Unpickle a reader, with the fix installed in this process first (a spawned loader worker)."""
    install()
    reader = cls.__new__(cls)
    reader.__dict__.update(state)
    return reader


# LeRobot's own methods, kept for install(False); a LeRobot with upstream's fix needs nothing of this module.
_LEROBOT = {name: DatasetReader.__dict__[name] for name in ("_get_query_timestamps", "_query_hf_dataset")}
_NATIVE = hasattr(DatasetReader, "_column_view")


def install(column_views: bool = True) -> None:
    """Give LeRobot's ``DatasetReader`` the column-wise delta queries unless it has them (idempotent);
    ``install(False)`` puts LeRobot's own back (the benchmark and the tests compare the two)."""
    if _NATIVE:
        return
    fixed = {"_get_query_timestamps": _get_query_timestamps, "_query_hf_dataset": _query_hf_dataset}
    for name, method in (fixed if column_views else _LEROBOT).items():
        setattr(DatasetReader, name, method)
    if column_views:
        DatasetReader._column_view = _column_view
        DatasetReader.__reduce_ex__ = _reduce_ex
    else:
        for name in ("_column_view", "__reduce_ex__"):
            if name in DatasetReader.__dict__:
                delattr(DatasetReader, name)


__all__ = ["install"]
