# @package _global_
# The learning check's runs (`shiftnorm-learn-check`, docs/learning-check.md). NOT a paper setting:
# a budget chosen on a 2-core AVX2-only EPYC in fp32 by measuring candidates (runs H1-P5,
# docs/learning-check.md "The budget since 2026-12-24"); 17-30 min a run for DrQ-v2, 19-34 for
# ShiftNorm (its 30k frames: agent_overrides in conf/learn_check.yaml). Its deviations: 48x48 images
# (Table 3: 84), batch 32 (Table 3: 256; 64 until 2026-12-24, which passed DrQ-v2 1 of 5 in fp32),
# 2000 seed frames (Table 3: 4000; with num_expl_steps 1000 and hidden_dim 256 (Table 3: 1024) for
# the learners, set in conf/learn_check.yaml), 60k frames, cheap pixels: shadows, reflections and
# multisampling off (other pixels than the paper's; llvmpipe renders them faster), the CPU's fast
# mode (perf.cpu_mode=auto: bf16 + channels-last + compile with native bf16, else fp32 eager;
# shiftnorm.runtime.cpu_mode), 10 evaluation episodes every 10k frames on their own thread (F.1: 10
# every 20k; the evaluation thread does not change training, tests/test_concurrent_eval.py).
task:
  num_train_frames: 60000
agent:
  replay:
    batch_size: 32
  loop:
    num_seed_frames: 2000
env:
  image_size: 48
  render:
    shadows: false
    reflections: false
    multisampling: false
perf:
  cpu_mode: auto  # was bf16-mixed + channels-last until 2026-12-21 (calibrated so on AMX, eager)
  concurrent_eval: true
eval_every_frames: 10000
num_eval_episodes: 10
log_every_frames: 1000
checkpoint:
  every_frames: 0
