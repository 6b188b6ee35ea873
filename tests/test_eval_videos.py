"""Evaluation videos (MLflow artifacts that decode, with the episode's frames) and ``shiftnorm-eval``
(it reproduces a run's last evaluation; bad input exits 2 with one line)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import mlflow
import numpy as np
import pytest
import torch

from shiftnorm.data.eval_episodes import run_episodes
from shiftnorm.envs.dmc import DMCPixels, RenderEffects
from shiftnorm.evaluate import main as eval_main
from shiftnorm.runtime.videos import VideoSchedule, decode_frames, encode_mp4

from .conftest import FINISHED_TINY, compose_config, tiny_run

EPISODE_STEPS = 1000 // 2  # a DMC episode is 1000 frames; the tiny runs' action repeat is 2
VIDEO_FRAMES = EPISODE_STEPS + 1  # the reset frame, then one per env step


@pytest.fixture(scope="module")
def video_runs(finished_tiny_run, tmp_path_factory):
    """The same tiny run twice: every evaluation recorded (at a larger render size), and no videos."""
    cfg, outcome, launch = finished_tiny_run
    client = mlflow.MlflowClient(f"sqlite:///{launch}/mlflow.db")
    without = tmp_path_factory.mktemp("without_videos")
    overrides = [o for o in FINISHED_TINY if not o.startswith("video.")]
    _, outcome_off, client_off = tiny_run(without, [*overrides, "video.enabled=false"])
    return cfg, (launch, outcome, client), (without, outcome_off, client_off)


def _metrics(client: mlflow.MlflowClient, run_id: str) -> dict[str, list[tuple[int, float]]]:
    run = client.get_run(run_id)
    return {
        key: [(m.step, m.value) for m in client.get_metric_history(run_id, key)]
        for key in run.data.metrics
        if not key.startswith("perf/")  # wall-clock rates
    }


@pytest.mark.system
def test_videos_are_logged_per_evaluation_and_decode_with_the_episode_frames(video_runs):
    _, (launch, outcome, client), _ = video_runs
    names = sorted(a.path for a in client.list_artifacts(outcome.run_id, "videos"))
    assert names == ["videos/step_0.mp4", "videos/step_1000.mp4"]
    local = Path(client.download_artifacts(outcome.run_id, "videos/step_1000.mp4", str(launch)))
    frames = decode_frames(local)
    assert frames.shape == (VIDEO_FRAMES, 96, 96, 3)
    assert frames.std() > 5  # a picture, not a blank


@pytest.mark.system
def test_recording_changes_no_metric_and_no_rng_stream(video_runs):
    _, (_, outcome, client), (_, outcome_off, client_off) = video_runs
    with_videos, without = _metrics(client, outcome.run_id), _metrics(client_off, outcome_off.run_id)
    assert with_videos.keys() == without.keys() and "eval/episode_reward" in with_videos
    assert with_videos == without  # exactly: losses, returns, stddev, μ/σ where logged
    assert [a.path for a in client_off.list_artifacts(outcome_off.run_id) if a.path == "videos"] == []


@pytest.mark.system
def test_render_view_reads_the_state_only():
    """A larger render of every step leaves the episode, its observations and returns unchanged."""

    def policy(obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        return np.array([np.tanh(obs[-3:].mean() / 64.0 - 1.5)], dtype=np.float32)  # reads the pixels

    def episodes(record):
        # cheap pixels (5 ms a frame, 33 with every effect on): the second render is the subject
        cheap = RenderEffects(shadows=False, reflections=False, multisampling=False)
        env = DMCPixels("cartpole_swingup", seed=3, action_repeat=8, render=cheap)
        seen = []

        def recorder(ts):
            seen.append(ts.observation.copy())
            return record(env, ts)

        return run_episodes(env, policy, 2, 0, recorder), seen

    plain, obs_plain = episodes(lambda env, ts: ts.frame.transpose(1, 2, 0))
    larger, obs_larger = episodes(lambda env, ts: env.render_view(128))
    assert plain.returns == larger.returns and plain.steps == larger.steps
    assert all(np.array_equal(a, b) for a, b in zip(obs_plain, obs_larger, strict=True))
    assert plain.video.shape == (1000 // 8 + 1, 84, 84, 3) and larger.video.shape[1:] == (128, 128, 3)


def test_encode_mp4_round_trip_and_odd_sizes(tmp_path):
    rng = np.random.default_rng(0)
    smooth = np.linspace(0, 255, 84 * 84 * 3).reshape(84, 84, 3)
    frames = np.stack([np.roll(smooth, 3 * t, axis=1) for t in range(20)]).astype(np.uint8)
    back = decode_frames(encode_mp4(frames, tmp_path / "a.mp4", fps=50))
    assert back.shape == frames.shape
    assert np.abs(back.astype(int) - frames.astype(int)).mean() < 4  # near-lossless (crf 18)
    odd = rng.integers(0, 256, (3, 45, 31, 3), dtype=np.uint8)
    assert decode_frames(encode_mp4(odd, tmp_path / "b.mp4", fps=50)).shape == (3, 46, 32, 3)
    with pytest.raises(ValueError, match="uint8"):
        encode_mp4(frames.astype(np.float32), tmp_path / "c.mp4", fps=50)


@pytest.mark.parametrize(
    ("schedule", "expected"),
    [
        (VideoSchedule(True, 10, True), [True, False, False, True, True]),
        (VideoSchedule(True, 0, True), [False, False, False, False, True]),
        (VideoSchedule(True, 2, False), [True, False, True, True, False]),
        (VideoSchedule(False, 1, True), [False] * 5),
    ],
)
def test_video_schedule(schedule, expected):
    cases = [(0, False), (1, False), (2, False), (10, False), (13, True)]  # (eval index, is final)
    assert [schedule.records(i, final) for i, final in cases] == expected


# --- shiftnorm-eval -------------------------------------------------------------------------------
def _final_ckpt(launch: Path, run_id: str) -> Path:
    return launch / "checkpoints" / "drqv2-cartpole_swingup-s1" / run_id / "final.ckpt"


@pytest.mark.system
def test_shiftnorm_eval_reproduces_the_last_evaluation(video_runs, monkeypatch, capsys):
    _, (launch, outcome, client), _ = video_runs
    last = client.get_metric_history(outcome.run_id, "eval/episode_reward")[-1]
    assert last.step == 1000
    monkeypatch.chdir(launch)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    eval_main([f"checkpoint={_final_ckpt(launch, outcome.run_id)}", "episodes=1", "last_eval=true"])
    out = capsys.readouterr().out
    assert f"return {last.value:.1f} +- 0.0 over 1 episodes" in out
    runs = client.search_runs(
        [client.get_run(outcome.run_id).info.experiment_id],
        filter_string=f"tags.evaluated_run_id = '{outcome.run_id}'",
    )
    assert len(runs) == 1
    eval_run = runs[0]
    assert eval_run.data.metrics["eval/episode_reward"] == pytest.approx(last.value, abs=1e-9)
    assert eval_run.data.tags["weights"] == "last_eval"
    video = Path(client.download_artifacts(eval_run.info.run_id, "videos/step_1000.mp4", str(launch / "dl")))
    size = compose_config(FINISHED_TINY).env.image_size
    assert size == 48 and decode_frames(video).shape == (VIDEO_FRAMES, size, size, 3)  # the env's own pixels


@pytest.mark.system
def test_shiftnorm_eval_by_training_run_id_uses_the_final_weights(video_runs, monkeypatch, capsys):
    """By run id: the final.ckpt artifact; its weights (one update past the last evaluation) act on
    the seed's first evaluation episodes. The same weights, acting here by hand, give the same return."""
    from shiftnorm.train import EVAL_SEED_OFFSET, make_env

    cfg, (launch, outcome, _), _ = video_runs
    monkeypatch.chdir(launch)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    eval_main([f"run_id={outcome.run_id}", "episodes=1", "video=false"])
    out = capsys.readouterr().out
    env = make_env(cfg, cfg.seed + EVAL_SEED_OFFSET)
    agent = outcome.agent.to("cpu").eval()
    with torch.no_grad():
        expected = run_episodes(env, agent.act, 1, 1000 // 2).returns[0]
    assert f"return {expected:.1f} +- 0.0 over 1 episodes (weights of frame 1000" in out


@pytest.mark.system
def test_the_learning_checks_order_test_acts_as_shiftnorm_eval(video_runs):
    """The check finds a run's final.ckpt in its work folder and tests it on the seed's evaluation
    episodes: its closed-loop return is the final weights' return acting by hand (as shiftnorm-eval
    acts, the test above); a run below its threshold is not tested (it fails on its score)."""
    from shiftnorm.config.compose import CONF_DIR
    from shiftnorm.learn_check import load_check_config
    from shiftnorm.learn_check_judge import RunResult
    from shiftnorm.learn_check_order import final_checkpoint, with_order_test
    from shiftnorm.train import EVAL_SEED_OFFSET, make_env

    cfg, (launch, outcome, _), _ = video_runs
    assert final_checkpoint([launch.parent / "elsewhere", launch], outcome.run_id) == _final_ckpt(
        launch, outcome.run_id
    )
    assert final_checkpoint([launch], "no-such-run") is None
    env = make_env(cfg, cfg.seed + EVAL_SEED_OFFSET)
    with torch.no_grad():
        expected = run_episodes(env, outcome.agent.to("cpu").eval().act, 1, 1000 // 2).returns[0]
    check = {**load_check_config(CONF_DIR / "learn_check.yaml"), "thresholds": {"drqv2": 5.0}}
    run = RunResult("drqv2", 1, outcome.run_id, "FINISHED", 0, 1.0, [(0, 9.0), (1000, 9.0)])
    tested = with_order_test(check, run, [launch], episodes=1)
    assert tested.closed_loop_return == pytest.approx(expected, abs=1e-9)
    assert tested.shuffled_return is not None and tested.order_gain == pytest.approx(
        expected - tested.shuffled_return
    )
    below = RunResult("drqv2", 1, outcome.run_id, "FINISHED", 0, 1.0, [(0, 1.0), (1000, 1.0)])
    assert with_order_test(check, below, [launch], episodes=1).closed_loop_return is None


def _bad(argv: list[str], cwd: Path, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        eval_main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.system
def test_shiftnorm_eval_bad_input_exits_2_with_one_line(video_runs, tmp_path, monkeypatch, capsys):
    _, (launch, outcome, _), _ = video_runs
    ckpt = _final_ckpt(launch, outcome.run_id)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert "no such checkpoint" in _bad(["checkpoint=/nope.ckpt"], tmp_path, capsys)
    assert "exactly one of checkpoint" in _bad(["episodes=3"], tmp_path, capsys)
    assert "episodes=0: allowed an integer > 0" in _bad(
        [f"checkpoint={ckpt}", "episodes=0"], tmp_path, capsys
    )
    assert "unknown key" in _bad([f"checkpoint={ckpt}", "epsiodes=3"], tmp_path, capsys)
    assert "holds a drqv2 agent" in _bad([f"checkpoint={ckpt}", "agent=shiftnorm"], tmp_path, capsys)
    line = _bad([f"checkpoint={ckpt}", "task=walker_walk"], tmp_path, capsys)
    assert "action shape (6,)" in line and "trained with (1,)" in line
    # a checkpoint whose config names other network sizes than its weights have
    ckpt_data = torch.load(ckpt, map_location="cpu", weights_only=False)
    key = next(k for k in ckpt_data["callbacks"] if k.startswith("FrameCheckpointer"))
    ckpt_data["callbacks"][key]["config"]["agent.model.hidden_dim"] = 64
    other = tmp_path / "other.ckpt"
    torch.save(ckpt_data, other)
    assert "do not fit a drqv2 agent" in _bad([f"checkpoint={other}"], tmp_path, capsys)
    (tmp_path / "junk.ckpt").write_text("not a checkpoint")
    assert "not a readable checkpoint" in _bad([f"checkpoint={tmp_path / 'junk.ckpt'}"], tmp_path, capsys)
    assert list(tmp_path.glob("mlflow.db")) == []  # nothing written for bad input


@pytest.mark.system
def test_shiftnorm_eval_command_exit_code(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "shiftnorm.evaluate", "checkpoint=/nope"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stderr.strip().startswith("shiftnorm-eval: checkpoint=/nope")
