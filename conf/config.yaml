# Composed by `shiftnorm-train`; `shiftnorm-train --cfg job` prints the result.
# Budgets and counters carry their unit: *_frames are env frames, *_steps are env (agent) steps,
# and one env step = task.action_repeat frames.
defaults:
  - _self_
  - agent: drqv2
  - task: cartpole_swingup
  - preset: null  # preset=quick: a few-minute CPU smoke run
  - override hydra/job_logging: stdout

seed: 1
run_name: ${agent.name}-${task.name}-s${seed}
run_dir: runs/${run_name}/${now:%Y%m%d-%H%M%S}  # logs and the composed config of this invocation
# auto: continue the newest unfinished run of this run_name from checkpoint.dir, if any;
# never: always start a new run; or the path of a run's checkpoint folder or of one .ckpt file.
resume: auto

env:
  image_size: 84  # Table 3
  frame_stack: 3  # F.1: stacks of 3 consecutive RGB frames
  # MuJoCo's rendering effects. The defaults are dm_control's (DrQ-v2's and the paper's pixels).
  # Switching any off makes rendering cheaper (shadows cost most of a frame on Mesa's llvmpipe, see
  # docs/benchmarks.md) but CHANGES THE OBSERVATIONS: such runs are not comparable with the paper.
  render:
    shadows: true
    reflections: true  # the mirrored floor
    skybox: true
    multisampling: true  # offscreen anti-aliasing (model.vis.quality.offsamples; false sets 0)

# Evaluation: F.1 says "every 20000 environment steps"; we read it as env frames (DrQ-v2 evaluates
# every 10000 frames), so curves share DrQ-v2's frame axis. Ambiguous in the paper: override freely.
eval_every_frames: 20000
num_eval_episodes: 10  # F.1
log_every_frames: 2000  # train/* metrics are averaged over this many frames

checkpoint:
  dir: checkpoints/${run_name}  # one subfolder per MLflow run id: checkpoints + replay segments
  every_frames: 100000  # taken at the first episode end at or after each multiple; 0: only on stop
  keep_last: 2

trainer:
  accelerator: auto
  precision: 32-true  # bf16-mixed: bf16 autocast in every update (acting stays fp32)

# How the same algorithm is executed (docs/benchmarks.md measures each). The defaults are fp32
# eager, which gives today's reference numbers; a resumed run may change any of these.
perf:
  channels_last: false  # conv weights and image batches in channels-last (NHWC) memory format
  compile: false  # torch.compile every network in place (state_dict keys unchanged)
  # torch.compile's mode; reduce-overhead also captures CUDA graphs on a GPU (a no-op on CPU)
  compile_mode: default
  # where replay frames live: host (numpy), pinned (a torch tensor, page-locked when CUDA is
  # available, so batches are copied to the GPU asynchronously) or device (a uint8 torch tensor on
  # the accelerator: batches are gathered there). Samples are identical in every case.
  replay_frames: host

mlflow:
  tracking_uri: null  # null: $MLFLOW_TRACKING_URI, else sqlite:///<launch dir>/mlflow.db
  experiment_name: shiftnorm
  artifact_location: null  # null with the default store: <launch dir>/mlruns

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
