"""The DVC side of the paper grid: ``shiftnorm-pipeline`` (``cli``) and the grid of runs (``grid``)."""
