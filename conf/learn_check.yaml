# The learning check (`shiftnorm-learn-check`, `make learn-check`; docs/learning-check.md).
# Every run: shiftnorm-train preset=<preset> task=<task> agent=<agent> seed=<seed> (+ learner_overrides
# for the learning agents). Thresholds come from the measured runs in docs/learning-check.md (two
# seeds each, with margin); never tune them to one seed.
preset: learn_check
task: cartpole_swingup
# Each agent's own budget (appended after learner_overrides): ShiftNorm's update costs ~3x DrQ-v2's
# here, so it trains 20k frames (~16 min a run, eager) where DrQ-v2 trains the preset's 60k (~25 min)
agents: [drqv2, shiftnorm]
agent_overrides:
  shiftnorm: [task.num_train_frames=20000]
# five seeds, of which min_passing_seeds must pass (the k of n, chosen from recorded_runs below)
seeds: [1, 2, 3, 4, 5]
baseline: random  # the uniform random policy, same task, seeds and evaluation
# uniform random actions for exactly the seed frames (1000 steps = 2000 frames; Table 3: 2000 steps)
# and smaller MLPs (Table 3: hidden_dim 1024), a deviation the random policy has no networks for
learner_overrides: [agent.model.num_expl_steps=1000, agent.model.hidden_dim=256]
# pass: every learner run's final eval return >= thresholds[agent], and each threshold is at least
# min_ratio_over_random x the random policy's mean eval return on that seed (the mean of all its
# evaluations), and above the constant actions named by beat_constant_actions
# drqv2 150, from run K/J (docs/learning-check.md): final returns 196.6 (seed 1) and 172.6 (seed 2);
# random policy mean eval returns 52.0 and 58.5 (its 3-episode evals ranged 11-122); the saturated push 75;
# the actor-sign-flipped update 0.7
# shiftnorm 150, from run N (docs/learning-check.md): final returns 191.6 (seed 1) and 185.4 (seed 2)
# at 20k frames; the actor-sign-flipped update (run O, seed 1) 0.02
thresholds:
  drqv2: 150
  shiftnorm: 150
min_ratio_over_random: 2.5
# which state-blind policies every threshold must beat: "saturated" = the constant pushes +-1 (~75,
# where every run sits early on, docs/learning-check.md), "best" = the best of 41 constant
# actions (~175 at +-0.4 on cartpole_swingup; no 25-minute CPU budget measured so far clears it on two seeds)
beat_constant_actions: saturated
# the order test (shiftnorm.learn_check_order): a run that reaches its threshold passes only if its
# closed-loop return beats its own actions replayed in a random order by at least this much (null:
# no test). A constant action gains 0 by construction, so this is what a threshold below the best
# constant action cannot say on its own: the return comes from acting on the pixels. 30, from the
# first 4 measured runs (2026-12-23, docs/learning-check.md "Do the passing policies act on their
# pixels?"): the learned gained 61.9-87.8 (H2 66.3, H5 87.8, H6 63.1, H7 61.9), the push 0.0 (H4);
# K2, the first run of the command with it, 93.1
min_gain_over_shuffled_order: 30
# a run's score: the mean of its last score_last_evals evaluations, not the last one alone (one
# evaluation is a 3-episode mean: the random policy's ranged 17-122 in one run). With 2 the recorded
# runs judge as with 1: healthy 172.1-192.6 pass, the broken 1.4 and 37.0 and the stuck 75.0 fail
# (tests/test_learning_check.py judges docs/learning-check/'s curves)
score_last_evals: 2
# an agent passes when at least this many of its seeds reach its threshold (null: every seed). The
# outcomes are bimodal (a seed, with its rounding, learns or sits at the saturated push), so k is
# chosen from recorded_runs: the strictest k of the 5 seeds whose estimated rate of failing a
# healthy build (shiftnorm.learn_check_rates: beta-binomial from the record) is at most
# max_healthy_failure_rate. The command states the rate for the precision its runs used. In
# bf16-mixed one k for both allows k = 1 only (DrQ-v2 3 of 3: 0.8%, k = 2: 4.0%; ShiftNorm 3 of
# 4: 2.4%, k = 2: 10.3%); in 32-true ShiftNorm's 4 of 6 allows k = 1 (2.7%; k = 2: 12.1%) and
# DrQ-v2's 1 of 5 no k (27.3% at k = 1), so in fp32 the check is not calibrated for DrQ-v2
# (docs/learning-check.md). The old rule, every one of 2 seeds, failed a healthy build an estimated
# 52% (DrQ-v2) and 64% (ShiftNorm), precisions pooled.
min_passing_seeds: 1
max_healthy_failure_rate: 0.05
# the healthy runs recorded at this budget and their verdicts at the thresholds above (score = mean of
# the last 2 evaluations; docs/learning-check.md), per trainer.precision as the run logged it: a
# seed's outcome depends on its rounding (fp32 and bf16 differ on the same CPU, and so do 1 and 2
# threads: Z8 and Z11, docs/learning-check.md). Each seed with
# its rounding is one draw; P2 repeats N's rounding bitwise and U, R read the shift otherwise, so
# they are not counted.
recorded_runs:
  drqv2:
    bf16-mixed: {passed: 3, runs: 3}  # K seed 1, J seed 2 (AMX, eager), V seed 1 (EPYC, compile)
    32-true: {passed: 1, runs: 5}  # pass: Z9 seed 5; fail: Y seed 1, Z1 seed 2, Z3 seed 3, Z7 seed 4 (EPYC)
  shiftnorm:
    bf16-mixed: {passed: 3, runs: 4}  # pass: N seeds 1, 2 (AMX), T seed 1 (EPYC, compile); fail: P seed 1 (another reduction)
    32-true: {passed: 4, runs: 6}  # pass: Z2 seed 2, Z4 seed 3, Z8 seed 4, Z10 seed 5 (EPYC); fail: Q seed 1, Z11 seed 4 at 1 thread
