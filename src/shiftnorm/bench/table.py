"""The one table printer of the bench's console report."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from tabulate import tabulate


def print_table(
    headers: Sequence[str],
    rows: Sequence[Sequence[Any]],
    formats: Sequence[str],
    not_measured: Sequence[tuple[Sequence[str], str]] = (),
) -> None:
    """``rows`` under ``headers``, each column's numbers in its ``formats`` spec; None prints as "-".

    ``not_measured`` lists the rows without figures (their key cells and why) below the table: a
    status such as an error message inside the table would stretch a figure column to its width.
    """
    print(tabulate(rows, headers=list(headers), floatfmt=list(formats), missingval="-"))
    for keys, status in not_measured:
        print(f"{' '.join(keys)}: {status}")
