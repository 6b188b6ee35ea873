"""Bad input fails before anything is written: one line naming the key, exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from shiftnorm.train import run

from .conftest import TINY, compose_config

BAD = [
    (["agent.model.lr=-1"], "agent.model.lr=-1: allowed a number > 0"),
    (["agent.model.lr=abc"], "agent.model.lr='abc'"),
    (["agent.replay.batch_size=0"], "agent.replay.batch_size=0: allowed an integer > 0"),
    (["agent.replay.nstep=0"], "agent.replay.nstep=0"),
    (["task.action_repeat=0"], "task.action_repeat=0"),
    (
        ["task.num_train_frames=1001"],
        "task.num_train_frames=1001: must be a multiple of task.action_repeat=2",
    ),
    (["eval_every_frames=-5"], "eval_every_frames=-5: allowed an integer >= 0"),
    (["agent.loop.num_seed_frames=5000"], "agent.loop.num_seed_frames=5000: must be < task.num_train_frames"),
    (["agent.replay.capacity=4"], "agent.replay.capacity=4: must be >= agent.replay.batch_size=8"),
    (["+agent.model.hiden_dim=3"], "agent.model.hiden_dim: unknown key for DrQV2"),
    (["+bogus=1"], "bogus: unknown key"),
    (["task.name=cartpole_nope"], "task.name='cartpole_nope': unknown task"),
    (["task.camera_id=7"], "task.camera_id=7: cartpole_swingup has cameras 0..1"),
    (["trainer.precision=8-bit"], "trainer.precision='8-bit'"),
    (["perf.channels_last=1"], "perf.channels_last=1: allowed true or false"),
    (["perf.compile=yes"], "perf.compile='yes': allowed true or false"),
    (
        ["perf.compile_mode=fast"],
        "perf.compile_mode='fast': allowed default, reduce-overhead, max-autotune, max-autotune-no-cud",
    ),
    (["perf.replay_frames=gpu"], "perf.replay_frames='gpu': allowed host, pinned, device"),
    (["env.render.shadows=0"], "env.render.shadows=0: allowed true or false"),
    (["+env.render.fog=false"], "env.render.fog: unknown key (allowed here: multisampling, reflections"),
    (["agent=shiftnorm", "agent.model.num_views=0"], "agent.model.num_views=0"),
    # types of nested values and of the agent's own keys (its __init__ annotations)
    (
        ["agent.model.stddev_schedule='linear(1.0,0.1,500000)'"],
        "agent.model.stddev_schedule='linear(1.0,0.1,500000)': allowed a mapping",
    ),
    (["task.stddev_schedule.init=abc"], "task.stddev_schedule.init='abc': allowed a number > 0"),
    (["task.stddev_schedule=fast"], "task.stddev_schedule='fast': allowed a mapping"),
    (
        ["agent=shiftnorm", "agent.model.use_similarity_eq8=1"],
        "agent.model.use_similarity_eq8=1: allowed true or false",
    ),
    (
        ["agent=sac", "agent.model.log_std_bounds=[-10]"],
        "agent.model.log_std_bounds=[-10]: allowed a list of 2",
    ),
    (
        ["agent=sac", "agent.model.target_entropy=high"],
        "agent.model.target_entropy='high': allowed a number or null",
    ),
    (["agent.replay=5"], "agent.replay=5: allowed a mapping"),
    # values whose effect would show only later
    (
        ["agent.loop.num_seed_frames=0"],
        "agent.loop.num_seed_frames=0: the first update comes after 2 env steps, too few for a 3-step "
        "transition (agent.replay.nstep); allowed: at least 2 frames",
    ),
    (
        ["task.action_repeat=500", "task.num_train_frames=2000", "agent.loop.num_seed_frames=500"],
        "agent.replay.nstep=3: longer than an episode (2 env steps",
    ),
    (
        ["agent.replay.capacity=100000000", "task.num_train_frames=200000000"],
        "agent.replay.capacity=100000000: the replay's frames would take 1971.4 GiB",
    ),
    (
        ["eval_every_frames=2000"],
        "eval_every_frames=2000: above task.num_train_frames=1000, so only the untrained",
    ),
    (
        ["checkpoint.every_frames=2000"],
        "checkpoint.every_frames=2000: above task.num_train_frames=1000, so no periodic",
    ),
    (
        ["log_every_frames=1200"],
        "log_every_frames=1200: above task.num_train_frames=1000, so no train/* metric",
    ),
    (["mlflow.tracking_uri=http://127.0.0.1:9"], "MLflow tracking server http://127.0.0.1:9 is unreachable"),
    (["resume=/nonexistent/run"], "resume=/nonexistent/run: no such checkpoint file or folder"),
]


def _listing(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


@pytest.mark.parametrize(("overrides", "message"), BAD, ids=[" ".join(o) for o, _ in BAD])
def test_bad_config_exits_2_with_one_line_and_writes_nothing(overrides, message, in_tmp, capsys):
    cfg = compose_config([*TINY, *overrides])
    with pytest.raises(SystemExit) as exit_info:
        run(cfg, in_tmp)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert "Traceback" not in err
    assert _listing(in_tmp) == []  # no mlflow.db, no runs/, no checkpoints/


def test_garbage_checkpoint_is_refused_and_left_untouched(in_tmp, capsys):
    bad = in_tmp / "frame-000000001000.ckpt"
    bad.write_bytes(b"not a checkpoint")
    cfg = compose_config([*TINY, f"resume={bad}"])
    with pytest.raises(SystemExit) as exit_info:
        run(cfg, in_tmp)
    assert exit_info.value.code == 2
    assert "is not a readable checkpoint" in capsys.readouterr().err
    assert bad.read_bytes() == b"not a checkpoint"
    assert _listing(in_tmp) == ["frame-000000001000.ckpt"]


@pytest.mark.system
def test_cli_prints_one_line_per_error_without_traceback(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    proc = subprocess.run(
        [sys.executable, "-m", "shiftnorm.train", "agent.model.lr=0", "agent.replay.batch_size=-3"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.startswith("shiftnorm-train:")]
    assert lines == [
        "shiftnorm-train: invalid config: agent.replay.batch_size=-3: allowed an integer > 0",
        "shiftnorm-train: invalid config: agent.model.lr=0: allowed a number > 0",
    ]
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_resume_may_change_execution_modes_but_not_rendering():
    from shiftnorm.train import _flat, resume_mismatches

    full = [*TINY, "env.render.shadows=true", "env.render.reflections=true", "env.render.multisampling=true"]
    saved = _flat(compose_config(full))
    fast_modes = ["perf.channels_last=true", "perf.compile=true", "perf.replay_frames=device"]
    fast = compose_config([*full, *fast_modes])
    assert resume_mismatches(fast, saved) == []
    cheap = compose_config([*full, "env.render.shadows=false"])
    assert resume_mismatches(cheap, saved) == ["env.render.shadows: checkpoint True, now False"]
    # a checkpoint written before env.render existed ran with every effect on
    older = {k: v for k, v in saved.items() if not k.startswith(("env.render", "perf"))}
    assert resume_mismatches(compose_config(full), older) == []
    assert resume_mismatches(cheap, older) == ["env.render.shadows: checkpoint True, now False"]


_HYDRA_COULD_NOT = "Hydra could not compose the config (above); nothing was written"


@pytest.mark.parametrize(
    ("override", "listing", "last_line"),
    [
        (
            "agent=drqv3",
            "Could not find 'agent/drqv3'",
            "agent=drqv3: no such agent; choose one of ddpg, drqv2, random, sac, shiftnorm, "
            "shiftnorm_critic, shiftnorm_hdist, shiftnorm_xstats (nothing was written)",
        ),
        (
            "task=not_a_task",
            "Could not find 'task/not_a_task'",
            "task=not_a_task: no such task; choose one of cartpole_swingup, cheetah_run, finger_spin, "
            "hopper_hop, pendulum_swingup, point_mass_dense, quadruped_walk, reacher_dense, reacher_easy, "
            "walker_run, walker_walk (nothing was written)",
        ),
        ("agent.model.lr=[1", "no viable alternative at input '[1'", _HYDRA_COULD_NOT),
        ("+seed=3", "Could not append to config. An item is already at 'seed'", _HYDRA_COULD_NOT),
    ],
)
def test_a_config_hydra_cannot_compose_exits_2_and_writes_nothing(
    override, listing, last_line, tmp_path, monkeypatch, capsys
):
    """Hydra's own message (the listing of the group's options) is kept; the closing line and the exit
    code are ours: for an unknown choice, the line names it and the choices there are. The console
    script's entry point in-process (a process of its own is ~7 s of imports; the test above runs one)."""
    from shiftnorm.train import main

    monkeypatch.chdir(tmp_path)
    for name in ("MLFLOW_TRACKING_URI", "HYDRA_FULL_ERROR"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(sys, "argv", ["shiftnorm-train", override])
    with pytest.raises(SystemExit) as exc:
        main()
    stderr = capsys.readouterr().err
    assert exc.value.code == 2, stderr
    assert listing in stderr
    assert stderr.rstrip().splitlines()[-1] == f"shiftnorm-train: {last_line}"
    assert "Traceback" not in stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("frames", [600, 5000, 30_000])
def test_only_shortening_a_run_gives_a_valid_run(frames):
    """The default cadences (evaluation 40000, log 2000, checkpoint 100000 frames) follow a shorter
    budget, and so do the default seed frames (Table 3's 4000) below 8000 frames: the budget's first
    half, in whole env steps (here both even). Before, task.num_train_frames=5000 alone was refused
    twice, and 600 (a budget below the seed frames) was refused naming agent.loop.num_seed_frames."""
    from shiftnorm.config.validate import ConfigError, validate

    cfg = compose_config([f"task.num_train_frames={frames}"])
    validate(cfg, on_this_machine=False)  # raises on any error
    assert cfg.eval_every_frames == min(40_000, frames) and cfg.log_every_frames == min(2000, frames)
    assert cfg.checkpoint.every_frames == min(100_000, frames)
    repeat = cfg.task.action_repeat  # cartpole_swingup: 2 (Table 3)
    assert cfg.agent.loop.num_seed_frames == {600: 300, 5000: 2500, 30_000: 4000}[frames] and repeat == 2
    # whole env steps: half of 1004 frames at action repeat 4 is 502 frames, not a multiple of 4
    hopper = compose_config(["task=hopper_hop", "task.num_train_frames=1004"])
    validate(hopper, on_this_machine=False)
    assert hopper.task.action_repeat == 4 and hopper.agent.loop.num_seed_frames == 500
    # the paper's budget keeps the paper's cadence and seed frames, and a value the user sets is
    # checked as given
    paper = compose_config([])
    assert paper.eval_every_frames == 40_000 and paper.agent.loop.num_seed_frames == 4000
    with pytest.raises(ConfigError, match="log_every_frames=5000: above task.num_train_frames=1000"):
        set_by_user = compose_config(["task.num_train_frames=1000", "log_every_frames=5000"])
        validate(set_by_user, on_this_machine=False)
    with pytest.raises(
        ConfigError, match="agent.loop.num_seed_frames=4000: must be < task.num_train_frames=600"
    ):
        validate(compose_config(["task.num_train_frames=600", "agent.loop.num_seed_frames=4000"]), False)


def test_every_preset_and_profile_validates():
    """The shipped shortcuts pass the checks above (e.g. no cadence beyond their budgets)."""
    from shiftnorm.config.compose import CONF_DIR
    from shiftnorm.config.validate import validate
    from shiftnorm.pipeline.cli import compose_params, training_config

    for preset in sorted(p.stem for p in (CONF_DIR / "preset").glob("*.yaml")):
        validate(compose_config([f"preset={preset}"]), on_this_machine=False)
    for name in sorted(p.stem for p in (CONF_DIR / "profile").glob("*.yaml")):
        profile = compose_params([f"profile={name}"])["profile"]
        for agent in profile["agents"]:
            for task in profile["tasks"]:
                validate(training_config(profile, agent, task, profile["seeds"][0]), on_this_machine=False)


def test_only_the_machine_check_is_left_out_for_a_config_meant_for_another_machine():
    """The paper grid (a 1M-step replay, ~20 GiB) is checked for typos on boxes smaller than its target.

    CI once failed on a machine with 19.5 GiB free because the profile check read this machine's memory.
    """
    from shiftnorm.config.validate import ConfigError, validate

    huge = compose_config(TINY + ["agent.replay.capacity=100000000", "task.num_train_frames=200000000"])
    with pytest.raises(ConfigError, match="agent.replay.capacity=100000000"):
        validate(huge)
    validate(huge, on_this_machine=False)  # nothing else is wrong with it
    typo = compose_config(TINY + ["agent.replay.capacity=100000000", "agent.replay.batch_size=-1"])
    with pytest.raises(ConfigError, match="agent.replay.batch_size=-1") as caught:
        validate(typo, on_this_machine=False)
    assert not any("capacity" in line for line in caught.value.errors)
