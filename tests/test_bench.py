"""shiftnorm-bench at tiny sizes: every section measured, the JSON complete, ratios = value / baseline."""

from __future__ import annotations

import json

import pytest

from shiftnorm.bench import cli, update
from shiftnorm.bench.env import RENDER_SETTINGS
from shiftnorm.bench.recording import record_steps

TINY_ARGS = [
    "--agents=drqv2",
    "--modes=fp32,bf16,cudagraphs",
    "--batch-size=8",
    "--updates=2",
    "--env-steps=2",
    "--replay-steps=40",
    "--replay-capacity=60",
    "--e2e-modes=fp32,bf16",
    "--e2e-updates=2",
    "--e2e-batch-size=8",
    "--e2e-seed-frames=40",
    "--e2e-capacity=500",
]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "bench.json"
    cli.main([*TINY_ARGS, f"--json={path}"])
    return json.loads(path.read_text())


def _ratios_hold(rows, key, baseline, ratio_key="ratio"):
    measured = [r for r in rows if r.get(key) is not None]
    assert measured
    for row in measured:
        assert row[ratio_key] == pytest.approx(row[key] / baseline, rel=1e-12)


@pytest.mark.system
def test_report_names_the_machine_and_the_load(report):
    assert {"date", "command", "args", "machine", "load_before", "load_after"} <= set(report)
    assert {"cpu", "cpu_cores", "torch", "device", "MUJOCO_GL"} <= set(report["machine"])
    assert len(report["load_before"]) == 3


@pytest.mark.system
def test_env_physics_and_every_render_setting_against_full_effects(report):
    env = report["env"]
    assert env["physics_frames_per_s"] > 0 and env["renderer"]
    rows = {r["setting"]: r for r in env["rows"]}
    assert list(rows) == list(RENDER_SETTINGS)
    full = rows["full"]
    assert full["ratio"] == 1.0 and full["mean_abs_pixel_diff_vs_full"] == 0.0
    _ratios_hold(env["rows"], "env_frames_per_s", full["env_frames_per_s"])
    _ratios_hold(env["rows"], "render_ms", full["render_ms"], "render_ms_ratio")
    assert rows["none"]["mean_abs_pixel_diff_vs_full"] > 0  # cheaper pixels are other pixels


@pytest.mark.system
def test_replay_locations_against_host(report):
    rows = {r["frames_on"]: r for r in report["replay"]["rows"]}
    assert set(rows) == {"host", "device", "pinned"}
    host = rows["host"]
    assert host["status"] == "ok" and 21168 <= host["bytes_per_transition"] <= 22 * 1024
    ok = [r for r in rows.values() if r["status"] == "ok"]
    _ratios_hold(ok, "add_us", host["add_us"], "add_ratio")
    _ratios_hold(ok, "sample_ms", host["sample_ms"], "sample_ratio")
    assert rows["device"]["bytes_per_transition"] == host["bytes_per_transition"]


@pytest.mark.system
def test_updates_per_mode_against_fp32_eager(report):
    up = report["updates"]
    rows = {r["mode"]: r for r in up["rows"]}
    assert up["batch_size"] == 8 and set(rows) == {"fp32", "bf16", "cudagraphs"}
    base = rows["fp32"]
    assert base["status"] == "ok" and base["ratio"] == 1.0 and len(base["samples"]) == 2
    _ratios_hold(up["rows"], "seconds_per_update", base["seconds_per_update"])
    if not report["machine"]["device"].startswith("cpu"):
        pytest.skip("cudagraphs runs on a GPU")
    assert rows["cudagraphs"]["status"].startswith("skipped") and rows["cudagraphs"]["ratio"] is None


@pytest.mark.system
def test_e2e_frames_per_s_against_fp32_eager(report):
    rows = {r["mode"]: r for r in report["e2e"]["rows"]}
    assert set(rows) == {"fp32", "bf16"} and all(r["status"] == "ok" for r in rows.values())
    assert all(r["batch_size"] == 8 for r in rows.values())
    assert rows["fp32"]["frames"] > 0  # frames collected between the first and the last update
    _ratios_hold(report["e2e"]["rows"], "frames_per_s", rows["fp32"]["frames_per_s"])


