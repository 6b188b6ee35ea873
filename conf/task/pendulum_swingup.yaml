# pendulum_swingup: easy (Table 1)
name: pendulum_swingup
action_repeat: 2  # Table 3
# one env (agent) step = action_repeat frames: the paper's "environment steps" (eval cadence:
# eval_every_frames in src/shiftnorm/config/keys.py)
camera_id: 0
num_train_frames: 1000000  # Table 1/3: 1M frames for easy tasks
# Table 3: linear(1.0, 0.1, 100000); the duration counts env steps, as in DrQ-v2's schedule.
stddev_schedule:
  init: 1.0
  final: 0.1
  duration_steps: 100000
