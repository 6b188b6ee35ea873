"""What every measurement shares: clocks that wait for the GPU, ratios to a baseline, one-line errors."""

from __future__ import annotations

from typing import Any

import torch


def sync() -> None:
    """Wait for queued CUDA work, so that a wall-clock reading covers it (nothing to wait for on CPU)."""
    if torch.cuda.is_available():
        torch.cuda.synchronize()


def with_ratios(
    rows: list[dict[str, Any]], key: str, baseline: float | None, ratio_key: str = "ratio"
) -> None:
    """row[ratio_key] = row[key] / baseline wherever both exist (None otherwise)."""
    for row in rows:
        value = row.get(key)
        row[ratio_key] = value / baseline if value is not None and baseline else None


def short_error(exc: BaseException) -> str:
    """A failed mode's status: the exception's class and first line, short enough for a table row."""
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return f"failed: {exc.__class__.__name__}: {lines[0] if lines else ''}"[:300]
