"""shiftnorm.runtime.memory: freed tensors stay in the heap (no page faults on reuse), unless one opts out."""

from __future__ import annotations

import json
import os
import subprocess
import sys

# An update-like loop: two 64 MiB temporaries made and freed per round. Report each round's page
# faults (32768 when both are fresh mappings) and what shiftnorm.runtime.memory did.
FRESH_PAGES_PER_ROUND = 2 * 64 * 1024 * 1024 // 4096  # two 64 MiB temporaries in 4 KiB pages
PROBE = """
import json, resource
import shiftnorm, torch
x = torch.ones(16 * 1024 * 1024)
faults = []
for _ in range(16):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    y = (x * 2) + 1
    del y
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(json.dumps({"faults": faults, "malloc": shiftnorm.MALLOC}))
"""


def probe(**env: str) -> dict:
    clean = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("MALLOC_", "GLIBC_TUNABLES", "SHIFTNORM_MALLOC"))
    }
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env={**clean, **env}, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_shiftnorm_keeps_freed_tensors_mapped() -> None:
    kept = probe()
    assert kept["malloc"] == "heap kept (mmap off, trim off)"
    # the heap grows for the first rounds, then the freed blocks are mostly reused (how soon depends
    # on what else sits in the heap: seen settling after 1-5 rounds); glibc's default maps both
    # temporaries afresh every round
    assert sum(kept["faults"][1:]) < 0.5 * FRESH_PAGES_PER_ROUND * 15, kept  # measured 0.13-0.23 of it


def test_a_users_malloc_setting_and_the_opt_out_are_respected() -> None:
    user = probe(MALLOC_MMAP_MAX_="65536")
    assert user["malloc"] == "default (the user set MALLOC_MMAP_MAX_)"
    assert min(user["faults"][1:]) > 0.9 * FRESH_PAGES_PER_ROUND, user  # every 64 MiB block mapped afresh
    tunable = probe(GLIBC_TUNABLES="glibc.malloc.mmap_max=65536")
    assert tunable["malloc"] == "default (the user set GLIBC_TUNABLES)"
    opted_out = probe(SHIFTNORM_MALLOC="default")
    assert opted_out["malloc"] == "default (SHIFTNORM_MALLOC=default)"
    assert min(opted_out["faults"][1:]) > 0.9 * FRESH_PAGES_PER_ROUND, opted_out
