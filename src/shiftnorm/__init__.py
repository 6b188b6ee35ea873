"""ShiftNorm and DrQ-v2 for pixel-based control on the DeepMind Control Suite."""

import os

# Idle OpenMP threads sleep instead of spinning, unless the user chose otherwise. Set here, before
# anything imports torch (OpenMP reads it once, at start): every entry point (shiftnorm-train,
# python -m shiftnorm.train, the bench, the pipeline) imports this package first. Spinning threads
# made training 5-13x slower when two processes shared 2 cores, and PASSIVE costs nothing measurable
# alone (`shiftnorm-bench --wait-policy-check`, docs/benchmarks.md).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
