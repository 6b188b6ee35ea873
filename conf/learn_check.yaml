# The learning check (`shiftnorm-learn-check`, `make learn-check`; docs/learning-check.md).
# Every run: shiftnorm-train preset=<preset> task=<task> agent=<agent> seed=<seed> (+ learner_overrides
# for the learning agents). Thresholds come from the measured runs in docs/learning-check.md (two
# seeds each, with margin); never tune them to one seed.
preset: learn_check
task: cartpole_swingup
agents: [drqv2, shiftnorm]
seeds: [1, 2]
baseline: random  # the uniform random policy, same task, seeds and evaluation
# uniform random actions for exactly the seed frames (1000 steps = 2000 frames; Table 3: 2000 steps)
learner_overrides: [agent.model.num_expl_steps=1000]
# pass: every learner run's final eval return >= thresholds[agent], and each threshold is at least
# min_ratio_over_random x the random policy's final eval return on that seed
thresholds:
  drqv2: 150
  shiftnorm: 150
min_ratio_over_random: 3
