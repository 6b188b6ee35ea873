#!/usr/bin/env bash
# `make lock`: the whole dependency tree, exact versions with hashes, from pyproject.toml's ranges.
#   requirements/cpu-dev.txt  what `make install` (and so CI) installs: [dev] extras, torch's CPU build
#   requirements/cpu.txt      the CPU Docker image: the runtime dependencies, the same versions
#   requirements/cuda.txt     the CUDA Docker image: the same, with PyPI's torch (the CUDA build)
# torch's CPU build comes from $TORCH_CPU_WHEELS (a folder of wheels, e.g. this machine's /opt/wheels)
# or else PyTorch's CPU index. Needs uv (in the [dev] extras). Review the diff, then commit it.
set -euo pipefail
cd "$(dirname "$0")/.."
uv=${UV:-.venv/bin/uv}
torch_version=2.13.0  # pyproject.toml's upper bound: the version every lock takes
common=(--generate-hashes --python-version 3.11 --python-platform x86_64-manylinux_2_28 --no-header --quiet)
if [ -d "${TORCH_CPU_WHEELS:-/opt/wheels}" ]; then
    cpu_source=(--find-links "${TORCH_CPU_WHEELS:-/opt/wheels}")
else
    cpu_source=(--extra-index-url https://download.pytorch.org/whl/cpu --index-strategy unsafe-best-match)
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "torch==${torch_version}+cpu" > "$tmp/torch-cpu.txt"
"$uv" pip compile pyproject.toml --extra dev "${common[@]}" "${cpu_source[@]}" \
    --override "$tmp/torch-cpu.txt" -o requirements/cpu-dev.txt
# the runtime locks take their versions from the dev lock: one set of versions everywhere
grep -E '^[A-Za-z0-9].*==' requirements/cpu-dev.txt | sed 's/ .*//' > "$tmp/pins.txt"
"$uv" pip compile pyproject.toml "${common[@]}" "${cpu_source[@]}" --override "$tmp/torch-cpu.txt" \
    --constraint "$tmp/pins.txt" -o requirements/cpu.txt
grep -v '^torch==' "$tmp/pins.txt" > "$tmp/pins-no-torch.txt"
echo "torch==${torch_version}" > "$tmp/torch-cuda.txt"
"$uv" pip compile pyproject.toml "${common[@]}" --override "$tmp/torch-cuda.txt" \
    --constraint "$tmp/pins-no-torch.txt" -o requirements/cuda.txt
for f in requirements/cpu-dev.txt requirements/cpu.txt requirements/cuda.txt; do
    echo "lock: $f: $(grep -cE '^[A-Za-z0-9].*==' "$f") packages"
done
