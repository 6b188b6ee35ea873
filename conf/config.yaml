# Composed by `shiftnorm-train`; `shiftnorm-train --cfg job` prints the result.
# Run-level keys (seed, evaluation, logging, checkpoints, trainer, perf, MLflow) have their types,
# defaults and allowed values in one place, src/shiftnorm/config/keys.py (`TrainConfig`), which Hydra reads
# as the `schema` config below. agent/ and task/ hold every algorithm and task value.
# Budgets and counters carry their unit: *_frames are env frames, *_steps are env (agent) steps,
# and one env step = task.action_repeat frames.
defaults:
  - schema
  - _self_
  - agent: drqv2
  - task: cartpole_swingup
  - preset: null  # preset=quick: a few-minute CPU smoke run
  - override hydra/job_logging: stdout

# Hydra itself writes nothing for a single run (the config is validated first, then run_dir is made).
hydra:
  run:
    dir: .
  output_subdir: null
  sweep:
    dir: multirun/${now:%Y%m%d-%H%M%S}
    subdir: ${run_name}
  job:
    chdir: false
  callbacks:  # a sweep goes on past a failing cell and ends with a summary (src/shiftnorm/runtime/sweep_summary.py)
    sweep_summary:
      _target_: shiftnorm.runtime.sweep_summary.SweepSummary
    sweep_preflight:  # before anything is submitted: Slurm, its partition, the tracking server (one line, exit 2)
      _target_: shiftnorm.runtime.sweep_preflight.SweepPreflight
