# The reproduction pipeline's config. DVC composes it (hydra enabled in .dvc/config) into the
# top-level params.yaml, which dvc.yaml reads: `dvc exp run -S profile=paper` switches the grid.
# `dvc repro` does not compose: after editing conf/profile/*, run `make params` (or `dvc exp run`).
# Each training run composes conf/config.yaml for its agent/task/seed and then applies
# profile.train on top; the agent and task configs are stage dependencies as files.
defaults:
  - profile: smoke
  - _self_
