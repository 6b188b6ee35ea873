"""Where an update's time goes: ``python -m shiftnorm.bench.profile --agent shiftnorm``.

One agent's update (the bench's fixed batches from a real recording, after an untimed warm-up)
under torch's profiler; prints the operators with the most time (self CPU, or CUDA on a GPU), the
first step toward making an update cheaper without changing what it computes.
"""

from __future__ import annotations

import argparse

import torch

from shiftnorm.bench.modes import mode_overrides
from shiftnorm.bench.recording import record_steps
from shiftnorm.bench.trainer import quiet_lightning
from shiftnorm.bench.update import _warmed_up, sample_batches


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m shiftnorm.bench.profile", description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="shiftnorm")
    p.add_argument("--mode", default="fp32", help="an update mode of shiftnorm-bench")
    p.add_argument("--task", default="cartpole_swingup")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--updates", type=int, default=2, help="profiled updates")
    p.add_argument("--rows", type=int, default=25)
    args = p.parse_args(argv)
    mode_overrides(args.mode)  # a typo fails before anything is recorded
    quiet_lightning()
    torch.set_float32_matmul_precision("high")
    rec = record_steps(args.task, 60)
    batches = sample_batches(rec, args.batch_size, args.updates + 1)
    run = _warmed_up(args.agent, args.mode, args.task, args.batch_size, batches[0], rec.action_shape)
    if run.status != "ok":
        raise SystemExit(f"{args.agent} {args.mode}: {run.status}")
    activities = [torch.profiler.ProfilerActivity.CPU]
    sort = "self_cpu_time_total"
    if torch.cuda.is_available():
        activities.append(torch.profiler.ProfilerActivity.CUDA)
        sort = "self_cuda_time_total"
    with torch.profiler.profile(activities=activities) as prof:
        times = run.fit(batches[1:])
    print(
        f"{args.agent} {args.mode} batch {args.batch_size}: seconds per update {[round(t, 3) for t in times]}"
    )
    print(prof.key_averages().table(sort_by=sort, row_limit=args.rows))


if __name__ == "__main__":
    main()
