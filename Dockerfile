# shiftnorm training image: DrQ-v2 / ShiftNorm on dm_control, headless EGL, MLflow on a volume.
#
#   docker build -t shiftnorm .                               # CPU: debian:bookworm-slim, torch +cpu, Mesa EGL
#   docker build -t shiftnorm:cuda --build-arg VARIANT=cuda . # CUDA: nvidia/cuda base, torch's CUDA build from PyPI
#   mkdir -p data && sudo chown 1000:1000 data                # the image runs as uid:gid 1000:1000
#   docker run --rm -v "$PWD/data:/work/data" shiftnorm shiftnorm-train agent=drqv2 preset=quick
#   docker run --rm --gpus all -v "$PWD/data:/work/data" shiftnorm:cuda shiftnorm-train task=walker_walk
#   docker run --rm shiftnorm                                 # prints shiftnorm-train --help
#
# Needs BuildKit (the default builder since Docker 23; with Docker 20.10 set DOCKER_BUILDKIT=1) for
# RUN --mount. There is deliberately no "syntax" directive: the builder's own frontend is used, so
# nothing is pulled for it.
#
# Build arguments:
#   VARIANT          cpu (default) or cuda: picks the base stage below
#   CPU_BASE_IMAGE   base of the cpu variant (default debian:bookworm-slim)
#   CUDA_BASE_IMAGE  base of the cuda variant (default nvidia/cuda:13.0.0-base-ubuntu24.04; PyPI's
#                    torch 2.13 is built for CUDA 13 and brings its CUDA libraries as wheels, so the
#                    small "base" flavour is enough: it sets NVIDIA_REQUIRE_CUDA for the driver check)
#   TORCH_INDEX_URL  extra pip index; "auto" (default): PyTorch's CPU index for cpu (its 2.x.y+cpu
#                    torch sorts above PyPI's CUDA build), none for cuda; "" for none; or a URL
#   APP_UID/APP_GID  uid/gid of the non-root user "shiftnorm" (default 1000/1000)
#   GIT_COMMIT       recorded as the org.opencontainers.image.revision label
#
# Offline builds: put wheels for every dependency (plus setuptools) into docker/wheels/ and pip
# installs from them alone (--no-index); scripts/docker_smoke.sh does this. Otherwise from the index.
#
# Volume: /work/data is the working directory, so the default MLflow store
# (sqlite:///work/data/mlflow.db, artifacts in /work/data/mlruns), runs/, checkpoints/ and multirun/
# all land on the mounted volume. MLFLOW_TRACKING_URI still points runs at a server instead.

ARG VARIANT=cpu
ARG CPU_BASE_IMAGE=debian:bookworm-slim
ARG CUDA_BASE_IMAGE=nvidia/cuda:13.0.0-base-ubuntu24.04

FROM ${CPU_BASE_IMAGE} AS base-cpu

FROM ${CUDA_BASE_IMAGE} AS base-cuda
# graphics: the NVIDIA container toolkit then mounts libEGL_nvidia into the container; this glvnd
# vendor file (the one NVIDIA's own OpenGL images carry) makes libglvnd's libEGL pick it, so MuJoCo
# renders on the GPU. Without a GPU, or without graphics, glvnd falls back to Mesa.
ENV NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility,graphics
RUN mkdir -p /usr/share/glvnd/egl_vendor.d \
 && printf '{"file_format_version": "1.0.0", "ICD": {"library_path": "libEGL_nvidia.so.0"}}\n' \
      > /usr/share/glvnd/egl_vendor.d/10_nvidia.json

FROM base-${VARIANT}
ARG VARIANT
ARG APP_UID=1000
ARG APP_GID=1000

