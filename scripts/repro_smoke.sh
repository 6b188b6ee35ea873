#!/usr/bin/env bash
# The reproduction pipeline end to end, as docs/pipeline.md tells users to run it: `dvc exp run -S
# profile=<committed profile>` (DVC composes params.yaml from conf/), then the checks a user would
# make: the report's files and figures exist, `dvc exp show`, `dvc metrics show` and `dvc plots show`
# work on the outputs, `dvc repro` then has nothing to do, and an edit of a report-only file marks
# only the report stage changed. Run from a git clone with the venv built (`make install`).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl} PATH="$PWD/.venv/bin:$PATH"
profile=$(python -c "import yaml; print(yaml.safe_load(open('params.yaml'))['profile']['name'])")
# dvc exp run records the experiment as a git commit: it needs an identity (only set if missing)
git config user.name >/dev/null || git config user.name "repro smoke"
git config user.email >/dev/null || git config user.email "repro-smoke@localhost"
t0=$(date +%s)
dvc exp run -S "profile=$profile"
t1=$(date +%s)
echo "repro-smoke: dvc exp run -S profile=$profile took $((t1 - t0)) s"
dvc exp show --no-pager --md | tee /tmp/repro-smoke-exp.txt
grep -q "final_eval_return" /tmp/repro-smoke-exp.txt || { echo "repro-smoke: FAILED: dvc exp show has no run metrics" >&2; exit 1; }
dvc repro | tee /tmp/repro-smoke-repro.txt
if grep -q "Running stage" /tmp/repro-smoke-repro.txt; then
    echo "repro-smoke: FAILED: dvc repro re-ran stages after dvc exp run" >&2; exit 1
fi
for f in report/README.md report/table2.md report/table2.csv report/iqm.csv report/summary.json \
    report/curves.csv report/figures/learning_curves.png; do
    [ -s "$f" ] || { echo "repro-smoke: FAILED: $f is missing or empty" >&2; exit 1; }
done
python - <<'PY'
from pathlib import Path

pngs = sorted(Path("report/figures").glob("*.png"))
bad = [p for p in pngs if p.read_bytes()[:8] != b"\x89PNG\r\n\x1a\n"]
assert pngs and not bad, f"not PNG files: {bad}"
print(f"repro-smoke: {len(pngs)} PNG figures: {', '.join(p.name for p in pngs)}")
# what a reader looks at: per (agent, task) a frame strip of the final evaluation video, and each
# ShiftNorm run's return + shift figure, all linked from the page
page = Path("report/README.md").read_text()
for name in ("frames_drqv2-cartpole_swingup.png", "frames_shiftnorm-cartpole_swingup.png",
             "shift_shiftnorm-cartpole_swingup-s1.png"):
    assert Path("report/figures", name).is_file() and f"(figures/{name})" in page, f"{name} not shown"
assert "[MLflow run](" in page, "no MLflow run link on the page"
PY
dvc metrics show | tee /tmp/repro-smoke-metrics.txt
grep -q "final_eval_return" /tmp/repro-smoke-metrics.txt || { echo "repro-smoke: FAILED: no run metrics" >&2; exit 1; }
dvc plots show --out /tmp/repro-smoke-plots >/dev/null
[ -s /tmp/repro-smoke-plots/index.html ] || { echo "repro-smoke: FAILED: dvc plots show wrote nothing" >&2; exit 1; }
dvc status | grep -q "up to date" || { echo "repro-smoke: FAILED: pipeline not up to date after repro" >&2; dvc status; exit 1; }
# a report-only edit invalidates the report stage and no training (dvc.yaml's deps are exact)
page=src/shiftnorm/report/page.py
cp "$page" /tmp/repro-smoke-page.py
echo "# a report-only edit" >> "$page"
dvc status --json > /tmp/repro-smoke-status.json
cp /tmp/repro-smoke-page.py "$page"
python - <<'PY'
import json

changed = sorted(json.load(open("/tmp/repro-smoke-status.json")))
print(f"repro-smoke: dvc status after a report-only edit: changed stages {changed}")
assert changed == ["report"], changed
PY
dvc status | grep -q "up to date" || { echo "repro-smoke: FAILED: not up to date after undoing the edit" >&2; exit 1; }
echo "repro-smoke: PASSED in $(($(date +%s) - t0)) s"
