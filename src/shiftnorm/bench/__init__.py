"""``shiftnorm-bench``: what a run costs on this machine, each figure next to its baseline as a ratio.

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
Nothing is imported here, so importing one module does not load the others' dependencies.
"""
