# Figure 3 / F.5: the four shift-loss variants on 5 tasks.
# The paper does not name its 5 tasks (choice): two easy and three hard ones from Table 2 where
# ShiftNorm and DrQ-v2 differ most, so the terms' effects can show.
name: ablation
agents: [shiftnorm_critic, shiftnorm_xstats, shiftnorm_hdist, shiftnorm]
tasks: [finger_spin, walker_walk, hopper_hop, quadruped_walk, walker_run]
seeds: [1, 2, 3, 4, 5]
train: {}
