# @package _global_
# preset=gpu: one run on an NVIDIA GPU with the recommended speed settings (docs/benchmarks.md,
# "GPU"): the same algorithm and every paper hyperparameter, executed faster. NOT YET MEASURED ON A
# GPU (none was available to this project): tests/test_readme_recipes.py composes and validates it,
# and trains it at toy size on the CPU.
trainer:
  accelerator: gpu
  precision: bf16-mixed  # bf16 autocast in the updates (acting stays fp32): approximates fp32's update
perf:
  channels_last: true
  compile: true
  compile_mode: reduce-overhead  # CUDA graphs
  replay_frames: device  # uint8 frames on the GPU: 21 GB at the 10^6-step capacity
  concurrent_eval: true  # evaluations on their own thread, the same returns
