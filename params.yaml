profile:
  name: smoke
  agents:
  - drqv2
  - shiftnorm
  tasks:
  - cartpole_swingup
  seeds:
  - 1
  - 2
  train:
    env:
      image_size: 48
      render:
        shadows: false
        reflections: false
        multisampling: false
    task:
      num_train_frames: 2000
    agent:
      replay:
        capacity: 10000
        batch_size: 32
      loop:
        num_seed_frames: 1000
        update_every_steps: 10
    eval_every_frames: 1000
    num_eval_episodes: 1
    log_every_frames: 500
    checkpoint:
      every_frames: 0
