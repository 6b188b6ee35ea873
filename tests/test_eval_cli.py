"""``shiftnorm-eval`` reads its overrides as ``shiftnorm-train`` does (Hydra's grammar, ``task=``,
``seed=``), lists its keys with ``--help``, and refuses bad input with one line and exit 2.

Before, a hand-written ``key=value`` parser took ``task.name=`` where training takes ``task=``, and
``--help`` was refused as a malformed argument.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from shiftnorm.evaluate import EvalInputError, help_text, main, parse


def test_overrides_read_like_training_s():
    args = parse(
        ["checkpoint=runs/x", "task=walker_walk", "seed=7", "episodes=3", "mlflow.experiment_name=e"]
    )
    assert (args.checkpoint, args.task, args.seed, args.episodes) == ("runs/x", "walker_walk", 7, 3)
    assert args.mlflow.experiment_name == "e" and args.video is True and args.camera_id is None
    # Hydra's grammar: quoting, null
    args = parse(["run_id='abc 1'", "seed=null", "video=false"])
    assert (args.run_id, args.seed, args.video) == ("abc 1", None, False)


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["checkpoint=x", "epsiodes=3"], "epsiodes=3: unknown key (allowed: checkpoint, run_id, episodes,"),
        (["checkpoint=x", "task.name=walker_walk"], "task.name=walker_walk: unknown key (allowed:"),
        (["checkpoint=x", "episodes=0"], "episodes=0: allowed an integer > 0"),
        (["checkpoint=x", "episodes=[1"], "episodes=[1: not a valid override ("),
        (["checkpoint=x", "seed=-1"], "seed=-1: allowed null or an integer >= 0"),
        (["episodes=3"], "give exactly one of checkpoint=<folder or .ckpt> and run_id=<MLflow run id>"),
    ],
)
def test_bad_overrides_get_one_line_naming_them(argv, line):
    with pytest.raises(EvalInputError) as refused:
        parse(argv)
    assert str(refused.value).startswith(line) and "\n" not in str(refused.value)


def test_help_lists_every_key_with_its_default(capsys):
    main(["--help"])
    out = capsys.readouterr().out
    assert out == help_text() + "\n"
    for key, default in [
        ("checkpoint", "null"),
        ("run_id", "null"),
        ("episodes", "10"),
        ("seed", "null"),
        ("last_eval", "false"),
        ("video", "true"),
        ("video_render_size", "null"),
        ("agent", "null"),
        ("task", "null"),
        ("camera_id", "null"),
        ("mlflow.tracking_uri", "null"),
        ("mlflow.experiment_name", "null"),
        ("out_dir", "eval-runs"),
    ]:
        assert f"\n  {key}={default}  (" in out, key


@pytest.mark.system
def test_the_command_s_help_and_bad_input_exit_codes(tmp_path):
    def run(*argv: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "shiftnorm.evaluate", *argv]
        return subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)

    shown = run("--help")
    assert shown.returncode == 0 and "episodes=10  (an integer > 0)" in shown.stdout
    bad = run("checkpoint=x", "epsiodes=3")
    assert (
        bad.returncode == 2
        and bad.stderr.count("\n") == 1
        and bad.stderr.startswith("shiftnorm-eval: epsiodes=3")
    )
    assert list(tmp_path.iterdir()) == []
