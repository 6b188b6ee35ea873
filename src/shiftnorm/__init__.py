"""ShiftNorm and DrQ-v2 for pixel-based control on the DeepMind Control Suite."""

import os

# Idle OpenMP threads sleep instead of spinning, unless the user chose otherwise. Set here, before
# anything imports torch (OpenMP reads it once, at start): every entry point (shiftnorm-train,
# python -m shiftnorm.train, the bench, the pipeline) imports this package first. Spinning threads
# cost 2-4x in end-to-end frames/s when two processes shared 2 cores; alone, PASSIVE was within the
# machine's noise end to end (`shiftnorm-bench --wait-policy-check`, docs/benchmarks.md).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
