"""``shiftnorm-bench``: what a run costs on this machine, each figure next to its baseline as a ratio.

This module is its command line: the flags, the sections in order, the report and the JSON.

Sections (each figure's baseline is measured in the same run):
- env: physics-only frames/s, and per render setting the render time and env frames/s with
  rendering (baseline: dm_control's full effects, the paper's pixels);
- replay: add time, sample time at the batch size and bytes per transition for each place the
  frames can live (baseline: host numpy);
- updates: seconds per update at the batch size for each agent under each execution mode
  (baseline: fp32 eager). Modes are ``+``-joined tokens: bf16 (autocast), channels_last, compile,
  cudagraphs (torch.compile mode reduce-overhead; CUDA only), replay_device, replay_pinned. The
  modes of one agent run round-robin, one update each per round, so a change in machine load
  hits all of them alike; a mode that fails is reported with its error and the rest go on;
- e2e: env frames/s of a short real training run (the stream, env stepping, acting, replay,
  updates through Lightning; no evaluation episodes), per agent and mode (baseline: fp32 eager);
- projection (labelled as such, not a measurement): the paper grid's hours from the e2e figures.

Usage: shiftnorm-bench [--agents drqv2,shiftnorm] [--modes fp32,bf16,...] [--updates 3]
                       [--e2e-modes fp32,bf16+channels_last+compile] [--json runs/bench.json]
docs/benchmarks.md has the figures measured so far and what they mean.

Modules, one job each: ``cli`` (flags, the run, the JSON), ``modes`` (mode tokens -> config
overrides), ``env``, ``replay`` (with ``recording``: the real env steps it replays), ``update``,
``e2e`` (the measurements), ``projection``, ``machine`` (machine facts), ``printing`` (the console
report, through ``table``), ``measure`` and ``trainer`` (what the measurements share).
The package's ``__init__`` imports nothing, so importing one module does not load the others'
dependencies.
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import os
import sys
from typing import Any

import torch

from shiftnorm.bench.concurrent_eval import bench_concurrent_eval
from shiftnorm.bench.e2e import bench_e2e
from shiftnorm.bench.env import RENDER_SETTINGS, bench_env
from shiftnorm.bench.machine import machine
from shiftnorm.bench.modes import (
    CPU_E2E_MODES,
    CPU_UPDATE_MODES,
    GPU_E2E_MODES,
    GPU_UPDATE_MODES,
    cpu_mode_summary,
    mode_overrides,
)
from shiftnorm.bench.printing import print_projection, print_report
from shiftnorm.bench.projection import project_grid
from shiftnorm.bench.recording import record_steps
from shiftnorm.bench.replay import bench_replay
from shiftnorm.bench.threads import bench_threads
from shiftnorm.bench.trainer import quiet_lightning
from shiftnorm.bench.update import bench_updates

# The parent of every bench module's logger: one handler here shows them all.
log = logging.getLogger("shiftnorm.bench")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The flags; defaults differ on a GPU, where updates are milliseconds and more modes apply."""
    cuda = torch.cuda.is_available()
    p = argparse.ArgumentParser(prog="shiftnorm-bench", description=__doc__.splitlines()[0])
    p.add_argument("--agents", default="drqv2,shiftnorm", help="comma-separated agent configs")
    p.add_argument("--modes", default=GPU_UPDATE_MODES if cuda else CPU_UPDATE_MODES, help="update modes")
    p.add_argument("--task", default="cartpole_swingup")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument(
        "--updates",
        type=int,
        default=20 if cuda else 3,
        help="timed updates per agent and mode (after a warm-up)",
    )
    p.add_argument("--env-steps", type=int, default=60, help="env steps timed per render setting")
    p.add_argument("--replay-steps", type=int, default=300, help="real env steps recorded for the replay")
    p.add_argument("--replay-capacity", type=int, default=5000, help="transitions added per frame location")
    p.add_argument("--e2e-modes", default=GPU_E2E_MODES if cuda else CPU_E2E_MODES)
    p.add_argument("--e2e-agents", default=None, help="default: --agents")
    # a GPU update takes milliseconds: more of them for a stable figure, as cheaply
    p.add_argument(
        "--e2e-updates", type=int, default=500 if cuda else 3, help="updates of each end-to-end run"
    )
    p.add_argument("--e2e-batch-size", type=int, default=None, help="default: each agent's (paper) batch")
    p.add_argument(
        "--e2e-seed-frames", type=int, default=400, help="frames collected before the first update"
    )
    p.add_argument("--e2e-capacity", type=int, default=100_000)
    p.add_argument("--skip", default="", help="comma-separated sections to skip: env,replay,updates,e2e")
    p.add_argument("--json", default="runs/bench.json", help="where to write the results ('' to skip)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    p.add_argument(
        "--wait-policy-check",
        action="store_true",
        help="also time OMP_WAIT_POLICY PASSIVE, unset and ACTIVE, alone and two processes at once (minutes)",
    )
    p.add_argument(
        "--concurrent-eval-check",
        action="store_true",
        help="also time one run with evaluations in the loop and on their own thread (minutes)",
    )
    p.add_argument("--eval-episodes", type=int, default=2, help="episodes per evaluation of that check")
    return p.parse_args(argv)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Every section not skipped, in order, with the machine and its load before and after."""
    skip = {s for s in args.skip.split(",") if s}
    agents = [a for a in args.agents.split(",") if a]
    modes = [m for m in args.modes.split(",") if m]
    e2e_modes = [m for m in args.e2e_modes.split(",") if m]
    for mode in modes + e2e_modes:
        mode_overrides(mode)  # fail on a typo before measuring anything
    result: dict[str, Any] = {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "command": " ".join(["shiftnorm-bench", *sys.argv[1:]]),
        "args": vars(args),
        "machine": machine(),
        "load_before": [round(x, 2) for x in os.getloadavg()],
    }
    if "env" not in skip:
        log.info("env: physics and %d render settings", len(RENDER_SETTINGS))
        result["env"] = bench_env(args.task, args.env_steps)
    # one recording feeds both the replay and the update sections
    rec = record_steps(args.task, args.replay_steps) if not {"replay", "updates"} <= skip else None
    if "replay" not in skip:
        log.info("replay: add and sample per frame location")
        result["replay"] = bench_replay(rec, args.batch_size, args.replay_capacity, samples=10)
    if "updates" not in skip:
        result["updates"] = bench_updates(rec, agents, modes, args.task, args.batch_size, args.updates)
    if not torch.cuda.is_available():  # perf.cpu_mode applies to CPU runs only
        result["cpu_mode"] = cpu_mode_summary(result.get("updates"))
    if "e2e" not in skip:
        e2e_agents = [a for a in (args.e2e_agents or args.agents).split(",") if a]
        result["e2e"] = bench_e2e(
            e2e_agents, e2e_modes, args.task, args.e2e_batch_size, args.e2e_updates, args.e2e_seed_frames,
            args.e2e_capacity,
        )  # fmt: skip
        result["projection"] = project_grid(result["e2e"], result.get("env"))
    if args.wait_policy_check:
        agent = agents[0]
        result["threads"] = bench_threads(agent, args.task, args.batch_size, args.updates)
    if args.concurrent_eval_check:
        result["concurrent_eval"] = bench_concurrent_eval(
            agents[0], args.task, args.e2e_batch_size, args.e2e_updates, args.e2e_seed_frames,
            args.eval_episodes,
        )  # fmt: skip
    result["load_after"] = [round(x, 2) for x in os.getloadavg()]
    return result


def main(argv: list[str] | None = None) -> None:
    """Measure, print the report and write the JSON (``--json``)."""
    args = parse_args(argv)
    progress = logging.StreamHandler(sys.stderr)  # own handler: absl has claimed the root logger
    progress.setFormatter(logging.Formatter("[bench %(asctime)s] %(message)s", "%H:%M:%S"))
    log.addHandler(progress)
    log.setLevel(logging.INFO)
    log.propagate = False
    quiet_lightning()
    torch.set_float32_matmul_precision("high")  # as shiftnorm-train sets it
    if args.threads:
        torch.set_num_threads(args.threads)
    result = run(args)
    print_report(result)
    if "projection" in result:
        print_projection(result["projection"])
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
