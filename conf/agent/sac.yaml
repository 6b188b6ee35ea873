# Pixel SAC (Table 2 baseline): SAC from pixels without augmentation, "following prior algorithms".
# Values: the pixel SAC of SAC-AE (Yarats et al., 2019, arXiv:1910.01741; the defaults of
# github.com/denisyarats/pytorch_sac_ae train.py), which DrQ's SAC (Kostrikov, Yarats & Fergus, 2020,
# arXiv:2004.13649; github.com/denisyarats/drq config.yaml) shares except where "DrQ:" says otherwise.
# [= DrQ-v2]: same value as drqv2.yaml; [DrQ-v2: x]: differs, x is DrQ-v2's value.
# Not SAC-AE's: the per-task action repeat (conf/task/, the project's, for every agent; SAC-AE and
# DrQ use PlaNet's: 8 cartpole, 4 cheetah/reacher, 2 finger/walker); the shared DrQ-v2 encoder, whose
# input is obs / 255 - 0.5 (SAC-AE, DrQ: obs / 255) and whose convs get DrQ-v2's orthogonal init
# (SAC-AE: delta-orthogonal); the actor reads the features computed before the critic step, as
# DrQ-v2 (SAC-AE, DrQ: re-encoded after it).
name: sac

replay:
  capacity: 1000000  # SAC-AE replay_buffer_capacity [= DrQ-v2]; DrQ: 100000
  nstep: 1  # SAC-AE, DrQ: 1-step soft TD target [DrQ-v2: 3]
  discount: 0.99  # SAC-AE, DrQ [= DrQ-v2]
  batch_size: 128  # SAC-AE; DrQ's code default (its paper's results: 512) [DrQ-v2: 256]

loop:
  # SAC-AE init_steps = DrQ num_seed_steps = 1000 env steps, i.e. 2000 frames at action repeat 2
  # (updates start at 500 env steps on hopper's repeat 4, as DrQ-v2's 4000 frames do there) [DrQ-v2: 4000]
  # no updates before this many env frames; a budget under 4000 frames seeds its first half instead
  num_seed_frames: ${seed_frames_within:2000,${task.num_train_frames},${task.action_repeat}}
  update_every_steps: 1  # SAC-AE, DrQ: one update per env step [DrQ-v2: 2]

model:
  _target_: shiftnorm.agents.sac.SAC
  lr: 1.0e-3  # SAC-AE critic_lr = actor_lr = encoder_lr, DrQ lr; Adam betas (0.9, 0.999) [DrQ-v2: 1e-4]
  feature_dim: 50  # SAC-AE encoder_feature_dim, DrQ feature_dim [= DrQ-v2]
  hidden_dim: 1024  # SAC-AE, DrQ: 2 hidden layers of 1024 in actor and Q heads [= DrQ-v2]
  critic_target_tau: 0.01  # SAC-AE critic_tau: the target Q heads [= DrQ-v2]
  # SAC-AE encoder_tau: the target convs and the fc + LayerNorm after them (critic.trunk here);
  # DrQ's code soft-updates the whole critic, encoder included, at 0.01
  # [DrQ-v2: no target encoder, its target critic reads the online encoder]
  encoder_target_tau: 0.05
  critic_target_update_every_steps: 2  # SAC-AE critic_target_update_freq, DrQ [DrQ-v2: every update]
  actor_update_every_steps: 2  # SAC-AE actor_update_freq, DrQ actor_update_frequency [DrQ-v2: every update]
  init_temperature: 0.1  # SAC-AE, DrQ [DrQ-v2: no temperature]
  alpha_lr: 1.0e-4  # SAC-AE alpha_lr; DrQ: 1e-3 (its one lr)
  alpha_betas: [0.5, 0.999]  # SAC-AE alpha_beta 0.5; DrQ: Adam's default (0.9, 0.999)
  log_std_bounds: [-10.0, 2.0]  # SAC-AE actor_log_std_min/max, DrQ log_std_bounds [DrQ-v2: stddev_schedule]
  target_entropy: null  # null: -|A| (SAC-AE, DrQ)
  num_expl_steps: 1000  # uniform random actions: SAC-AE init_steps, DrQ num_seed_steps [DrQ-v2: 2000]
  log_every_frames: ${log_every_frames}
