"""scripts/cluster/claim.sh, which up.sh runs before it starts a cluster: a cluster an earlier run left
behind (its owner was killed, so its EXIT trap never stopped it) is stopped and the run goes on; one in
use is refused in one line and left running. Real processes stand in for the recorded daemons, so the
liveness and start-time reads are the kernel's; no Slurm or PostgreSQL is started here."""

from __future__ import annotations

import os
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts" / "cluster"


def _start_time(pid: int) -> str:
    """Field 22 of /proc/PID/stat, read here independently of common.sh's proc_start."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat[stat.rindex(")") + 2 :].split()[19]


@pytest.fixture
def sleeper() -> Iterator[subprocess.Popen]:
    """A live process to record as a daemon or an owner, reaped as soon as it dies (a zombie would
    still answer kill -0)."""
    proc = subprocess.Popen(["sleep", "300"])
    threading.Thread(target=proc.wait, daemon=True).start()
    yield proc
    proc.kill()


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def _claim(cluster: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "SHIFTNORM_CLUSTER_DIR": str(cluster)}
    return subprocess.run(
        ["bash", str(SCRIPTS / "claim.sh")], env=env, capture_output=True, text=True, timeout=60
    )


def _record(cluster: Path, daemons: list[tuple[str, int]], owner: str | None) -> None:
    cluster.mkdir()
    (cluster / "pids").write_text("".join(f"{name} {pid}\n" for name, pid in daemons))
    if owner is not None:
        (cluster / "owner").write_text(owner + "\n")


def test_a_cluster_whose_owner_was_killed_is_stopped_and_the_run_goes_on(tmp_path: Path, sleeper) -> None:
    """The CI failure of 2026-12-22: a smoke killed mid-run left its record and a live daemon; the
    next run's up.sh refused. Now the daemon is stopped, the record removed, exit 0."""
    cluster = tmp_path / "cluster"
    dead = _dead_pid()
    _record(cluster, [("munged", sleeper.pid)], owner=f"{dead} 12345")
    done = _claim(cluster)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"its owner, process {dead}, is gone" in done.stdout and "stopping it" in done.stdout
    sleeper.wait(timeout=15)  # stopped by down.sh's SIGTERM
    assert not (cluster / "pids").exists() and not (cluster / "owner").exists()


def test_an_owner_pid_now_held_by_another_process_does_not_keep_a_left_cluster(
    tmp_path: Path, sleeper
) -> None:
    """The recorded owner's pid is alive but started at another time: another process got the pid, so
    the cluster was still left behind."""
    cluster = tmp_path / "cluster"
    wrong_start = str(int(_start_time(os.getpid())) + 1)
    _record(cluster, [], owner=f"{os.getpid()} {wrong_start}")
    done = _claim(cluster)
    assert done.returncode == 0, done.stdout + done.stderr
    assert not (cluster / "pids").exists()


def test_a_cluster_whose_owner_runs_is_refused_in_one_line_and_left_running(tmp_path: Path, sleeper) -> None:
    cluster = tmp_path / "cluster"
    daemon = subprocess.Popen(["sleep", "300"])
    try:
        _record(cluster, [("munged", daemon.pid)], owner=f"{sleeper.pid} {_start_time(sleeper.pid)}")
        done = _claim(cluster)
        assert done.returncode == 1
        lines = done.stdout.strip().splitlines()
        assert len(lines) == 1 and f"in use by process {sleeper.pid}" in lines[0], done.stdout
        assert daemon.poll() is None and (cluster / "pids").exists() and (cluster / "owner").exists()
    finally:
        daemon.kill()
        daemon.wait()


def test_a_cluster_started_by_hand_is_in_use_while_a_daemon_of_it_runs(tmp_path: Path, sleeper) -> None:
    cluster = tmp_path / "cluster"
    _record(cluster, [("munged", _dead_pid()), ("slurmctld-like", sleeper.pid)], owner=None)
    done = _claim(cluster)
    assert done.returncode == 1 and f"pid {sleeper.pid}" in done.stdout, done.stdout
    assert sleeper.poll() is None and (cluster / "pids").exists()


def test_a_cluster_started_by_hand_whose_daemons_all_died_is_cleared(tmp_path: Path) -> None:
    cluster = tmp_path / "cluster"
    _record(cluster, [("munged", _dead_pid())], owner=None)
    done = _claim(cluster)
    assert done.returncode == 0 and "none of its daemons runs" in done.stdout, done.stdout
    assert not (cluster / "pids").exists()


def test_nothing_recorded_is_nothing_to_do(tmp_path: Path) -> None:
    done = _claim(tmp_path / "absent")
    assert done.returncode == 0 and done.stdout == "", done.stdout


def test_proc_start_reads_the_kernel_start_time_of_a_process_whose_name_has_spaces(tmp_path: Path) -> None:
    """common.sh's proc_start against /proc read here: a command name with spaces and a parenthesis
    must not shift the fields."""
    odd = tmp_path / "a b) c"
    odd.symlink_to("/bin/sleep")
    proc = subprocess.Popen([str(odd), "300"])
    try:
        got = subprocess.run(
            ["bash", "-c", f"source {SCRIPTS / 'common.sh'}; proc_start {proc.pid}"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        assert got == _start_time(proc.pid)
    finally:
        proc.kill()
        proc.wait()