# Python, headless EGL (libglvnd + Mesa: the smallest set with which MuJoCo's EGL backend works on
# the CPU), tini as PID 1 (forwards SIGTERM/SIGINT, reaps children).
ARG DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      ca-certificates python3 python3-venv libegl1 libgl1-mesa-dri libopengl0 tini \
 && apt-get clean \
 && rm -rf /var/lib/apt/lists/*

# The non-root user (a base image's own user with that uid, e.g. ubuntu's, makes way) and the volume.
RUN set -eu; \
    if u=$(getent passwd "$APP_UID" | cut -d: -f1) && [ -n "$u" ]; then userdel "$u"; rm -rf "/home/$u"; fi; \
    if g=$(getent group "$APP_GID" | cut -d: -f1) && [ -n "$g" ]; then groupdel "$g"; fi; \
    groupadd --gid "$APP_GID" shiftnorm; \
    useradd --uid "$APP_UID" --gid "$APP_GID" --create-home --shell /bin/bash shiftnorm; \
    mkdir -p /work/data; \
    chown "$APP_UID:$APP_GID" /work/data

# MUJOCO_GL=egl: headless rendering (Mesa on the CPU, NVIDIA's EGL in the cuda variant with --gpus).
# GIT_PYTHON_REFRESH=quiet: the image has no git (nor a .git), and MLflow's GitPython warns at length.
ENV VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=egl \
    PYOPENGL_PLATFORM=egl \
    PYTHONUNBUFFERED=1 \
    GIT_PYTHON_REFRESH=quiet
RUN python3 -m venv /opt/venv

# Dependencies only: exactly the lock of this variant (requirements/cpu.txt or cuda.txt, `make lock`),
# so that a change to the code, the configs or the README does not reinstall them.
ARG TORCH_INDEX_URL=auto
RUN --mount=type=bind,source=requirements,target=/tmp/build/requirements \
    --mount=type=bind,source=docker/pip-install.sh,target=/tmp/build/pip-install.sh \
    --mount=type=bind,source=docker/wheels,target=/wheels \
    --mount=type=cache,target=/root/.cache/pip,sharing=locked \
    sh /tmp/build/pip-install.sh --lock "/tmp/build/requirements/${VARIANT}.txt"

# The project itself, a regular (non-editable) install, as `pip install .` makes it: setup.py ships
# conf/ inside the package (shiftnorm/_conf), so nothing of the source tree is kept in the image.
COPY pyproject.toml setup.py MANIFEST.in README.md /tmp/shiftnorm/
COPY conf /tmp/shiftnorm/conf
COPY src /tmp/shiftnorm/src
RUN --mount=type=bind,source=docker/pip-install.sh,target=/tmp/build/pip-install.sh \
    --mount=type=bind,source=docker/wheels,target=/wheels \
    --mount=type=cache,target=/root/.cache/pip,sharing=locked \
    sh /tmp/build/pip-install.sh --no-deps /tmp/shiftnorm \
 && rm -rf /tmp/shiftnorm \
 && cd / \
 && shiftnorm-train --help > /dev/null

COPY docker/entrypoint.sh /usr/local/bin/shiftnorm-entrypoint
RUN chmod 0755 /usr/local/bin/shiftnorm-entrypoint

USER ${APP_UID}:${APP_GID}
WORKDIR /work/data
VOLUME ["/work/data"]

# `docker run IMAGE shiftnorm-train ARGS` runs ARGS as given; `docker run IMAGE key=value ...` (Hydra
# overrides or flags) prepends shiftnorm-train; `docker run IMAGE` alone prints its help.
ENTRYPOINT ["tini", "--", "shiftnorm-entrypoint"]
CMD ["shiftnorm-train", "--help"]

ARG GIT_COMMIT=unknown
LABEL org.opencontainers.image.title="shiftnorm" \
      org.opencontainers.image.description="DrQ-v2 / ShiftNorm pixel RL on dm_control (PyTorch Lightning, MLflow, Hydra)" \
      org.opencontainers.image.revision="${GIT_COMMIT}" \
      io.shiftnorm.variant="${VARIANT}"
# the image has no .git: MLflow's git_commit tag comes from here
ENV SHIFTNORM_GIT_COMMIT=${GIT_COMMIT}
