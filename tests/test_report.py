"""shiftnorm-report on small, real input trees (params.yaml + run folders) with known numbers."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib.image import imread

from shiftnorm.report import ReportError
from shiftnorm.report.budgets import Budget, final_value, value_at
from shiftnorm.report.cli import build_report, main
from shiftnorm.report.params import load_profile
from shiftnorm.report.published import PAPER_AGENTS, PAPER_TASKS, drqv2_curve_at, drqv2_curves, paper_table2
from shiftnorm.report.runs import COMPLETE, MISSING, PARTIAL, collect_runs, load_run
from shiftnorm.report.stats import iqm, stratified_bootstrap_iqm
from shiftnorm.report.table import build_cells

REPS = 200  # bootstrap replicates in tests (the CLI default is 2000)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def write_params(root: Path, agents, tasks, seeds, name: str = "smoke", action_repeat: int = 2) -> Path:
    params = {
        "profile": {
            "name": name,
            "agents": list(agents),
            "tasks": list(tasks),
            "seeds": list(seeds),
            "train": {},
        },
        "tasks": {
            t: {"name": t, "action_repeat": action_repeat, "num_train_frames": 1_000_000} for t in tasks
        },
        "agents": {a: {"name": a} for a in agents},
    }
    path = root / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def write_run(
    runs: Path,
    agent: str,
    task: str,
    seed: int,
    evals: dict[int, float],
    *,
    profile: str = "smoke",
    status: str = "FINISHED",
    frames: int | None = None,
    num_train_frames: int | None = None,
    action_repeat: int = 2,
    shift: bool = False,
    shift_optimizer: dict | None = None,
    environment: dict | None = None,
) -> Path:
    folder = runs / profile / f"{agent}-{task}-s{seed}"
    folder.mkdir(parents=True)
    frames = max(evals) if frames is None else frames
    metrics = {
        "agent": agent,
        "task": task,
        "seed": seed,
        "status": status,
        "frames": frames,
        "num_train_frames": frames if num_train_frames is None else num_train_frames,
        "action_repeat": action_repeat,
        "run_id": f"id-{agent}-{seed}",
        "final_eval_return": evals[max(evals)],
    }
    if shift_optimizer is not None:
        metrics["shift_optimizer"] = shift_optimizer
    if environment is not None:
        metrics["environment"] = environment
    (folder / "metrics.json").write_text(json.dumps(metrics))
    with (folder / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "env_step", "episode_reward"])
        w.writerows([fr, fr // action_repeat, ret] for fr, ret in sorted(evals.items()))
    with (folder / "shift.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "mu_x", "mu_y", "sigma_x", "sigma_y"])
        if shift:
            w.writerows(
                [fr, 0.01 * i, -0.01 * i, 2.58 - 0.01 * i, 2.58] for i, fr in enumerate(sorted(evals))
            )
    return folder


def linear_evals(last: int, every: int, seed: int) -> dict[int, float]:
    """Return = frame / 1000 + 10 * seed at every eval frame (so 200k frames -> 200 + 10 s)."""
    return {f: f / 1000 + 10 * seed for f in range(0, last + 1, every)}


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def is_png(path: Path) -> bool:
    return path.stat().st_size > 0 and path.read_bytes()[:8] == PNG_SIGNATURE and imread(path).ndim == 3


# --- Table 2 numbers and budget rules -------------------------------------------------------------


def test_table_mean_std_and_units(tmp_path: Path) -> None:
    params = write_params(tmp_path, ["drqv2"], ["cartpole_swingup"], [1, 2, 3])
    runs = tmp_path / "runs"
    for s in (1, 2, 3):
        write_run(runs, "drqv2", "cartpole_swingup", s, linear_evals(1_000_000, 100_000, s))
    profile = load_profile(params)
    cells = build_cells(profile, collect_runs(profile, runs))
    pop_std = np.std([-10.0, 0.0, 10.0])  # population std of seeds' offsets 10, 20, 30
    # action repeat 2: 100k steps = 200k frames, 500k steps = 1M frames
    for key, mean in (("100k_steps", 220), ("500k_steps", 1020), ("100k_frames", 120), ("500k_frames", 520)):
        cell = cells["drqv2", "cartpole_swingup", key]
        assert cell.n == 3 and cell.seeds == (1, 2, 3) and all(cell.exact)
        assert cell.mean == pytest.approx(mean) and cell.std == pytest.approx(pop_std)
    assert cells["drqv2", "cartpole_swingup", "100k_steps"].budget_frames == (200_000,)
    final = cells["drqv2", "cartpole_swingup", "final"]
    assert final.mean == pytest.approx(1020) and set(final.eval_frames) == {1_000_000}

    out = tmp_path / "report"
    build_report(params, runs, out, reps=REPS)
    md = (out / "table2.md").read_text()
    assert "| cartpole_swingup | 200k frames (AR 2) | 220 ± 8 | 774 ± 37 | 807 ± 29 (n=10, @200k) |" in md
    rows = read_rows(out / "table2.csv")
    ours = {r["budget"]: r for r in rows if r["source"] == "ours"}
    assert float(ours["100k_steps"]["mean"]) == pytest.approx(220)
    assert float(ours["100k_steps"]["std"]) == pytest.approx(pop_std, abs=1e-5)
    assert ours["500k_steps"]["budget_frames"] == "1000000" and ours["500k_steps"]["n"] == "3"
    paper = {(r["agent"], r["budget"]): r for r in rows if r["source"] == "paper"}
    assert (paper["drqv2", "500k_steps"]["mean"], paper["drqv2", "500k_steps"]["std"]) == ("842.0", "25.0")
    curve = {r["budget"]: r for r in rows if r["source"] == "drqv2_published"}
    assert curve["500k_steps"]["budget_frames"] == "980000"  # the curve's stand-in for 1M frames
    # IQM of 3 scores cuts int(0.75) = 0 from each end: the mean, 0.22 at 100k steps
    iqm_rows = {r["budget"]: r for r in read_rows(out / "iqm.csv")}
    assert float(iqm_rows["100k_steps"]["iqm"]) == pytest.approx(0.22)
    assert float(iqm_rows["100k_steps"]["ci_low"]) <= 0.22 <= float(iqm_rows["100k_steps"]["ci_high"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["table2"]["drqv2"]["cartpole_swingup"]["100k_frames"]["mean"] == pytest.approx(120)
    assert summary["runs"] == {"planned": 3, "complete": 3, "partial": 0, "missing": 0}


def _run_with(tmp_path: Path, evals: dict[int, float], frames: int, action_repeat: int = 2, name: str = "r"):
    runs = tmp_path / name
    write_run(runs, "drqv2", "walker_walk", 1, evals, frames=frames, action_repeat=action_repeat)
    return load_run(runs / "smoke" / "drqv2-walker_walk-s1", "drqv2", "walker_walk", 1)


def test_budget_exact_frame_or_last_eval_within_one_interval(tmp_path: Path) -> None:
    evals = {0: 0.0, 30_000: 30.0, 60_000: 60.0, 90_000: 90.0, 120_000: 120.0}
    run = _run_with(tmp_path, evals, frames=120_000)
    assert run.eval_interval == 30_000
    exact = value_at(run, Budget(60_000, "frames"))
    assert (exact.value, exact.frame, exact.exact) == (60.0, 60_000, True)
    before = value_at(run, Budget(100_000, "frames"))  # 90k is 10k before, within one 30k interval
    assert (before.value, before.frame, before.exact) == (90.0, 90_000, False)


def test_budget_missing_when_not_reached_or_no_eval_near(tmp_path: Path) -> None:
    short = _run_with(tmp_path, {0: 0.0, 30_000: 3.0, 60_000: 6.0, 90_000: 9.0}, frames=95_000, name="a")
    found = value_at(short, Budget(100_000, "frames"))
    assert found.value is None and "reached 95,000 frames" in found.reason
    gap = _run_with(tmp_path, {0: 0.0, 30_000: 3.0, 60_000: 6.0}, frames=200_000, name="b")
    found = value_at(gap, Budget(100_000, "frames"))  # last eval 40k before: more than one interval
    assert found.value is None and "no eval within one interval" in found.reason


def test_steps_budget_uses_the_runs_action_repeat(tmp_path: Path) -> None:
    evals = {f: f / 10_000 for f in range(0, 4_000_001, 100_000)}
    ar8 = _run_with(tmp_path, evals, frames=4_000_000, action_repeat=8, name="ar8")
    ar2 = _run_with(tmp_path, evals, frames=4_000_000, action_repeat=2, name="ar2")
    assert value_at(ar8, Budget(100_000, "steps")).frame == 800_000
    assert value_at(ar8, Budget(500_000, "steps")).value == 400.0  # 4M frames
    assert value_at(ar2, Budget(100_000, "steps")).frame == 200_000
    assert value_at(ar2, Budget(500_000, "steps")).value == 100.0  # 1M frames
    for run in (ar8, ar2):  # frames budgets do not depend on the action repeat
        assert value_at(run, Budget(100_000, "frames")).value == 10.0


PAPER_SETTINGS = (
    "ShiftNorm paper Table 2 (Table 3 settings: batch 256, n-step 3, action repeat 2, hopper_hop 4)"
)
DRQV2_SETTINGS = (
    "DrQ-v2 published curves (DrQ-v2's repository settings: action repeat 2 for every task including "
    "hopper_hop; walker_walk/walker_run at batch 512, n-step 1; batch 256, n-step 3 elsewhere)"
)


def test_page_names_the_settings_of_each_reference_column_and_hopper_action_repeat(tmp_path: Path) -> None:
    tasks = ["walker_walk", "hopper_hop"]
    params = write_params(tmp_path, ["drqv2"], tasks, [1])
    runs = tmp_path / "runs"
    write_run(runs, "drqv2", "walker_walk", 1, linear_evals(4000, 1000, 1), action_repeat=2)
    write_run(runs, "drqv2", "hopper_hop", 1, linear_evals(4000, 1000, 1), action_repeat=4)
    out = tmp_path / "report"
    build_report(params, runs, out, reps=REPS)
    page = (out / "README.md").read_text()
    assert f"- `<agent> (paper)` columns: {PAPER_SETTINGS}." in page
    assert f"- `DrQ-v2 published curve` column: {DRQV2_SETTINGS}." in page
    # the steps tables read DrQ-v2's curve at steps x the paper's action repeat: for hopper_hop that
    # is the same frames as the paper's cells and ours, but half as many of DrQ-v2's own steps
    hopper = next(line for line in page.splitlines() if line.startswith("- hopper_hop: "))
    assert "the paper (Table 3) uses action repeat 4, our runs here 4, DrQ-v2's curves 2." in hopper
    assert "100k / 500k steps are read as 400k / 2M frames (steps x 4)" in hopper
    assert "which are 200k / 1M of DrQ-v2's own steps: equal frames, not equal steps" in hopper
    assert "no DrQ-v2 point within 20k frames before 400k, 2M, so those cells show —" in hopper
    assert "100k / 500k frames are 25k / 125k steps at our action repeat 4" in hopper
    assert "and 50k / 250k steps on DrQ-v2's curve (action repeat 2)" in hopper
    assert (out / "table2.md").read_text().count(hopper) == 1  # the same notes head table2.md
    notes = {(r["source"], r["task"], r["budget"]): r["note"] for r in read_rows(out / "table2.csv")}
    assert "batch 512, n-step 1, action repeat 2" in notes["drqv2_published", "walker_walk", "100k_frames"]
    assert "batch 256, n-step 3, action repeat 2" in notes["drqv2_published", "hopper_hop", "100k_frames"]
    assert "batch 256, n-step 3, action repeat 4" in notes["paper", "hopper_hop", "100k_steps"]

    # without hopper_hop there is no action-repeat note; the paper line needs a paper agent
    params = write_params(tmp_path, ["shiftnorm_critic"], ["walker_walk"], [1])
    write_run(runs, "shiftnorm_critic", "walker_walk", 1, linear_evals(4000, 1000, 1))
    build_report(params, runs, out, reps=REPS)
    page = (out / "README.md").read_text()
    assert DRQV2_SETTINGS in page and PAPER_SETTINGS not in page and "- hopper_hop: " not in page


def test_partial_and_missing_runs_are_reported_and_not_counted(tmp_path: Path) -> None:
    params = write_params(tmp_path, ["drqv2"], ["cartpole_swingup"], [1, 2, 3])
    runs = tmp_path / "runs"
    write_run(runs, "drqv2", "cartpole_swingup", 1, linear_evals(200_000, 20_000, 1))
    write_run(
        runs,
        "drqv2",
        "cartpole_swingup",
        2,
        linear_evals(60_000, 20_000, 2),
        status="KILLED",
        frames=60_000,
        num_train_frames=200_000,
    )
    # seed 3 has no folder; a stale run of an older grid lies beside them and must be ignored
    write_run(runs, "sac", "cartpole_swingup", 9, linear_evals(200_000, 20_000, 9))
    profile = load_profile(params)
    loaded = collect_runs(profile, runs)
    assert [r.state for r in loaded] == [COMPLETE, PARTIAL, MISSING]
    assert loaded[1].note == "KILLED, reached 60,000 of 200,000 frames"
    cells = build_cells(profile, loaded)
    cell = cells["drqv2", "cartpole_swingup", "100k_frames"]
    assert cell.seeds == (1,) and cell.mean == pytest.approx(110) and cell.std is None
    assert dict(cell.missing) == {2: "reached 60,000 frames < 100,000", 3: "no run folder"}
    assert cells["drqv2", "cartpole_swingup", "final"].seeds == (1,)  # a partial run has no final score
    assert final_value(loaded[1]).value is None

    out = tmp_path / "report"
    build_report(params, runs, out, reps=REPS)
    md = (out / "table2.md").read_text()
    assert "110 (n=1/3; s2: reached 60,000 frames < 100,000; s3: no run folder)" in md
    assert "missing (s1: reached 200,000 frames < 1,000,000; s2: reached 60,000 frames" in md
    page = (out / "README.md").read_text()
    assert "1 complete, 1 partial, 1 missing" in page
    assert "- `drqv2-cartpole_swingup-s2`: **partial** — KILLED, reached 60,000 of 200,000 frames" in page
    assert "- `drqv2-cartpole_swingup-s3`: **missing** — no run folder" in page
    assert "sac" not in (out / "curves.csv").read_text()
    curve_runs = {r["run"] for r in read_rows(out / "curves.csv")}
    assert curve_runs == {"drqv2-cartpole_swingup-s1", "drqv2-cartpole_swingup-s2"}
    iqm_final = next(r for r in read_rows(out / "iqm.csv") if r["budget"] == "final")
    assert (iqm_final["n_scores"], iqm_final["n_planned"]) == ("1", "3")


def test_the_page_lists_the_environments_and_flags_runs_from_different_ones(tmp_path: Path) -> None:
    env = {"python": "3.11.7", "torch": "2.13.0+cpu", "mujoco": "4.2.0", "cpu": "AMD EPYC",
           "cpu_flags": "avx2", "gpu": "none", "git_commit": "abc", "overrides": "seed=1"}  # fmt: skip
    params = write_params(tmp_path, ["drqv2"], ["cartpole_swingup"], [1, 2, 3])
    runs = tmp_path / "runs"
    evals = linear_evals(200_000, 20_000, 1)
    write_run(runs, "drqv2", "cartpole_swingup", 1, evals, environment=env)
    write_run(runs, "drqv2", "cartpole_swingup", 2, evals, environment={**env, "overrides": "seed=2"})
    write_run(runs, "drqv2", "cartpole_swingup", 3, evals)  # written before environments were recorded
    build_report(params, runs, tmp_path / "same", reps=REPS)
    page = (tmp_path / "same" / "README.md").read_text()
    assert "## Environments" in page and "Warning" not in page  # the overrides are not the environment
    assert "1. 2 run(s): python 3.11.7, torch 2.13.0+cpu, mujoco 4.2.0, cpu AMD EPYC" in page
    assert "- Not recorded: drqv2-cartpole_swingup-s3." in page

    shutil.rmtree(runs / "smoke" / "drqv2-cartpole_swingup-s2")
    write_run(runs, "drqv2", "cartpole_swingup", 2, evals, environment={**env, "torch": "2.12.0+cpu"})
    build_report(params, runs, tmp_path / "mixed", reps=REPS)
    page = (tmp_path / "mixed" / "README.md").read_text()
    assert "**Warning: the runs come from 2 different environments** (they differ in torch)" in page
    assert "torch 2.12.0+cpu" in page and "torch 2.13.0+cpu" in page


# --- IQM and the stratified bootstrap -------------------------------------------------------------


def test_iqm_matches_hand_computation_and_ci_contains_it() -> None:
    scores = {"a": [0.1, 0.2, 0.3, 0.4], "b": [0.5, 0.6, 0.7, 0.8]}
    # 8 scores: drop the 2 lowest and 2 highest, mean of 0.3, 0.4, 0.5, 0.6
    assert iqm(scores["a"] + scores["b"]) == pytest.approx(0.45)
    res = stratified_bootstrap_iqm(scores, reps=REPS, seed=0)
    assert res.iqm == pytest.approx(0.45) and (res.n_scores, res.n_tasks, res.reps) == (8, 2, REPS)
    assert res.ci_low <= 0.45 <= res.ci_high and res.ci_low < res.ci_high
    assert stratified_bootstrap_iqm(scores, reps=REPS, seed=0) == res  # fixed rng seed: reproducible


def test_ci_shrinks_with_more_seeds() -> None:
    rng = np.random.default_rng(1)
    few = {t: rng.normal(0.5, 0.1, 3) for t in "abc"}
    many = {t: rng.normal(0.5, 0.1, 30) for t in "abc"}
    w_few = (r := stratified_bootstrap_iqm(few, reps=REPS)).ci_high - r.ci_low
    w_many = (r := stratified_bootstrap_iqm(many, reps=REPS)).ci_high - r.ci_low
    assert w_many < 0.6 * w_few


def test_bootstrap_resamples_seeds_within_tasks() -> None:
    # each task's seeds all score the same: resampling within tasks changes nothing
    by_task = {"easy": [0.9] * 5, "hard": [0.2] * 5}
    res = stratified_bootstrap_iqm(by_task, reps=REPS)
    assert res.iqm == pytest.approx(0.55)  # middle 6 of 10: three 0.2s and three 0.9s
    assert res.ci_high - res.ci_low < 1e-12
    # pooling the tasks (an unstratified bootstrap) would mix them and give a wide interval
    pooled = stratified_bootstrap_iqm({"all": by_task["easy"] + by_task["hard"]}, reps=REPS)
    assert pooled.ci_high - pooled.ci_low > 0.1


# --- figures, page and CLI ------------------------------------------------------------------------


def test_figures_page_and_cli_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    agents = ["drqv2", "shiftnorm", "shiftnorm_critic"]
    params = write_params(tmp_path, agents, ["cartpole_swingup", "walker_walk"], [1, 2], action_repeat=8)
    runs = tmp_path / "runs"
    for a in agents:
        for t in ("cartpole_swingup", "walker_walk"):
            for s in (1, 2):
                evals = linear_evals(4000, 1000, s)
                write_run(runs, a, t, s, evals, action_repeat=8, shift=a != "drqv2")
    out = tmp_path / "report"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "shift_old-run-s1.png").write_bytes(PNG_SIGNATURE)  # stale figure of an earlier report
    main(["--params", str(params), "--runs", str(runs), "--out", str(out), "--reps", str(REPS)])
    printed = capsys.readouterr().out
    assert "profile smoke: 12 runs planned, 12 complete, 0 partial, 0 missing" in printed
    assert "IQM drqv2 @final: 0.019 [" in printed  # (4 + 10, 4 + 20) / 1000 per task -> 0.019
    for name in ("learning_curves.png", "ablation_curves.png", "shift_shiftnorm-walker_walk-s2.png"):
        assert is_png(out / "figures" / name), name
    shift_pngs = sorted(p.name for p in (out / "figures").glob("shift_*.png"))
    assert len(shift_pngs) == 8 and "shift_old-run-s1.png" not in shift_pngs
    page = (out / "README.md").read_text()
    for link in (
        "(figures/learning_curves.png)",
        "(figures/ablation_curves.png)",
        "(figures/shift_shiftnorm_critic-cartpole_swingup-s1.png)",
    ):
        assert link in page
    assert "shiftnorm_critic = “with critic”" in page and "None: every planned run is complete." in page
    # smoke-sized runs show only in the final column; the budgets say why
    assert "19 ± 5 @4k" in page and "missing (s1, s2: reached 4,000 frames < 800,000)" in page

    # without an ablation variant the figure is skipped, and the page says so
    params = write_params(tmp_path, ["drqv2"], ["cartpole_swingup"], [1, 2], action_repeat=8)
    report = build_report(params, runs, out, reps=REPS)
    assert not report.ablation and not (out / "figures" / "ablation_curves.png").exists()
    assert "Skipped: the profile has none of the ablation variants" in (out / "README.md").read_text()
    assert not list((out / "figures").glob("shift_*.png"))


@pytest.mark.system
def test_cli_bad_params_is_one_line_and_exit_2(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text(
        yaml.safe_dump({"profile": {"name": "smoke", "tasks": ["cartpole_swingup"], "seeds": [1]}})
    )
    (tmp_path / "runs").mkdir()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "shiftnorm.report.cli",
            "--params",
            str(params),
            "--runs",
            str(tmp_path / "runs"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr == f"shiftnorm-report: error: {params}: missing key profile.agents\n"


@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ("no_params", "params.yaml: no such file"),
        ("bad_yaml", "params.yaml: not valid YAML"),
        ("seeds_not_ints", "profile.seeds must be a non-empty list of integers"),
        ("no_runs_root", "runs root is not a directory"),
        ("wrong_seed", "metrics.json: seed is 2 but the folder is for 1"),
        ("bad_eval_header", "eval.csv: header 'frame,reward' lacks column(s) env_step, episode_reward"),
        ("bad_eval_value", "eval.csv:3: episode_reward='oops' is not a number"),
    ],
)
def test_cli_bad_input_names_the_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, expected: str
) -> None:
    params = write_params(tmp_path, ["drqv2"], ["cartpole_swingup"], [1])
    runs = tmp_path / "runs"
    folder = write_run(runs, "drqv2", "cartpole_swingup", 1, {0: 1.0, 1000: 2.0})
    if case == "no_params":
        params.unlink()
    elif case == "bad_yaml":
        params.write_text("profile: [unclosed\n")
    elif case == "seeds_not_ints":
        params.write_text(params.read_text().replace("- 1\n", "- one\n", 1))
    elif case == "no_runs_root":
        runs = tmp_path / "nowhere"
    elif case == "wrong_seed":
        metrics = json.loads((folder / "metrics.json").read_text())
        (folder / "metrics.json").write_text(json.dumps({**metrics, "seed": 2}))
    elif case == "bad_eval_header":
        (folder / "eval.csv").write_text("frame,reward\n0,1\n")
    elif case == "bad_eval_value":
        (folder / "eval.csv").write_text("frame,env_step,episode_reward\n0,0,1\n1000,500,oops\n")
    with pytest.raises(SystemExit) as exit_info:
        main(["--params", str(params), "--runs", str(runs), "--out", str(tmp_path / "report")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err
    with pytest.raises(ReportError):  # the library raises; only the CLI turns it into exit 2
        build_report(params, runs, tmp_path / "report", reps=REPS)


# --- published numbers ----------------------------------------------------------------------------


def test_paper_table2_data_file() -> None:
    table = paper_table2()
    assert len(table) == 9 * 4 * 2
    assert {k[0] for k in table} == set(PAPER_AGENTS) and {k[1] for k in table} == set(PAPER_TASKS)
    assert {k[2] for k in table} == {100_000, 500_000}
    p = table["shiftnorm", "walker_walk", 500_000]
    assert (p.mean, p.std) == (886, 78)
    p = table["drqv2", "cartpole_swingup", 100_000]
    assert (p.mean, p.std) == (774, 37)
    p = table["ddpg", "cheetah_run", 500_000]
    assert (p.mean, p.std) == (3, 2)


def test_drqv2_published_curves_data_file() -> None:
    curves = drqv2_curves()
    assert set(curves) == set(PAPER_TASKS) and all(len(points) == 4 for points in curves.values())
    walker = drqv2_curve_at("walker_walk", 1_000_000)
    assert (walker.mean, walker.std, walker.n, walker.frames) == (767, 370, 10, 1_000_000)
    cartpole = drqv2_curve_at("cartpole_swingup", 1_000_000)  # no 1M point: 980k stands for it
    assert (cartpole.mean, cartpole.frames) == (865, 980_000)
    assert drqv2_curve_at("hopper_hop", 2_000_000) is None


def test_shift_figures_state_the_drift_the_optimizer_allows(tmp_path: Path) -> None:
    """Adam at 2e-6 bounds each component's drift by lr x updates in the run's unit: lr px in pixels,
    lr x 46 px in normalized units at 84 + 2*4; the page and figure say so. A run recorded before
    shift_units existed was optimized in pixels."""
    params = write_params(tmp_path, ["shiftnorm"], ["walker_walk"], [1, 2, 3])
    runs = tmp_path / "runs"
    settings = {"aug_lr": 2e-6, "num_seed_frames": 4000, "update_every_steps": 2}  # no unit recorded
    evals = linear_evals(400_000, 100_000, 1)  # shift rows at frames 0 .. 400k, moving 0.01 px per row
    normalized = {"shift_units": "normalized", "image_size": 84, "shift_pad": 4}
    optimizers = {
        1: {"aug_optimizer": "adam"},
        2: {"aug_optimizer": "sgd"},
        3: {"aug_optimizer": "adam", **normalized},
    }
    for seed, optimizer in optimizers.items():
        write_run(
            runs, "shiftnorm", "walker_walk", seed, evals, shift=True, shift_optimizer=settings | optimizer
        )
    out = tmp_path / "report"
    main(["--params", str(params), "--runs", str(runs), "--out", str(out), "--reps", str(REPS)])
    page = (out / "README.md").read_text()
    # (400000 - 4000) frames / (2 steps x 2 frames) = 99,000 updates; 2e-6 px each: 0.198 px at most
    assert "Adam at lr 2e-06: at most ≈0.2 px per component over 99,000 updates" in page
    assert "SGD at lr 2e-06: lr × gradient per update, no a-priori bound (99,000 updates)" in page
    # 1 normalized unit = (84 + 2*4) / 2 = 46 px: 99,000 x 2e-6 x 46 = 9.108 px at most
    assert (
        "Adam at lr 2e-06 in normalized units (46 px each): at most ≈9.1 px per component over 99,000 updates"
        in page
    )
    assert page.count("largest observed range of μ, σ: 0.04 px") == 3
    assert is_png(out / "figures" / "shift_shiftnorm-walker_walk-s1.png")


def test_frame_strips_of_the_final_videos_and_mlflow_links(tmp_path: Path) -> None:
    """Per (agent, task) one strip from the first seed's newest video, with its MLflow run's link;
    the strip's frames are the video's first, middle and last frames, in order."""
    from shiftnorm.runtime.videos import encode_mp4

    params = write_params(tmp_path, ["drqv2", "shiftnorm"], ["cartpole_swingup"], [1, 2])
    runs = tmp_path / "runs"
    folders = {}
    for agent in ("drqv2", "shiftnorm"):
        for seed in (1, 2):
            folder = write_run(runs, agent, "cartpole_swingup", seed, linear_evals(4000, 1000, seed))
            metrics = json.loads((folder / "metrics.json").read_text())
            (folder / "metrics.json").write_text(json.dumps({**metrics, "experiment_id": "7"}))
            folders[agent, seed] = folder
    # a flat-colour clip whose brightness rises frame by frame (0, 50, ..., 250)
    clip = np.repeat(np.linspace(0, 250, 6).astype(np.uint8), 32 * 32 * 3).reshape(6, 32, 32, 3)
    for agent, seed in (("drqv2", 2), ("shiftnorm", 1)):
        videos = folders[agent, seed] / "run" / "videos"
        encode_mp4(np.zeros_like(clip), videos / "step_2000.mp4", fps=10)  # an earlier evaluation's
        encode_mp4(clip, videos / "step_4000.mp4", fps=10)
    out = tmp_path / "report"
    build_report(params, runs, out, reps=REPS)
    page = (out / "README.md").read_text()
    for agent, seed in (("drqv2", 2), ("shiftnorm", 1)):
        assert (
            f"![frames {agent}-cartpole_swingup-s{seed}](figures/frames_{agent}-cartpole_swingup.png)" in page
        )
        link = f"[MLflow run](http://127.0.0.1:5000/#/experiments/7/runs/id-{agent}-{seed})"
        assert f"**{agent} on cartpole_swingup**: {agent}-cartpole_swingup-s{seed}, {link}" in page
    strip = imread(out / "figures" / "frames_drqv2-cartpole_swingup.png")[..., :3]
    # the six frames side by side: the middle row's brightness rises from left to right
    row = strip[strip.shape[0] // 2]
    dark, bright = row[: row.shape[0] // 6].mean(), row[-row.shape[0] // 6 :].mean()
    assert bright > dark + 0.5  # imread scales to [0, 1]
    # a report without videos says so and leaves no stale strip behind
    for folder in folders.values():
        for video in (folder / "run" / "videos").glob("*.mp4") if (folder / "run").is_dir() else []:
            video.unlink()
    build_report(params, runs, out, reps=REPS)
    assert "No planned run has a final evaluation video" in (out / "README.md").read_text()
    assert not list((out / "figures").glob("frames_*.png"))
