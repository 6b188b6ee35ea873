# @package _global_
# A few-minute CPU smoke run (`shiftnorm-train preset=quick`): real env, real DrQ-v2 networks, but a
# 6k-frame budget and batch 64. Not a paper setting: nothing learned here is comparable to Table 2.
task:
  num_train_frames: 6000
agent:
  replay:
    batch_size: 64
eval_every_frames: 2000
num_eval_episodes: 2
log_every_frames: 500
checkpoint:
  every_frames: 0  # only on a stop signal (the default 100k would never trigger in 6k frames)
