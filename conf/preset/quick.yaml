# @package _global_
# `make train` (`shiftnorm-train preset=quick`): a smoke run of about 1.5 minutes on 2 CPU cores
# (96 s measured, docs/benchmarks.md): the real env and pixels (84x84, every rendering effect), the
# real DrQ-v2 networks and 250 real updates, an evaluation at frames 0 and 2000, an MLflow run.
# Not a paper setting: 2000 frames, 1000 seed frames, batch 32, 1 evaluation episode. Nothing
# learned here is comparable to Table 2.
task:
  num_train_frames: 2000
agent:
  replay:
    batch_size: 32
  loop:
    num_seed_frames: 1000
eval_every_frames: 2000
num_eval_episodes: 1
log_every_frames: 500
checkpoint:
  every_frames: 0  # only on a stop signal
