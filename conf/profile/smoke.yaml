# The default profile: the whole pipeline (train grid + report) on a 2-core CPU in about 5 minutes (CI measures it: 328 s on an AVX2-only EPYC, 2026-12-22).
# Tiny budgets and batches: it checks that everything runs end to end; its scores mean nothing.
name: smoke
agents: [drqv2, shiftnorm]
tasks: [cartpole_swingup]
seeds: [1, 2]
# Applied on top of every run's composed training config (same keys as conf/config.yaml).
train:
  env:
    image_size: 48  # not 84: a third of the encoder's work (the learning check's size)
    render:
      shadows: false  # most of a frame's cost on Mesa's llvmpipe (other pixels than the paper's)
      # and the two next costliest effects: 11.3 ms a step at 48 px with shadows off, 6.2 ms without
      # these too (cartpole_swingup on Mesa's llvmpipe, an AVX2-only EPYC, 2026-12-22)
      reflections: false
      multisampling: false
  task:
    num_train_frames: 2000  # CI runs this grid; 2000 still evaluates thrice
  agent:
    replay:
      capacity: 10000
      batch_size: 32
    loop:
      num_seed_frames: 1000
      # 50 updates a run, not 250: the update's cost is not what this checks (its values are tested in
      # tests/; 250 at 2 took ~70 s of each DrQ-v2 cell and ~160 s of each ShiftNorm cell on an AVX2-only CPU)
      update_every_steps: 10
  eval_every_frames: 1000
  num_eval_episodes: 1
  log_every_frames: 500
  checkpoint:
    every_frames: 0  # only on a stop signal
