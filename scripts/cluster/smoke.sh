#!/usr/bin/env bash
# `make cluster-smoke`: the paper grid's whole path on real engines, at the cluster_smoke profile's
# sizes (conf/profile/cluster_smoke.yaml: 2 agents x 1 task x 2 seeds).
#   1. a single-node Slurm cluster and a PostgreSQL-backed MLflow server (scripts/cluster/up.sh);
#   2. the grid through `hydra/launcher=slurm` (submitit, one job array), all jobs logging to the server;
#   3. Slurm preempts one running job for a job of a higher-tier partition: it checkpoints, is requeued
#      and continues the same MLflow run; its metrics must equal an uninterrupted run's of that cell;
#   4. `shiftnorm-pipeline export` from the server, `dvc commit` of the exported stage outputs, the
#      report stage through `dvc repro`, and `dvc status` with nothing left to run.
# Runs in a copy of the working tree under $CLUSTER_DIR, so this checkout's results/ and dvc.lock are
# untouched. Everything started is stopped at the end, whatever happened. Exit 77: cannot run here.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
source "$here/common.sh"
venv=$repo/.venv
[ -x "$venv/bin/shiftnorm-train" ] || { echo "cluster-smoke: FAILED: no $venv (make install)" >&2; exit 1; }
t0=$(date +%s)
phase_start=$t0
phase() { local now; now=$(date +%s); echo "cluster-smoke: phase '$1' took $((now - phase_start)) s"; phase_start=$now; }

# this smoke owns the cluster up.sh starts: its EXIT trap stops it, and a later run that finds it after
# this one was killed (no trap) stops it first (claim.sh); a cluster this smoke does not own is left alone
export SHIFTNORM_CLUSTER_OWNER=$$
trap '[ "$(cut -d" " -f1 "$CLUSTER_DIR/owner" 2>/dev/null)" = "$$" ] && bash "$here/down.sh"' EXIT
rc=0
bash "$here/up.sh" || rc=$?
[ "$rc" -eq 0 ] || exit "$rc"
source "$CLUSTER_DIR/env.sh"
phase "cluster up"

# the working tree (tracked and untracked files, not ignored ones) as a fresh repository
work=$CLUSTER_DIR/repo
mkdir -p "$work"
(cd "$repo" && git ls-files -z --cached --others --exclude-standard | xargs -0 -I{} cp --parents {} "$work/" 2>/dev/null) || true
cd "$work"
git init -q && git add -A && git -c user.name="cluster smoke" -c user.email=cluster-smoke@localhost commit -qm "cluster smoke snapshot"
export PATH="$venv/bin:$PATH" MUJOCO_GL=${MUJOCO_GL:-egl}
# one thread per job (a job has one CPU), and the same for the reference run: values compare exactly
export OMP_NUM_THREADS=1
shiftnorm-pipeline params profile=cluster_smoke >/dev/null
read -r -a grid < <(shiftnorm-pipeline overrides)
seed_frames=$(python -c "import yaml; print(yaml.safe_load(open('params.yaml'))['profile']['train']['agent']['loop']['num_seed_frames'])")
# bad input first: a partition this cluster lacks is one line and exit 2, before anything is submitted
bad=0
shiftnorm-train -m hydra/launcher=slurm hydra.launcher.partition=no_such_partition seed=1 > bad.log 2>&1 || bad=$?
if [ "$bad" -ne 2 ] || ! grep -q "no such Slurm partition" bad.log || [ -e multirun ]; then
    echo "cluster-smoke: FAILED: a missing partition gave exit $bad (want 2, one line, nothing written):" >&2
    cat bad.log >&2; exit 1
fi
echo "cluster-smoke: a missing partition: exit 2, $(cat bad.log)"
launcher=(hydra/launcher=slurm hydra.launcher.partition=grid hydra.launcher.gpus_per_node=0
          hydra.launcher.cpus_per_task=1 hydra.launcher.mem_gb=4 hydra.launcher.timeout_min=30)
