"""The CUDA image's checks, read from what ``scripts/docker/check_gpu_image.sh`` measured inside it
(``make docker-gpu-build`` runs them; marked ``docker``, so ``make test`` skips them).

Inside the image, without a GPU: torch is the lock's CUDA build and loads its CUDA and cuDNN, every
installed distribution is the locked version, and EGL renders a real frame on the CPU.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.docker
ROOT = Path(__file__).resolve().parents[1]
RESULT = os.environ.get("SHIFTNORM_DOCKER_GPU_RESULT")


@pytest.fixture(scope="module")
def measured() -> dict:
    if not RESULT:
        pytest.skip("SHIFTNORM_DOCKER_GPU_RESULT is not set: scripts/docker_gpu_build.sh runs these")
    return json.loads(Path(RESULT).read_text())


def _locked(name: str) -> str:
    return re.search(rf"^{name}==(\S+)", (ROOT / "requirements" / "cuda.txt").read_text(), re.M).group(1)


def test_torch_is_the_locked_cuda_build_and_loads_cuda_and_cudnn(measured):
    # PyPI's CUDA wheel is distribution 2.13.0 whose torch.__version__ carries the CUDA tag (+cu130)
    assert measured["torch"].split("+")[0] == _locked("torch") and "+cpu" not in measured["torch"]
    assert re.fullmatch(r"1[2-9]\.\d+", measured["cuda"]), measured["cuda"]  # CUDA 12.x/13.x, not None
    assert isinstance(measured["cudnn"], int) and measured["cudnn"] >= 90000  # cuDNN 9, loaded
    assert measured["cuda_available"] is False  # built and checked where no GPU is


def test_every_installed_version_is_the_locked_one(measured):
    assert measured["locked"] >= 150 and measured["mismatched"] == {}


def test_egl_renders_a_real_frame_on_the_cpu(measured):
    assert measured["frame_shape"] == [84, 84, 3] and measured["frame_std"] > 5.0
    assert "llvmpipe" in measured["gl_renderer"]


def test_a_tiny_training_finishes_in_the_image_on_the_cpu(measured):
    assert re.fullmatch(
        r"FINISHED at 2000/2000 frames after \S+ \([\d.]+ frames/s\)", measured["train_summary"]
    )
