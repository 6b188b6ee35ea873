"""Keep freed memory in the process: glibc's malloc otherwise maps every block over 32 MiB afresh.

An update allocates and frees tensors of 30-130 MB (a batch of K*B feature maps) dozens of times.
glibc serves each block above its mmap threshold (at most 32 MiB) with a fresh mmap and unmaps it on
free, so every such tensor is zero-filled by the kernel page by page on first touch: measured here,
that made a channel variance over a 110 MB tensor 2.5x slower and a whole update 1.7x slower
(docs/benchmarks.md, "Two things found and removed"). With mmap off and trimming off, freed
blocks stay in the heap and are reused. It changes where tensors live, never what is computed.
jemalloc or tcmalloc (the PyTorch CPU tuning guide's advice) do the same job for users who preload
them.
"""

from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD = -1  # mallopt(3): -1 disables trimming completely
M_MMAP_MAX = -4  # mallopt(3): 0 disables mmap for large allocations
# A user who tunes malloc keeps their setting (glibc reads these when the process starts).
USER_MALLOC_SETTINGS = ("MALLOC_MMAP_MAX_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_")
OPT_OUT = "SHIFTNORM_MALLOC"  # "default": leave malloc as the C library configured it


def keep_freed_memory() -> str:
    """Turn off mmap and trimming in glibc's malloc, unless the user configured malloc; says what it did."""
    if os.environ.get(OPT_OUT) == "default":
        return f"default ({OPT_OUT}=default)"
    user = [k for k in USER_MALLOC_SETTINGS if k in os.environ]
    if "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""):
        user.append("GLIBC_TUNABLES")
    if user:
        return f"default (the user set {', '.join(user)})"
    if not sys.platform.startswith("linux"):
        return "default (not Linux)"
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library Python itself runs on; no lookup subprocess
    except (OSError, AttributeError):  # musl and others have no mallopt
        return "default (no glibc mallopt)"
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    if mallopt(M_MMAP_MAX, 0) != 1 or mallopt(M_TRIM_THRESHOLD, -1) != 1:
        return "default (mallopt refused)"
    return "heap kept (mmap off, trim off)"
