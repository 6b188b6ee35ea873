# walker_run: challenging (Table 1)
name: walker_run
action_repeat: 2  # Table 3
# one env (agent) step = action_repeat frames: the paper's "environment steps" (eval cadence:
# eval_every_frames in src/shiftnorm/config/keys.py)
camera_id: 0
num_train_frames: 3000000  # Table 1/3: 3M frames for challenging tasks
# Table 3: linear(1.0, 0.1, 500000); the duration counts env steps, as in DrQ-v2's schedule.
stddev_schedule:
  init: 1.0
  final: 0.1
  duration_steps: 500000
