# @package _global_
# DrQ-v2's own walker settings (`shiftnorm-train preset=drqv2_walker task=walker_walk`): its
# repository's cfgs/task/walker_{walk,run,stand}.yaml override its defaults (batch 256, n-step 3) with
# batch 512 and 1-step returns, and its published walker curves (the report's DrQ-v2 reference column)
# were trained so. NOT the paper's setting: ShiftNorm's Table 3 uses batch 256 and n-step 3 on every
# task, which stays the default. Use it for a like-for-like check against DrQ-v2's walker curves, on
# walker_walk / walker_run only (this preset does not check the task).
# Combining with preset=quick: `preset=[quick,drqv2_walker]` merges both in list order, so the later
# one's batch_size wins (512 here); quick's other keys (budget, eval cadence) still apply.
agent:
  replay:
    batch_size: 512
    nstep: 1
