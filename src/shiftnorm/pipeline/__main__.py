"""``python -m shiftnorm.pipeline``: the same as ``shiftnorm-pipeline``."""

from shiftnorm.pipeline.cli import main

main()
