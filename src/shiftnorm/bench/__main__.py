"""``python -m shiftnorm.bench``, the same as ``shiftnorm-bench``."""

from shiftnorm.bench.cli import main

main()
