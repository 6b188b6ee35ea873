# The learning check (`shiftnorm-learn-check`, `make learn-check`; docs/learning-check.md).
# Every run: shiftnorm-train preset=<preset> task=<task> agent=<agent> seed=<seed> (+ learner_overrides
# for the learning agents). Thresholds come from the measured runs in docs/learning-check.md (with
# margin, over several seeds); never tune them to one seed.
preset: learn_check
task: cartpole_swingup
# Each agent's own budget (appended after learner_overrides; docs/learning-check.md "The budget since
# 2026-12-24"), so the two are NOT compared at one budget: ShiftNorm's update costs ~3x DrQ-v2's here,
# so it trains 30k frames (19-34 min a run; at 20k it passed 1 of 5 seeds) where DrQ-v2 trains the
# preset's 60k (17-30 min); DrQ-v2's exploration noise anneals over 10k env steps (Table 3:
# linear(1.0, 0.1, 100000), kept by ShiftNorm), without which it passed 1 of 5 seeds in fp32 at
# batch 64 (Z9; Y, Z1, Z3, Z7 failed) and sat at the push at 32 px (G1); annealed (over 5k or 10k
# steps) ShiftNorm stayed at the push (G4, G6 at 32 px, I1 at 48 px)
agents: [drqv2, shiftnorm]
agent_overrides:
  drqv2: [task.stddev_schedule.duration_steps=10000]
  shiftnorm: [task.num_train_frames=30000]
# five seeds, of which min_passing_seeds must pass (the k of n, chosen from recorded_runs below)
seeds: [1, 2, 3, 4, 5]
baseline: random  # the uniform random policy, same task, seeds and evaluation
# uniform random actions for exactly the seed frames (1000 steps = 2000 frames; Table 3: 2000 steps)
# and smaller MLPs (Table 3: hidden_dim 1024), a deviation the random policy has no networks for
learner_overrides: [agent.model.num_expl_steps=1000, agent.model.hidden_dim=256]
# pass: at least min_passing_seeds of an agent's runs score (score_last_evals) >= thresholds[agent]
# and pass the order test, and each threshold is at least
# min_ratio_over_random x the random policy's mean eval return on that seed (the mean of all its
# evaluations), and above the constant actions named by beat_constant_actions
# Both 150, set on 2026-12-17 at the budget before (DrQ-v2 runs K/J 196.6, 172.6; ShiftNorm N 191.6,
# 185.4) and kept: at this budget (fp32, AVX2-only EPYC) the passing scores are DrQ-v2 152.2-202.7
# (P5, H5, H6, K2) and ShiftNorm 157.2-170.1 (N2, M4, M5); the failing ones 74.6-74.9 (M1, L1: stuck
# at the push) and 129.1 (P1: at the push to 50k frames, 182.8 at 60k);
# the random policy's mean 44.7-53.8 on seeds 1-5; the saturated push 74.9-75.3; the best constant
# action 173.9-175.3, above 150: the order test below says what the threshold cannot
thresholds:
  drqv2: 150
  shiftnorm: 150
min_ratio_over_random: 2.5
# which state-blind policies every threshold must beat: "saturated" = the constant pushes +-1 (~75,
# where every run sits early on, docs/learning-check.md), "best" = the best of 41 constant
# actions (~175 at +-0.4 on cartpole_swingup; no CPU budget measured so far clears it on two seeds)
beat_constant_actions: saturated
# the order test (shiftnorm.learn_check_order): a run that reaches its threshold passes only if its
# closed-loop return beats its own actions replayed in a random order by at least this much (null:
# no test). A constant action gains 0 by construction, so this is what a threshold below the best
# constant action cannot say on its own: the return comes from acting on the pixels. 30, from the
# first 4 measured runs (2026-12-23, docs/learning-check.md "Do the passing policies act on their
# pixels?"): the learned gained 61.9-87.8 (H2 66.3, H5 87.8, H6 63.1, H7 61.9), the push 0.0 (H4);
# the command's own since: K2 93.1, N2 63.1, M4 59.8, M5 79.3, P5 99.1
min_gain_over_shuffled_order: 30
# a run's score: the mean of its last score_last_evals evaluations, not the last one alone (one
# evaluation was a 3-episode mean until 2026-12-21, 10 since: the random policy's 3-episode ones
# ranged 17-122 in one run). With 2, DrQ-v2's
# seed 3 (H6: 214.0 then 123.8) passes, which its last evaluation alone would fail
# (tests/test_learning_check.py judges docs/learning-check/'s curves)
score_last_evals: 2
# an agent passes when at least this many of its seeds reach its threshold (null: every seed). The
# outcomes are bimodal (a seed, with its rounding, learns or sits at the saturated push), so k is
# chosen from recorded_runs: the strictest k of the 5 seeds whose estimated rate of failing a
# healthy build (shiftnorm.learn_check_rates: beta-binomial from the record) is at most
# max_healthy_failure_rate. The command states the rate for the precision its runs used. In 32-true
# one k for both allows k = 1 only: ShiftNorm 3 of 5, 4.5% (k = 2: 17.5%); DrQ-v2 4 of 5, 1.3%
# (k = 2: 6.7%).
# No bf16 run is recorded at this budget, so in bf16 the command says the rate is unknown.
min_passing_seeds: 1
max_healthy_failure_rate: 0.05
# the healthy runs recorded at this budget (2026-12-24: 48 px, batch 32, cheap pixels, ShiftNorm 30k
# frames, DrQ-v2's noise annealed over 10k steps) and their verdicts at the thresholds above (score =
# the mean of the last 2 evaluations; docs/learning-check.md), per trainer.precision as the run logged
# it: a seed's outcome depends on its rounding (fp32 and bf16 differ on the same CPU, and so do 1 and
# 2 threads: Z8 and Z11; at this budget N2 and T3, M5 and T4, whose 1-thread repeats of seeds 2 and 5
# are not counted: counted, ShiftNorm's 4 of 7 would keep k = 1 at 4.4%). All on the AVX2-only EPYC,
# 2 threads. The
# budget before (batch 64, 20k frames for ShiftNorm, Table 3's noise for DrQ-v2) recorded DrQ-v2 bf16
# 3 of 3, fp32 1 of 5 and ShiftNorm bf16 3 of 4, fp32 4 of 6; those runs are not counted here.
recorded_runs:
  drqv2:
    # pass: H5 seed 2, H6 seed 3, K2 seed 4, P5 seed 5; fail: P1 seed 1. Not counted: T2, seed 2 at 1
    # thread (172.8, pass), a repeat of H5's seed under another rounding, not an independent draw
    32-true: {passed: 4, runs: 5}
  shiftnorm:
    # pass: N2 seed 2, M4 seed 4, M5 seed 5; fail: M1 seed 1, L1 seed 3. Not counted: T3, seed 2 at 1
    # thread (74.9, fail), and T4, seed 5 at 1 thread (214.4, pass), repeats of N2's and M5's seeds
    # under another rounding, as T2 for DrQ-v2
    32-true: {passed: 3, runs: 5}
