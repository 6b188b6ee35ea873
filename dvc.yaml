# The paper's experiments as a DVC pipeline. The grid comes from params.yaml (profile.*), which is
# conf/pipeline.yaml composed: `dvc repro` runs the committed profile (smoke); switch with
# `dvc exp run -S profile=paper` (recomposes params.yaml) or `make params PROFILE=paper && dvc repro`.
stages:
  train:
    matrix:
      agent: ${profile.agents}
      task: ${profile.tasks}
      seed: ${profile.seeds}
    cmd: shiftnorm-pipeline train --agent ${item.agent} --task ${item.task} --seed ${item.seed}
    # exactly what `shiftnorm-pipeline train` imports (tests/test_dvc_deps.py builds this list from the
    # import graph): editing the report, the bench or the learning check re-runs no training
    deps:
      - src/shiftnorm/__init__.py
      - src/shiftnorm/agents
      - src/shiftnorm/aug
      - src/shiftnorm/config
      - src/shiftnorm/data/__init__.py
      - src/shiftnorm/data/batch.py
      - src/shiftnorm/data/eval_episodes.py
      - src/shiftnorm/data/eval_worker.py
      - src/shiftnorm/data/stream.py
      - src/shiftnorm/envs
      - src/shiftnorm/nets
      - src/shiftnorm/paper.py
      - src/shiftnorm/pipeline/__init__.py
      - src/shiftnorm/pipeline/cli.py
      - src/shiftnorm/pipeline/grid.py
      - src/shiftnorm/pipeline/run_selection.py
      - src/shiftnorm/replay
      - src/shiftnorm/runtime/__init__.py
      - src/shiftnorm/runtime/checkpoints.py
      - src/shiftnorm/runtime/cpu_mode.py
      - src/shiftnorm/runtime/environment.py
      - src/shiftnorm/runtime/memory.py
      - src/shiftnorm/runtime/progress.py
      - src/shiftnorm/runtime/stop_signals.py
      - src/shiftnorm/runtime/sweep_summary.py
      - src/shiftnorm/runtime/tracking.py
      - src/shiftnorm/runtime/videos.py
      - src/shiftnorm/train.py
      - conf/config.yaml
      - conf/agent
      - conf/task
    params:
      - profile.name
      - profile.train
    outs:
      - results/${profile.name}/${item.agent}-${item.task}-s${item.seed}/run
      - results/${profile.name}/${item.agent}-${item.task}-s${item.seed}/shift.csv
    metrics:
      - results/${profile.name}/${item.agent}-${item.task}-s${item.seed}/metrics.json:
          cache: false
    plots:
      - results/${profile.name}/${item.agent}-${item.task}-s${item.seed}/eval.csv:
          x: frame
          y: episode_reward
          cache: false
  report:
    cmd: shiftnorm-report --params params.yaml --runs results --out report
    deps:  # what `shiftnorm-report` imports (tests/test_dvc_deps.py), and the runs it reads
      - src/shiftnorm/__init__.py
      - src/shiftnorm/aug/__init__.py
      - src/shiftnorm/aug/shift_units.py
      - src/shiftnorm/paper.py
      - src/shiftnorm/pipeline/__init__.py
      - src/shiftnorm/pipeline/grid.py
      - src/shiftnorm/report
      - src/shiftnorm/runtime/__init__.py
      - src/shiftnorm/runtime/memory.py
      - src/shiftnorm/runtime/videos.py
      - results/${profile.name}
    params:
      - profile
    outs:
      - report/README.md:
          cache: false
      - report/table2.md:
          cache: false
      - report/table2.csv:
          cache: false
      - report/iqm.csv:
          cache: false
      - report/figures:
          cache: false
    metrics:
      - report/summary.json:
          cache: false
    plots:
      # every run's eval curve in one chart per task, coloured by agent
      - report/curves.csv:
          template: plots/curves.json
          x: frame
          y: episode_reward
          cache: false
