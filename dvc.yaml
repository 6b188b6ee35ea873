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
    deps:
      - src/shiftnorm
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
    deps:
      - src/shiftnorm/report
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
