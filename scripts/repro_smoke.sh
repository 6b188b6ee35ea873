#!/usr/bin/env bash
# The reproduction pipeline end to end: `dvc repro` of the committed profile (smoke), then the checks
# a user would make: the report's files and figures exist, `dvc metrics show` and `dvc plots show`
# work on the outputs. Run from a clone with the venv built (`make install`). Prints wall times.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl} PATH="$PWD/.venv/bin:$PATH"
profile=$(python -c "import yaml; print(yaml.safe_load(open('params.yaml'))['profile']['name'])")
t0=$(date +%s)
dvc repro
t1=$(date +%s)
echo "repro-smoke: dvc repro of profile $profile took $((t1 - t0)) s"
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
PY
dvc metrics show | tee /tmp/repro-smoke-metrics.txt
grep -q "final_eval_return" /tmp/repro-smoke-metrics.txt || { echo "repro-smoke: FAILED: no run metrics" >&2; exit 1; }
dvc plots show --out /tmp/repro-smoke-plots >/dev/null
[ -s /tmp/repro-smoke-plots/index.html ] || { echo "repro-smoke: FAILED: dvc plots show wrote nothing" >&2; exit 1; }
dvc status | grep -q "up to date" || { echo "repro-smoke: FAILED: pipeline not up to date after repro" >&2; dvc status; exit 1; }
echo "repro-smoke: PASSED in $(($(date +%s) - t0)) s"
