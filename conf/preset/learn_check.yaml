# @package _global_
# The learning check's runs (`shiftnorm-learn-check`, docs/learning-check.md): a budget that 2 CPU
# cores finish in minutes, with the paper's networks and update. NOT a paper setting; its deviations:
# batch 32 (Table 3: 256), 2000 seed frames (Table 3: 4000; with num_expl_steps 1000 for the
# learners, set in conf/learn_check.yaml), shadows off (other pixels), bf16 autocast and
# channels-last (the fast CPU mode), 3 evaluation episodes every 2000 frames (F.1: 10 every 20k).
task:
  num_train_frames: 10000
agent:
  replay:
    batch_size: 32
  loop:
    num_seed_frames: 2000
env:
  render:
    shadows: false
trainer:
  precision: bf16-mixed
perf:
  channels_last: true
eval_every_frames: 2000
num_eval_episodes: 3
log_every_frames: 1000
checkpoint:
  every_frames: 0