# Negative controls (src/shiftnorm/learn_check_controls.py): the same command on this code with one
# patch applied, judged against its agent's threshold; the check fails if a control reaches it (then
# it cannot tell that broken build from a healthy one). A control whose run fails (NaN) is caught.
# Measured (docs/learning-check.md): DrQ-v2, seed 1, fast mode (2026-12-21): blind 74.8, action one
# step off 74.8, reward_shuffle 74.7, caught (actor_sign before: 0.7, 0.02). ShiftNorm, seed 2, fp32 (2026-12-22): blind 74.4, reward_shuffle 74.4 (caught); action one step off scored
# 169.9, as the healthy build (170.9, Z2): no break at this budget, so it is no control any more
# (its patch is in 62d90d6, deleted in de686a4), nor is the n-step target bootstrapped with discount 1 (164.6, run Z5;
# patch in commit a51a265). action_shuffle replaces it: 75.2 (caught, Z15).
# actor_sign, seed 2, fp32 on an AVX2-only EPYC (2026-12-22, Z16): 37.1 (caught).
# The controls break ShiftNorm (a DrQ-v2 subclass: the sampler and actor-loss patches reach it), on seed
# 2: in fp32 a control is only evidence where the healthy build of its agent passes the same seed, and
# DrQ-v2's passes 1 of 5 there (Z9), ShiftNorm's seed 2 170.9 (Z2). Before 2026-12-22 they broke DrQ-v2.
controls:
  blind:
    agent: shiftnorm
    patch: learn_check_controls/blind-batch-shuffle.patch
    breaks: each sampled transition's observations are another transition's of the batch (acting sees the pixels)
  action_shuffle:
    agent: shiftnorm
    patch: learn_check_controls/action-batch-shuffle.patch
    breaks: each sampled transition's action is another transition's of the batch
  reward_shuffle:
    agent: shiftnorm
    patch: learn_check_controls/reward-batch-shuffle.patch
    breaks: each sampled transition's n-step reward is another transition's of the batch
  actor_sign:
    agent: shiftnorm
    patch: learn_check_controls/actor-sign.patch
    breaks: the actor minimizes Q (the maximal break; runs F2 and O in docs/learning-check.md)
control_seeds: [2]  # null: the learners' seeds; one seed keeps the controls near 2 hours (4 x 25-30 min)