# Negative controls (src/shiftnorm/learn_check_controls.py): the same command on this code with one
# patch applied, judged against its agent's threshold; the check fails if a control reaches it (then
# it cannot tell that broken build from a healthy one). A control whose run fails (NaN) is caught.
# Measured at this budget (docs/learning-check.md "The four controls at this budget"), ShiftNorm seed 2,
# fp32, AVX2-only EPYC, where the healthy build scores 170.1 (N2), all caught: blind 74.9 (R2b),
# reward_shuffle 74.9 (R2c), actor_sign 58.9 (R2d), and action_shuffle 146.0 (R2a) only by 4.0: its last
# evaluation was 154.4 and its policy acts on its pixels (order gain +73.5), so the order test would not
# catch it above 150 either. On seed 4 (R4a) it scored 95.1, caught (213.4 at 10k frames, then 109.7,
# 80.4). On seed 5 (R5a) it scored 183.7, above the healthy M5's 164.7 (order gain +64.1): the check
# fails there; at this budget this patch is not a break the check can see (docs/learning-check.md
# "action_shuffle on seeds 2, 4 and 5": 7-16% of random, untrained feedback laws per seed pass too).
# On seed 5 blind scored 75.0 (R5b) and reward_shuffle 119.2 (R5c; its last evaluation 163.2):
# both caught, beside action_shuffle's pass. On seed 4 blind and reward_shuffle both sat at the
# push, 75.3 (R4b, R4c), and actor_sign fell to 16.8 (R4d): every control is caught on seed 4.
# On seed 5 actor_sign fell to 11.3 (R5d): caught, so every control has run on seeds 2, 4 and 5.
# At 1 thread action_shuffle passes seed 5 again, 169.1 (T5a; not counted): not one rounding's pass.
# At 120k frames (runs D1, D2, D4, D4a, D5, 2026-12-25; not this budget) DrQ-v2's seed 4 scored
# 246.8 and its action_shuffle build 74.9, but seeds 1, 2 and 5 scored 132.0, 177.4 and 168.8, below
# the untrained laws' best: a longer budget on these cores separates on 1 seed of 4 (docs/learning-check.md).
# At the budget before (batch 64, ShiftNorm 20k frames), all caught: DrQ-v2, seed 1, fast mode
# (2026-12-21): blind 74.8, action one step off 74.8, reward_shuffle 74.7; ShiftNorm, seed 2, fp32
# (2026-12-22): blind 74.4, reward_shuffle 74.4, action_shuffle 75.2 (Z15), actor_sign 37.1 (Z16).
# There the action one step off scored 169.9, as the healthy build (170.9, Z2): no break, so it is
# no control any more (its patch is in 62d90d6, deleted in de686a4), nor is the n-step target
# bootstrapped with discount 1 (164.6, run Z5; patch in commit a51a265).
# The controls break ShiftNorm (a DrQ-v2 subclass: the sampler and actor-loss patches reach it), on
# control_seeds (below): a control is only evidence where the healthy build of its agent passes the
# same seed. Before 2026-12-22 they broke DrQ-v2.
controls:
  blind:
    agent: shiftnorm
    patch: learn_check_controls/blind-batch-shuffle.patch
    breaks: each sampled transition's observations are another transition's of the batch
      (acting sees the pixels)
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
# The seeds where the healthy fp32 ShiftNorm passes (N2, M4, M5): a control is judged wherever its
# being caught is evidence, not on the one seed where all four happen to be caught ([2] until
# 2026-12-24, which passed by that seed's luck: action_shuffle passes seed 5). null: the learners'
# seeds. 12 control runs, ~4.5-7 h on 2 AVX2 cores in fp32 (22-35 min each); with them
# `make learn-check` FAILS at this budget (action_shuffle seed 5), as it should while it cannot tell
# that build from a healthy one.
control_seeds: [2, 4, 5]
