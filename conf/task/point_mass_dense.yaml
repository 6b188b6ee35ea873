# point_mass_dense: NOT a paper task. point_mass_easy with a shaped reward and a mass drawn larger
# (src/shiftnorm/envs/check_tasks.py), a candidate for the learning check (docs/learning-check.md
# "point_mass_dense")
name: point_mass_dense
action_repeat: 8  # a learning-check choice (Table 3 gives point_mass_easy 2): fewer updates a frame
# one env (agent) step = action_repeat frames: the paper's "environment steps" (eval cadence:
# eval_every_frames in src/shiftnorm/config/keys.py)
camera_id: 0
num_train_frames: 500000  # placeholder; the learning check's preset sets its own budget
stddev_schedule:
  init: 1.0
  final: 0.1
  duration_steps: 500000
