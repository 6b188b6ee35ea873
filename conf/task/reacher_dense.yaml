# reacher_dense: NOT a paper task. reacher_easy with a shaped reward (src/shiftnorm/envs/check_tasks.py),
# a candidate for the learning check (docs/learning-check.md "reacher_dense"); reacher_easy's settings
name: reacher_dense
action_repeat: 2  # Table 3
# one env (agent) step = action_repeat frames: the paper's "environment steps" (eval cadence:
# eval_every_frames in src/shiftnorm/config/keys.py)
camera_id: 0
num_train_frames: 3000000  # reacher_easy's (Table 1/3); the learning check's preset sets its own budget
# reacher_easy's (Table 3): linear(1.0, 0.1, 500000); the duration counts env steps
stddev_schedule:
  init: 1.0
  final: 0.1
  duration_steps: 500000
