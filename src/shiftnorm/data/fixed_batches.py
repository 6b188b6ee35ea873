"""A fixed list of batches as a one-pass dataset, so Lightning can fit an agent without env or replay.

The benchmark times updates on it and the tests run real updates on synthetic batches with it; one
class for both keeps what they feed the agent the same.
"""

from __future__ import annotations

from collections.abc import Iterator

from torch.utils.data import IterableDataset

from shiftnorm.data.batch import Batch


class FixedBatches(IterableDataset):
    """Yields ``batches`` in order, once per epoch; load it with ``DataLoader(..., batch_size=None)``."""

    def __init__(self, batches: list[Batch]) -> None:
        super().__init__()
        self.batches = batches

    def __iter__(self) -> Iterator[Batch]:
        yield from self.batches
