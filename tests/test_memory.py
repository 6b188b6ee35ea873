"""shiftnorm.runtime.memory: freed tensors stay in the heap (no fresh mapping on reuse), unless one opts out.

Measured in bytes, with glibc's own accounting (mallinfo2): how much memory sits in mmap-ed blocks
while an update-like loop's temporaries are alive, and how much the heap still holds after they are
freed. Page-fault counts were used before; they assume 4 KiB pages, which transparent huge pages break.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

MIB = 1024 * 1024
# An update-like loop: x (64 MiB) stays; each round makes two 64 MiB temporaries (x * 2, then y) and
# frees them. Reported per round: bytes in mmap-ed blocks while y is alive (glibc maps every block
# above its mmap threshold, <= 32 MiB, afresh, and unmaps it on free), and the heap's size after
# y is freed (glibc trims a free top of the heap back to the system unless trimming is off).
PROBE = """
import ctypes, json
import shiftnorm, torch

class MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks",
        "keepcost")]

mallinfo2 = ctypes.CDLL(None).mallinfo2
mallinfo2.restype = MallInfo2
x = torch.ones(16 * 1024 * 1024)
mapped, heap_after_free = [], []
for _ in range(8):
    y = (x * 2) + 1
    mapped.append(mallinfo2().hblkhd)
    del y
    heap_after_free.append(mallinfo2().arena)
print(json.dumps({"mapped": mapped, "heap_after_free": heap_after_free, "malloc": shiftnorm.MALLOC}))
"""


def probe(**env: str) -> dict:
    clean = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("MALLOC_", "GLIBC_TUNABLES", "SHIFTNORM_MALLOC"))
    }
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env={**clean, **env}, capture_output=True, text=True, check=False
    )
    if "mallinfo2" in out.stderr and "undefined symbol" in out.stderr:
        pytest.skip("no glibc >= 2.33 here (mallinfo2): shiftnorm.runtime.memory is glibc-only anyway")
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_shiftnorm_keeps_freed_tensors_in_the_heap() -> None:
    kept = probe()
    assert kept["malloc"] == "heap kept (mmap off, trim off)"
    assert max(kept["mapped"]) < 1 * MIB, kept  # nothing of x, y or the temporary is a fresh mapping
    # the freed y and temporary stay in the heap, to be reused by the next round
    assert min(kept["heap_after_free"]) >= 3 * 64 * MIB, kept


def test_a_users_malloc_setting_and_the_opt_out_are_respected() -> None:
    for env, said in [
        ({"MALLOC_MMAP_MAX_": "65536"}, "default (the user set MALLOC_MMAP_MAX_)"),
        ({"GLIBC_TUNABLES": "glibc.malloc.mmap_max=65536"}, "default (the user set GLIBC_TUNABLES)"),
        ({"SHIFTNORM_MALLOC": "default"}, "default (SHIFTNORM_MALLOC=default)"),
    ]:
        default = probe(**env)
        assert default["malloc"] == said
        # x and y are both mmap-ed blocks while y is alive: the 64 MiB y is mapped afresh every round
        assert min(default["mapped"]) >= 2 * 64 * MIB, (env, default)
