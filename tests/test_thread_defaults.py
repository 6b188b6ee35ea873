"""The entry points' OpenMP default: idle threads sleep (PASSIVE) unless the user chose a policy."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from shiftnorm.bench.cli import parse_args
from shiftnorm.bench.threads import _child_command

PROBE = "import shiftnorm.train, os; print(os.environ['OMP_WAIT_POLICY'])"


@pytest.mark.parametrize(("given", "expected"), [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_wait_policy_default_is_passive_and_a_users_choice_wins(given, expected):
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if given is not None:
        env["OMP_WAIT_POLICY"] = given
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == expected


@pytest.mark.system
def test_wait_policy_check_runs_the_bench_with_flags_it_accepts(tmp_path: Path):
    command = _child_command("drqv2", "cartpole_swingup", 64, 3, tmp_path / "out.json")
    assert command[1:3] == ["-m", "shiftnorm.bench"]
    args = parse_args(command[3:])
    assert (args.agents, args.modes, args.e2e_modes, args.batch_size) == ("drqv2", "fp32", "fp32", 64)
    assert args.skip == "env,replay" and not args.wait_policy_check  # a child never recurses


@pytest.mark.parametrize("threads", ["1", "2"])
def test_a_run_records_the_threads_torch_runs_on_as_omp_num_threads_sets_them(threads):
    """env.torch_threads (runtime/environment.py) is the count the update ran with, read in a fresh
    process as shiftnorm-train sees it: the learning check's 1- and 2-thread runs are told apart by it."""
    probe = (
        "import shiftnorm.train, torch; from shiftnorm.runtime.environment import describe; "
        "print(describe()[0]['torch_threads'], torch.get_num_threads())"
    )
    env = {**os.environ, "OMP_NUM_THREADS": threads}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == [threads, threads]
