# Table 2 / Figure 2: 4 agents x 9 tasks x 5 seeds at the paper's budgets (Table 1: 1M frames for the
# 4 easy tasks, 3M for the 5 hard ones). About 380M frames: run it on GPUs (see docs/cluster.md).
name: paper
agents: [shiftnorm, drqv2, sac, ddpg]
tasks:
  - cartpole_swingup
  - finger_spin
  - pendulum_swingup
  - walker_walk
  - cheetah_run
  - hopper_hop
  - quadruped_walk
  - reacher_easy
  - walker_run
seeds: [1, 2, 3, 4, 5]  # F.1: 5 seeds
train: {}  # the paper's settings: conf/ as it is
