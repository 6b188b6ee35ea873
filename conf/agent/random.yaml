# The uniform random policy (`agent=random`): no updates, every action uniform on [-1, 1]. It runs
# through the same loop as the learning agents, so its evaluation returns are the learning check's
# baseline, measured by the same command on the same task and seed. It learns nothing from its
# replay: the stream still fills it and draws batches, so these sizes only set that cost.
name: random

replay:
  capacity: 100000
  nstep: 3
  discount: 0.99
  batch_size: 32

loop:
  # no updates before this many env frames; a budget under 8000 frames seeds its first half instead
  num_seed_frames: ${seed_frames_within:4000,${task.num_train_frames},${task.action_repeat}}
  update_every_steps: 2

model:
  _target_: shiftnorm.agents.random_policy.RandomAgent
  log_every_frames: ${log_every_frames}
