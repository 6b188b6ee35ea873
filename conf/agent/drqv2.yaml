# DrQ-v2 (Yarats et al., 2021). Values: ShiftNorm Table 3, which matches DrQ-v2's own config.
# Every DrQ-v2 hyperparameter lives here; per-task ones (action repeat, exploration schedule,
# frame budget) live in conf/task/.
name: drqv2

replay:
  capacity: 1000000  # time steps (one stored frame each)
  nstep: 3
  discount: 0.99
  batch_size: 256

loop:
  # Table 3: no updates before 4000 env frames; a budget under 8000 frames seeds its first half instead
  num_seed_frames: ${seed_frames_within:4000,${task.num_train_frames},${task.action_repeat}}
  update_every_steps: 2  # one update per 2 env steps

model:
  _target_: shiftnorm.agents.drqv2.DrQV2
  lr: 1.0e-4  # Adam, encoder, critic and actor
  feature_dim: 50
  hidden_dim: 1024
  critic_target_tau: 0.01
  stddev_schedule: ${task.stddev_schedule}
  stddev_clip: 0.3
  num_expl_steps: 2000  # uniform random actions for the first 2000 env steps (Table 3)
  shift_pad: 4  # RandomShift: replicate pad 4, integer shifts in [-4, 4]
  log_every_frames: ${log_every_frames}
