# @package hydra.launcher
# `shiftnorm-train -m hydra/launcher=slurm task=walker_walk,cheetah_run seed=1,2,3,4,5`: one Slurm
# job per run through hydra-submitit-launcher (a job array). Override any key on the command line,
# e.g. hydra.launcher.partition=gpu hydra.launcher.account=myproj. Each job resumes its own run
# (resume=auto) when relaunched after a preemption. Use a shared MLflow server (docs/cluster.md):
# SQLite on a network file system does not take concurrent writers.
defaults:
  - submitit_slurm

timeout_min: 1440  # 24 h: a 3M-frame run at DrQ-v2's ~100 frames/s takes ~8.3 h
gpus_per_node: 1
cpus_per_task: 8  # env stepping and rendering run on the CPU side
mem_gb: 64  # a full 10^6-step replay is ~21 GB of frames
tasks_per_node: 1
nodes: 1
partition: null
# USR2 (submitit's preemption signal) reaches shiftnorm-train this long before the time limit and on
# preemption: it checkpoints at the next episode end, then submitit requeues the job, which resumes.
signal_delay_s: 300
array_parallelism: 64
setup:
  - export MUJOCO_GL=egl
