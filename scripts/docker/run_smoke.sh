#!/usr/bin/env bash
# Step 7 of the Docker smoke: a tiny DrQ-v2 training in a container of the built image, as its
# non-root user, with DATA_DIR (a host folder, handed over to that user) mounted at /work/data,
# the image's working directory: the MLflow store (mlflow.db, mlruns/) lands there for the host-side
# checks (tests/test_docker_smoke_outputs.py).
#
# The training: the quick preset cut to 800 frames (100 env steps of cartpole_swingup, the last 50
# with an update every 2), tiny MLPs, one evaluation episode (at frame 0). OVERRIDES are appended as
# further Hydra overrides.
#
# Usage: run_smoke.sh DATA_DIR [OVERRIDES...]. Exit status: 0 the training finished; else failed.
# Environment: SMOKE_CONTAINER (the container's name; the orchestrator removes it if interrupted),
# SHIFTNORM_DOCKER_THREADS (OMP_NUM_THREADS of the training, default 1).
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
[ -d "${1:-}" ] || die "usage: run_smoke.sh DATA_DIR [OVERRIDES...] (DATA_DIR must exist)"
DATA=$1
shift
CONTAINER=${SMOKE_CONTAINER:-shiftnorm-smoke-$$}

TRAIN_ARGS=(
    preset=quick task.num_train_frames=800 agent.loop.num_seed_frames=400 agent.replay.batch_size=8
    agent.replay.capacity=5000 agent.model.hidden_dim=32 agent.model.feature_dim=16
    agent.model.num_expl_steps=50 eval_every_frames=800 num_eval_episodes=1 "$@"
)

image_user
chown "$IMAGE_UID:$IMAGE_GID" "$DATA"
log "docker run --network none -v $DATA:/work/data $IMAGE shiftnorm-train ${TRAIN_ARGS[*]}"
# One OpenMP thread: on a 2-core machine that other jobs also load, torch's default of one thread
# per core spins and slows a run like this one 2-3 times (83 s against 207 s measured here).
if ! timeout 600 docker run --name "$CONTAINER" --rm --network none -v "$DATA:/work/data" \
    -e "OMP_NUM_THREADS=${SHIFTNORM_DOCKER_THREADS:-1}" \
    "$IMAGE" shiftnorm-train "${TRAIN_ARGS[@]}" >"$LOGS/train.log" 2>&1; then
    show_log "$LOGS/train.log" 60
    die "the smoke training failed in the container (log: $LOGS/train.log)"
fi
