"""ShiftNorm and DrQ-v2 for pixel-based control on the DeepMind Control Suite."""

import os

from shiftnorm.runtime import memory

# Idle OpenMP threads sleep instead of spinning, unless the user chose otherwise. Set here, before
# anything imports torch (OpenMP reads it once, at start): every entry point (shiftnorm-train,
# python -m shiftnorm.train, the bench, the pipeline) imports this package first. Spinning threads
# cost 2-4x in end-to-end frames/s when two processes shared 2 cores; alone, PASSIVE was within the
# machine's noise end to end (`shiftnorm-bench --wait-policy-check`, docs/benchmarks.md).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# Freed tensors stay in the heap for the next update instead of being unmapped (shiftnorm.runtime.memory).
MALLOC = memory.keep_freed_memory()

__version__ = "0.1.0"
