"""What a run costs on this machine (``shiftnorm-bench``): env, replay, update and end-to-end figures."""
