# Everyday commands. `make train` and `make test` work on a fresh machine with the README's prerequisites
# (scripts/check_prereqs.sh checks them first and prints the apt line that installs what is missing).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
ARGS ?=

.PHONY: lock install train test test-fast lint format bench params repro report docker-smoke docker-gpu-build fresh-machine-check cluster-smoke learn-check video-ui-check mutation clean

# Exactly the locked versions (requirements/cpu-dev.txt, hashes checked), then the project itself.
$(BIN)/shiftnorm-train: pyproject.toml requirements/cpu-dev.txt
	@PYTHON=$(PYTHON) bash scripts/check_prereqs.sh
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet --require-hashes -r requirements/cpu-dev.txt
	$(BIN)/pip install --quiet --no-deps -e .
	@touch $@

install: $(BIN)/shiftnorm-train

# Re-resolve requirements/*.txt (exact versions with hashes) from pyproject.toml's ranges (scripts/lock.sh)
lock: install
	UV=$(BIN)/uv bash scripts/lock.sh

# A DrQ-v2 smoke run on CPU (about 1.5 minutes on 2 cores), tracked in ./mlflow.db. Extra Hydra overrides: make train ARGS="seed=2"
train: install
	@PYTHON=$(PYTHON) bash scripts/check_prereqs.sh
	$(BIN)/shiftnorm-train preset=quick $(ARGS)
	@echo "Runs are in ./mlflow.db; browse them with: $(BIN)/mlflow ui --backend-store-uri sqlite:///$(CURDIR)/mlflow.db"

# pytest-xdist: TEST_WORKERS processes, each test file in one of them (its module fixtures built once),
# one OpenMP thread each unless OMP_NUM_THREADS is set (tiny networks gain nothing from a second
# thread; two workers of two threads oversubscribe 2 cores). --durations: the slowest tests, for
# keeping CI under its 45 minutes.
TEST_WORKERS ?= 2
# --no-loadscope-reorder: the files run in the order tests/conftest.py sorts them (the longest first),
# not xdist's (most tests first), which left the longest file for last. -rs: each skip says why.
PYTEST = OMP_NUM_THREADS=$${OMP_NUM_THREADS:-1} $(BIN)/python -m pytest tests -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder -rs
test: install
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(PYTEST) --durations=25

# The inner loop: the unit and value tests, none of the tests marked `system` (they train, start a
# CLI process or a server, install, or run torch.compile); under 3 minutes on 2 cores.
test-fast: install
	$(PYTEST) -m "not system and not learning" --durations=10

lint: install
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests

format: install
	$(BIN)/ruff format src tests
	$(BIN)/ruff check --fix src tests

bench: install
	$(BIN)/shiftnorm-bench $(ARGS)

# The reproduction pipeline (dvc.yaml). `make repro` runs the profile in params.yaml (smoke: ~5 min on
# 2 CPU cores); `make params PROFILE=paper` recomposes params.yaml from conf/ for another profile.
PROFILE ?= smoke
params: install
	$(BIN)/shiftnorm-pipeline params profile=$(PROFILE)

repro: install
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/dvc repro $(ARGS)

report: install
	$(BIN)/shiftnorm-report $(ARGS)

# Build the Docker image and train in it as the non-root user (exit 77: no Docker daemon here). ARGS: extra Hydra overrides
docker-smoke:
	bash scripts/docker_smoke.sh $(ARGS)

# The CUDA image (VARIANT=cuda) built from requirements/cuda.txt on the local Debian base, then checked
# inside without a GPU: CUDA/cuDNN versions, the lock, EGL (docs/docker.md; downloads ~3 GB; not in CI)
docker-gpu-build: install
	bash scripts/docker_gpu_build.sh

# The README followed word for word on a fresh Debian (its apt line, git clone, make train, make
# test-fast) in a container of the Docker smoke's bare base (~10 min; not in CI)
fresh-machine-check:
	bash scripts/fresh_machine_check.sh

# The grid's whole path on real engines: a single-node Slurm and a PostgreSQL-backed MLflow server
# (apt-installed where missing; needs root), the cluster_smoke grid through hydra/launcher=slurm with one
# job preempted by Slurm, export, DVC report (docs/cluster.md; ~5 min on 2 cores; exit 77: cannot run here)
cluster-smoke: install
	bash scripts/cluster/smoke.sh

# Does it learn? DrQ-v2 and ShiftNorm x 5 seeds, the random policy and 4 broken-build controls on
# cartpole_swingup, judged by conf/learn_check.yaml (~8-11 h on 2 AVX2 CPU cores in fp32, 12 of them control runs; it fails at this budget: docs/learning-check.md).
# One agent or control at a time: make learn-check ARGS="--controls blind"; then ARGS="--no-train".
learn-check: install
	$(BIN)/shiftnorm-learn-check --work learn-check $(ARGS)

# Does the installed MLflow UI play an evaluation video? Headless Chromium (apt-get install chromium
# chromium-driver; pip install 'selenium<4.40'), not in CI.
video-ui-check: install
	$(BIN)/python scripts/video_ui_check.py $(ARGS)

# Mutation testing of the update math ([tool.mutmut] in pyproject.toml; docs/testing.md), not in CI.
# Resumable: a second `make mutation` only re-tests what changed. ARGS: mutant names to re-run.
# SHIFTNORM_MUTATION=1 gives every test its own fixtures (mutmut credits a shared one's calls to one test).
mutation: install
	SHIFTNORM_MUTATION=1 OMP_NUM_THREADS=1 $(BIN)/mutmut run --max-children 2 $(ARGS)
	$(BIN)/python scripts/mutation_summary.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