echo "cluster-smoke: shiftnorm-train -m ${launcher[*]} mlflow.tracking_uri=$MLFLOW_URI ${grid[*]}"
shiftnorm-train -m "${launcher[@]}" "mlflow.tracking_uri=$MLFLOW_URI" "${grid[@]}" > grid.log 2>&1 &
grid_pid=$!
python "$here/smoke_checks.py" preempt --tracking-uri "$MLFLOW_URI" --after-frame "$seed_frames" \
    --out "$CLUSTER_DIR/preemption.json" \
    || { kill "$grid_pid" 2>/dev/null; tail -20 grid.log; exit 1; }
grid_rc=0
wait "$grid_pid" || grid_rc=$?
[ "$grid_rc" -eq 0 ] || { echo "cluster-smoke: FAILED: the Slurm grid exited $grid_rc" >&2; tail -30 grid.log; exit 1; }
phase "grid on Slurm (4 jobs, one preempted)"

# the preempted cell once more, uninterrupted, into its own experiment (the export must not see it)
read -r agent task seed < <(python -c "import json; c = json.load(open('$CLUSTER_DIR/preemption.json'))['cell']; print(c['agent'], c['task'], c['seed'])")
cell=("${grid[@]:3}")  # the profile's train values, without the three sweeps
shiftnorm-train "agent=$agent" "task=$task" "seed=$seed" "${cell[@]}" "mlflow.tracking_uri=$MLFLOW_URI" \
    mlflow.experiment_name=shiftnorm-reference checkpoint.dir=checkpoints/reference > reference.log 2>&1 \
    || { echo "cluster-smoke: FAILED: the reference run" >&2; tail -20 reference.log; exit 1; }
python "$here/smoke_checks.py" verify --tracking-uri "$MLFLOW_URI" --record "$CLUSTER_DIR/preemption.json" \
    --submitit-dir "$(ls -d multirun/*/.submitit | tail -1)" --reference-experiment shiftnorm-reference
phase "uninterrupted reference run and comparison"

# the server's runs -> the DVC stage outputs -> the report
shiftnorm-pipeline export --tracking-uri "$MLFLOW_URI" --experiment shiftnorm | tee export.log
grep -q "^exported 4 runs" export.log || { echo "cluster-smoke: FAILED: the export did not find 4 runs" >&2; exit 1; }
# the train stages' outputs were made on the cluster, not by dvc: record them as those stages' results
# (`train`: every cell of the foreach group, as the README's recipe 4 writes it)
dvc commit --force train >/dev/null
dvc repro report | tee repro.log
if grep "Running stage" repro.log | grep -v "'report'"; then
    echo "cluster-smoke: FAILED: dvc repro re-ran a train stage after the export" >&2; exit 1
fi
dvc status | tee status.log
grep -q "up to date" status.log || { echo "cluster-smoke: FAILED: the pipeline is not up to date" >&2; exit 1; }
python - <<'PY'
import csv
import json

# Table 2's final-budget row of each agent holds both seeds, i.e. all 4 cells of the grid
final = {r["agent"]: r for r in csv.DictReader(open("report/table2.csv"))
         if r["source"] == "ours" and r["budget"] == "final"}
print("cluster-smoke: Table 2, final budget: " + "; ".join(
    f"{a} {r['task']} {float(r['mean']):.1f} +- {float(r['std']):.1f} (n={r['n']})" for a, r in sorted(final.items())))
assert sorted(final) == ["drqv2", "shiftnorm"] and all(r["n"] == "2" for r in final.values()), final
runs = json.load(open("report/summary.json"))["runs"]
assert runs == {"planned": 4, "complete": 4, "partial": 0, "missing": 0}, runs
PY
phase "export, dvc commit, report"
cp "$CLUSTER_DIR/preemption.json" /tmp/cluster-smoke-preemption.json
echo "cluster-smoke: PASSED in $(($(date +%s) - t0)) s"
