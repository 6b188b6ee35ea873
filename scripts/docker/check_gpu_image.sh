#!/usr/bin/env bash
# The CUDA image's checks (scripts/docker_gpu_build.sh), inside the image without a GPU: torch's
# version and the CUDA and cuDNN versions it was built with and loads, every installed distribution
# against requirements/cuda.txt, and one 84x84 frame rendered through EGL (Mesa on the CPU here; with
# --gpus, NVIDIA's EGL), and a tiny training on the CPU. Writes $1 (JSON) for tests/test_docker_gpu_image.py.
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
out=$1
# one container per check, so that a crash names its check
run_py() { # name: the Python program on stdin prints one JSON object
    local name=$1 rc=0
    docker run --rm -i --network none --entrypoint python -v "$REPO/requirements:/tmp/requirements:ro" \
        "$IMAGE" - >"$out.$name" 2>"$LOGS/gpu-check-$name.log" || rc=$?
    [ "$rc" = 0 ] || { show_log "$LOGS/gpu-check-$name.log" 30; die "the $name check in $IMAGE exited $rc"; }
}
run_py torch <<'PY'
import json

import torch

print(json.dumps({
    "torch": torch.__version__,
    "cuda": torch.version.cuda,
    "cudnn": torch.backends.cudnn.version(),
    "cuda_available": torch.cuda.is_available(),
}))
PY
run_py lock <<'PY'
import json, re
from importlib import metadata

locked = dict(re.findall(r"^([A-Za-z0-9_.\-\[\]]+)==([^ \\]+)", open("/tmp/requirements/cuda.txt").read(), re.M))
norm = lambda n: re.sub(r"[-_.]+", "-", n).lower()
installed = {norm(d.metadata["Name"]): d.version for d in metadata.distributions()}
mismatched = {n: [v, installed.get(norm(n))] for n, v in locked.items() if installed.get(norm(n)) != v}
print(json.dumps({"locked": len(locked), "mismatched": mismatched}))
PY
# shiftnorm.train first, as in training: it imports lightning, hence triton. Triton imported after
# Mesa's llvmpipe has rendered segfaults here (both bring an LLVM; found by this check).
run_py render <<'PY'
import json

import numpy as np

import shiftnorm.train  # noqa: F401
from shiftnorm.bench.machine import gl_renderer
from shiftnorm.envs.dmc import DMCPixels

frame = DMCPixels("cartpole_swingup", seed=1).reset().frame.transpose(1, 2, 0)  # the newest RGB frame
print(json.dumps({
    "frame_shape": list(frame.shape),
    "frame_std": float(np.asarray(frame, dtype=np.float64).std()),
    "gl_renderer": gl_renderer(),
}))
PY
# a tiny training run on the CPU, through the image's entrypoint as a user runs it
train_log=$LOGS/gpu-check-train.log
rc=0
docker run --rm --network none "$IMAGE" preset=quick trainer.accelerator=cpu >"$train_log" 2>&1 || rc=$?
[ "$rc" = 0 ] || { show_log "$train_log" 30; die "the tiny training in $IMAGE exited $rc"; }
summary=$(grep -a -o 'FINISHED at [0-9/]* frames[^;]*' "$train_log" | tail -n 1)
python3 -c 'import json, sys; print(json.dumps({"train_summary": sys.argv[1]}))' "$summary" >"$out.train"
python3 -c 'import json, sys; print(json.dumps({k: v for f in sys.argv[1:] for k, v in json.load(open(f)).items()}))' \
    "$out.torch" "$out.lock" "$out.render" "$out.train" >"$out"
note "($(cat "$out"))"