@pytest.mark.system
def test_projection_is_labelled_and_follows_from_the_measured_figures(report):
    proj = report["projection"]
    assert proj["kind"].startswith("PROJECTION") and proj["seeds"] == 5 and len(proj["tasks"]) == 9
    assert proj["frames_per_agent"] == 5 * (4 * 1_000_000 + 5 * 3_000_000)  # 380M frames for 4 agents
    # 10 episodes of 1000 frames every 20000 env steps (F.1) of cartpole's action repeat 2
    assert proj["eval_frames_per_train_frame"] == pytest.approx(10 * 1000 / (20000 * 2))
    assert set(proj["agents_not_measured"]) == {"shiftnorm", "sac", "ddpg"}
    e2e = {r["mode"]: r["frames_per_s"] for r in report["e2e"]["rows"]}
    env_fps = report["env"]["rows"][0]["env_frames_per_s"]
    for row in proj["rows"]:
        assert row["train_hours"] == pytest.approx(proj["frames_per_agent"] / e2e[row["mode"]] / 3600)
        assert row["eval_hours"] == pytest.approx(0.25 * proj["frames_per_agent"] / env_fps / 3600)


def test_a_failing_mode_is_reported_and_the_others_still_run(monkeypatch):
    make_agent = update.make_agent

    def fail_for_bf16(cfg, *args):
        if cfg.trainer.precision == "bf16-mixed":
            raise RuntimeError("no bf16 here\nsecond line")
        return make_agent(cfg, *args)

    monkeypatch.setattr(update, "make_agent", fail_for_bf16)
    rec = record_steps("cartpole_swingup", 30)
    result = update.bench_updates(rec, ["drqv2"], ["fp32", "bf16"], "cartpole_swingup", 4, 1)
    rows = {r["mode"]: r for r in result["rows"]}
    assert rows["bf16"]["status"] == "failed: RuntimeError: no bf16 here"
    assert rows["bf16"]["seconds_per_update"] is None and rows["bf16"]["ratio"] is None
    assert rows["fp32"]["status"] == "ok" and rows["fp32"]["seconds_per_update"] > 0


def test_unknown_mode_token_fails_before_measuring():
    with pytest.raises(ValueError, match="unknown mode token 'fp16'"):
        cli.run(cli.parse_args(["--modes=fp32,fp16"]))


def test_updates_interleave_every_agent_and_mode_and_give_each_agent_s_ratio_to_the_first(monkeypatch):
    """One update per (agent, mode) per round, all pairs round-robin, so the ShiftNorm / DrQ-v2 ratio
    compares figures taken at the same moments of a shared machine."""
    order = []
    fit = update.ModeRun.fit

    def recording_fit(self, batches):
        order.append((self.agent_name, self.mode))
        return fit(self, batches)

    monkeypatch.setattr(update.ModeRun, "fit", recording_fit)
    rec = record_steps("cartpole_swingup", 30)
    result = update.bench_updates(rec, ["drqv2", "ddpg"], ["fp32", "bf16"], "cartpole_swingup", 4, 2)
    pairs = [("drqv2", "fp32"), ("drqv2", "bf16"), ("ddpg", "fp32"), ("ddpg", "bf16")]
    assert order == pairs * 3  # the warm-ups, then two rounds
    assert result["first_agent"] == "drqv2"
    rows = {(r["agent"], r["mode"]): r for r in result["rows"]}
    for mode in ("fp32", "bf16"):
        ddpg, drqv2 = rows[("ddpg", mode)], rows[("drqv2", mode)]
        assert ddpg["ratio_to_first_agent"] == pytest.approx(
            ddpg["seconds_per_update"] / drqv2["seconds_per_update"]
        )
        assert drqv2["ratio_to_first_agent"] == pytest.approx(1.0)
