# The cluster smoke's grid (scripts/cluster/smoke.sh, `make cluster-smoke`): the smoke grid, trained
# through Slurm into a PostgreSQL-backed MLflow server, then exported and reported through DVC.
# Longer than the smoke profile (3 episodes, not 2) so that a preemption lands mid-run with a whole
# episode left to resume; far fewer updates, since the point is the plumbing: its scores mean nothing.
name: cluster_smoke
agents: [drqv2, shiftnorm]
tasks: [cartpole_swingup]
seeds: [1, 2]
train:
  env:
    image_size: 48
    render:
      shadows: false  # most of a frame's cost on Mesa's llvmpipe
      # the next two costliest effects, off as in conf/profile/smoke.yaml (its comment has the figures)
      reflections: false
      multisampling: false
  task:
    num_train_frames: 3000
  agent:
    replay:
      capacity: 10000
      batch_size: 32
    loop:
      num_seed_frames: 1000
      update_every_steps: 20  # ~50 updates per run: the update's cost is not what this checks
  eval_every_frames: 1500
  num_eval_episodes: 1
  log_every_frames: 100  # more logged values to compare after the preempted job's resume
  checkpoint:
    every_frames: 0  # only on a stop signal (the preemption)
