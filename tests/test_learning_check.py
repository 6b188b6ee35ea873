"""The learning check: its random baseline, its verdict, a tiny run of the command, and the check itself.

The check itself (``-m learning``, ~7 h on 2 CPU cores at 5 seeds) is deselected by ``make test``;
``make learn-check`` runs it.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from shiftnorm.agents.random_policy import RandomAgent
from shiftnorm.config.compose import CONF_DIR
from shiftnorm.learn_check import (
    RunResult,
    judge,
    load_check_config,
    main,
    planned_runs,
    summary_lines,
    train_command,
)
from shiftnorm.learn_check_baselines import best_constant_action_return, saturated_push_return
from shiftnorm.learn_check_rates import healthy_failure_rate
from shiftnorm.learn_check_store import read_curve, write_curve
from tests.conftest import CHEAP_PIXELS, seed_mlflow_store

# the shipped rules without the order test (it needs each run's final.ckpt, and the recorded runs
# predate it): tests/test_learning_check_order.py and test_eval_videos.py test it
CHECK = {**load_check_config(CONF_DIR / "learn_check.yaml"), "min_gain_over_shuffled_order": None}
ROOT = Path(__file__).resolve().parents[1]


def test_random_agent_draws_uniform_actions_in_training_and_evaluation() -> None:
    torch.manual_seed(0)
    agent = RandomAgent(obs_shape=(9, 84, 84), action_shape=(3,))
    obs = np.zeros((9, 84, 84), np.uint8)
    draws = np.stack([agent.act(obs, step, eval_mode=step % 2 == 0) for step in range(30000)])
    assert draws.shape == (30000, 3) and draws.dtype == np.float32
    assert draws.min() >= -1.0 and draws.max() <= 1.0
    # U(-1, 1): mean 0, variance 1/3; with n = 30000 the standard errors are 0.0033 and 0.0017
    np.testing.assert_allclose(draws.mean(axis=0), 0.0, atol=0.015)
    np.testing.assert_allclose(draws.var(axis=0), 1 / 3, atol=0.008)
    evaluation, training = draws[0::2], draws[1::2]
    assert abs(evaluation.mean() - training.mean()) < 0.02  # evaluation is not deterministic for it
    assert not list(agent.parameters())  # nothing to learn


def test_random_agent_resumes_its_action_stream_from_a_checkpoint() -> None:
    torch.manual_seed(3)
    agent = RandomAgent(obs_shape=(9, 84, 84), action_shape=(2,))
    obs = np.zeros((9, 84, 84), np.uint8)
    for _ in range(5):
        agent.act(obs, 0, False)
    checkpoint: dict = {}
    agent.on_save_checkpoint(checkpoint)
    expected = [agent.act(obs, 0, False) for _ in range(4)]
    torch.manual_seed(99)
    other = RandomAgent(obs_shape=(9, 84, 84), action_shape=(2,))
    other.on_load_checkpoint(checkpoint)
    np.testing.assert_array_equal(np.stack([other.act(obs, 0, False) for _ in range(4)]), np.stack(expected))


def _result(agent: str, seed: int, final: float, status: str = "FINISHED") -> RunResult:
    return RunResult(agent, seed, "id", status, 0, 1.0, [(0, 10.0), (10000, final)])


def _steady(agent: str, seed: int, value: float) -> RunResult:
    return RunResult(agent, seed, "id", "FINISHED", 0, 1.0, [(0, value), (10000, value)])


def test_judge_passes_healthy_runs_and_names_each_failure() -> None:
    check = {**CHECK, "thresholds": {"drqv2": 150, "shiftnorm": 120}, "min_ratio_over_random": 3}
    check |= {"score_last_evals": 1, "min_passing_seeds": None}  # the final evaluation, every seed
    randoms = [_result("random", 1, 30.0), _result("random", 2, 35.0)]
    healthy = [_result("drqv2", 1, 160.0), _result("drqv2", 2, 150.0), _result("shiftnorm", 1, 121.0)]
    blind = {1: 100.0, 2: 110.0}
    assert judge(check, randoms + healthy, blind) == []

    low = judge(check, [*randoms, _result("shiftnorm", 2, 119.9)], blind)
    assert low == ["shiftnorm seed 2: final eval return 119.9 < threshold 120"]

    crashed = judge(check, [*randoms, _result("drqv2", 1, 500.0, status="FAILED")], blind)
    assert len(crashed) == 1 and crashed[0].startswith("drqv2 seed 1: run FAILED")

    # a threshold that a lucky random policy could reach does not count as evidence
    lucky = [_steady("random", 1, 55.0), _result("drqv2", 1, 400.0)]
    assert judge(check, lucky, blind) == [
        "drqv2: threshold 150 is below 3x the random policy's mean eval return 55.0 on seed 1; "
        "the check cannot tell learning from chance"
    ]
    # the random policy does not learn: its return is the mean of all its evaluations, not one lucky
    # last evaluation (measured: 3-episode means of 17 to 122 in one run)
    noisy = RunResult("random", 1, "id", "FINISHED", 0, 1.0, [(0, 20.0), (10000, 20.0), (20000, 80.0)])
    assert judge(check, [noisy, _result("drqv2", 1, 160.0)], blind) == []
    # nor does one that a constant action reaches without looking at the pixels
    assert judge(check, [*randoms, _result("shiftnorm", 2, 300.0)], {2: 120.0}) == [
        "shiftnorm: threshold 120 is not above 120.0, what a constant action scores on seed 2; "
        "reaching it does not show a policy that looks at the pixels"
    ]


def test_the_summary_columns_line_up_under_a_control_name_longer_than_12() -> None:
    """reward_shuffle and action_shuffle (14 characters) overflowed the 12-wide name column, so
    their rows' seeds and scores stood two characters right of the header's (R5c's log)."""
    rows = [
        _result("random", 5, 40.0),
        _result("shiftnorm", 5, 170.0),
        replace(_result("reward_shuffle", 5, 119.2), control_of="shiftnorm"),
    ]
    header, *lines = summary_lines(CHECK, rows)
    seed_end = header.index("seed") + len("seed")
    score_end = header.index("score") + len("score")
    for line, expected_score in zip(lines, ["25.0", "90.0", "64.6"], strict=True):
        assert line[seed_end - 1] == "5" and line[seed_end] == " ", line
        assert line[:score_end].endswith(expected_score), line


def test_best_constant_action_return_on_cartpole_swingup() -> None:
    # measured: a = +-1 slams the cart into a wall (~72-76), and the
    # best level on a 41-point grid, a = +-0.4, swings the pole part-way (~175)
    ends = saturated_push_return("cartpole_swingup", 1, episodes=1)
    assert 70.0 < ends < 80.0
    assert 165.0 < best_constant_action_return("cartpole_swingup", 1, episodes=1) < 185.0


def test_the_check_config_names_which_constant_actions_to_beat(tmp_path: Path) -> None:
    assert CHECK["beat_constant_actions"] in ("saturated", "best")
    bad = {**CHECK, "beat_constant_actions": "some"}
    OmegaConf.save(OmegaConf.create(bad), tmp_path / "check.yaml")
    with pytest.raises(ValueError, match=r"beat_constant_actions='some' \(allowed: saturated, best\)"):
        load_check_config(tmp_path / "check.yaml")


def test_each_agent_gets_its_own_overrides_after_the_shared_ones(tmp_path: Path) -> None:
    check = {
        **CHECK,
        "thresholds": {"drqv2": 150, "shiftnorm": 120},
        "learner_overrides": ["agent.model.hidden_dim=256"],
        "agent_overrides": {"shiftnorm": ["task.num_train_frames=30000", "perf.compile=true"]},
    }
    own = train_command(check, "shiftnorm", 1, tmp_path, ["seed=3"])
    assert own[-4:] == [
        "agent.model.hidden_dim=256",
        "task.num_train_frames=30000",
        "perf.compile=true",
        "seed=3",
    ]
    drqv2 = train_command(check, "drqv2", 1, tmp_path, [])
    assert drqv2[-1] == "agent.model.hidden_dim=256" and "perf.compile=true" not in drqv2
    baseline = train_command(check, "random", 1, tmp_path, [])
    assert not {"agent.model.hidden_dim=256", "perf.compile=true"} & set(baseline)

    OmegaConf.save(OmegaConf.create({**check, "agent_overrides": {"sac": ["x=1"]}}), tmp_path / "c.yaml")
    with pytest.raises(ValueError, match=r"agent_overrides names sac \(allowed: drqv2, shiftnorm\)"):
        load_check_config(tmp_path / "c.yaml")


def test_a_run_scores_the_mean_of_its_last_evaluations() -> None:
    check = {**CHECK, "thresholds": {"drqv2": 150}, "score_last_evals": 2, "min_passing_seeds": None}
    randoms = [_steady("random", 1, 30.0)]
    # the last evaluation alone (100) would fail, the one before alone (200) would pass: (200 + 100) / 2
    dip = RunResult("drqv2", 1, "id", "FINISHED", 0, 1.0, [(0, 10.0), (10000, 200.0), (20000, 100.0)])
    assert dip.score(2) == 150.0 and dip.score(1) == 100.0 and dip.score(5) == pytest.approx(310 / 3)
    assert judge(check, [*randoms, dip], {1: 75.0}) == []
    short = RunResult("drqv2", 1, "id", "FINISHED", 0, 1.0, [(0, 10.0), (10000, 199.8), (20000, 100.0)])
    assert judge(check, [*randoms, short], {1: 75.0}) == [
        "drqv2 seed 1: mean of the last 2 eval returns 149.9 < threshold 150"
    ]


def test_an_agent_passes_when_k_of_its_n_seeds_reach_the_threshold() -> None:
    check = {**CHECK, "thresholds": {"drqv2": 150}, "score_last_evals": 1, "seeds": [1, 2, 3]}
    randoms = [_steady("random", s, 30.0) for s in (1, 2, 3)]
    blind = {s: 75.0 for s in (1, 2, 3)}
    one_low = [_result("drqv2", 1, 160.0), _result("drqv2", 2, 100.0), _result("drqv2", 3, 170.0)]
    assert judge({**check, "min_passing_seeds": 2}, randoms + one_low, blind) == []
    assert judge({**check, "min_passing_seeds": None}, randoms + one_low, blind) == [
        "drqv2 seed 2: final eval return 100.0 < threshold 150"
    ]
    two_low = [_result("drqv2", 1, 160.0), _result("drqv2", 2, 100.0), _result("drqv2", 3, 90.0)]
    assert judge({**check, "min_passing_seeds": 2}, randoms + two_low, blind) == [
        "drqv2 seed 2: final eval return 100.0 < threshold 150",
        "drqv2 seed 3: final eval return 90.0 < threshold 150",
        "drqv2: 1 of 3 seeds reached its threshold; at least 2 must",
    ]
    # a run that did not finish fails the check whatever k is
    crashed = [*one_low[:2], _result("drqv2", 3, 170.0, status="FAILED")]
    failures = judge({**check, "min_passing_seeds": 1}, randoms + crashed, blind)
    assert failures == ["drqv2 seed 3: run FAILED (exit 0), no final evaluation"]


def _recorded(name: str, agent: str, seed: int) -> RunResult:
    """An evaluation curve of docs/learning-check/, as the check reads one."""
    curve = read_curve(ROOT / "docs" / "learning-check" / f"{name}.csv")
    return RunResult(agent, seed, name, "FINISHED", 0, 0.0, curve)


def test_a_written_curve_reads_back_and_a_calibration_file_gives_its_eval_rows(tmp_path: Path) -> None:
    run = RunResult("drqv2", 3, "id", "FINISHED", 0, 1.0, [(0, 12.34567), (10000, 150.0)])
    assert read_curve(write_curve(run, tmp_path)) == [(0, 12.346), (10000, 150.0)]  # 3 decimals
    (tmp_path / "old.csv").write_text("frame,kind,return\n0,eval,5.5\n1000,train,9.0\n2000,eval,7.25\n")
    assert read_curve(tmp_path / "old.csv") == [(0, 5.5), (2000, 7.25)]


# the saturated push (+-1) on seeds 1-5 over 10 evaluation episodes, as the command measured it
SATURATED_PUSH = {1: 74.9, 2: 75.3, 3: 75.2, 4: 74.9, 5: 75.1}
# the best of the constant actions on seeds 1-5, as the command measured it (docs/learning-check.md)
BEST_CONSTANT = {1: 175.3, 2: 173.9, 3: 174.0, 4: 174.5, 5: 174.5}
RANDOMS = [("random-M0-fp32-avx2-seed1", 1)] + [(f"random-Z-fp32-seed{s}", s) for s in (2, 3, 4, 5)]


def test_the_shipped_rules_pass_this_budgets_healthy_runs_and_fail_its_stuck_and_broken_ones() -> None:
    """conf/learn_check.yaml's rules on the curves its record counts (fp32, the AVX2-only EPYC; the
    budget since 2026-12-24, docs/learning-check.md): DrQ-v2's H5, H6, K2, P5 and ShiftNorm's N2, M4, M5
    pass; ShiftNorm's M1 and L1 (stuck at the push) and DrQ-v2's P1 (off it at 60k frames) fail alone;
    the actor-sign-flipped runs F2 and O fail."""
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    healthy = [
        _recorded("candidate-H5-drqv2-48px-b32-anneal10k-fp32-avx2-seed2", "drqv2", 2),
        _recorded("candidate-H6-drqv2-48px-b32-anneal10k-fp32-avx2-seed3", "drqv2", 3),
        _recorded("candidate-K2-drqv2-48px-b32-anneal10k-fp32-avx2-seed4", "drqv2", 4),
        _recorded("candidate-P5-drqv2-48px-b32-anneal10k-fp32-avx2-seed5", "drqv2", 5),
        _recorded("candidate-N2-shiftnorm-48px-b32-30k-fp32-avx2-seed2", "shiftnorm", 2),
        _recorded("candidate-M4-shiftnorm-48px-b32-30k-fp32-avx2-seed4", "shiftnorm", 4),
        _recorded("candidate-M5-shiftnorm-48px-b32-30k-fp32-avx2-seed5", "shiftnorm", 5),
    ]
    failing = {  # each fails alone, with its score, and passes its agent with the others (1 of 5 must)
        "74.9": _recorded("candidate-M1-shiftnorm-48px-b32-30k-fp32-avx2-seed1", "shiftnorm", 1),
        "74.6": _recorded("candidate-L1-shiftnorm-48px-b32-30k-fp32-avx2-seed3", "shiftnorm", 3),
        "129.1": _recorded("candidate-P1-drqv2-48px-b32-anneal10k-fp32-avx2-seed1", "drqv2", 1),
    }
    assert judge(CHECK, randoms + healthy + list(failing.values()), SATURATED_PUSH) == []
    for score, bad in failing.items():
        failures = judge(CHECK, [*randoms, bad], SATURATED_PUSH)
        assert failures == [
            f"{bad.agent} seed {bad.seed}: mean of the last 2 eval returns {score} < threshold 150",
            f"{bad.agent}: 0 of 1 seeds reached its threshold; at least 1 must",
        ]
    for name, agent in [
        ("calibration-F2-broken-seed1", "drqv2"),
        ("calibration-O-shiftnorm-broken-seed1", "shiftnorm"),
    ]:
        failures = judge(CHECK, [*randoms, _recorded(name, agent, 1)], SATURATED_PUSH)
        assert len(failures) == 2 and failures[0].startswith(f"{agent} seed 1: "), (name, failures)
        assert failures[1] == f"{agent}: 0 of 1 seeds reached its threshold; at least 1 must"  # k of n
    # DrQ-v2's seed 3 passes on the mean of its last 2 evaluations (214.0, 123.8), not on its last
    h6 = healthy[1]
    assert judge({**CHECK, "score_last_evals": 1}, [*randoms, h6], SATURATED_PUSH)[0] == (
        "drqv2 seed 3: final eval return 123.8 < threshold 150"
    )


def test_at_one_thread_shiftnorms_seed_2_fails_and_either_learners_five_seeds_still_pass_1_of_5() -> None:
    """The runs at 1 thread (docs/learning-check.md "ShiftNorm at one thread"): ShiftNorm's seed 2
    (T3) sits at the push where 2 threads passed it (N2, 170.1), DrQ-v2's (T2) passes as at 2 (H5).
    Put in place of their 2-thread runs, each learner's five seeds still pass the shipped 1 of 5."""
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    t3 = _recorded("candidate-T3-shiftnorm-48px-b32-30k-fp32-avx2-1thread-seed2", "shiftnorm", 2)
    t2 = _recorded("candidate-T2-drqv2-48px-b32-anneal10k-fp32-avx2-1thread-seed2", "drqv2", 2)
    assert judge(CHECK, [*randoms, t3], SATURATED_PUSH) == [
        "shiftnorm seed 2: mean of the last 2 eval returns 74.9 < threshold 150",
        "shiftnorm: 0 of 1 seeds reached its threshold; at least 1 must",
    ]
    assert judge(CHECK, [*randoms, t2], SATURATED_PUSH) == []
    shiftnorm = "candidate-{}-shiftnorm-48px-b32-30k-fp32-avx2-seed{}"
    drqv2 = "candidate-{}-drqv2-48px-b32-anneal10k-fp32-avx2-seed{}"
    other_seeds = {  # each learner's recorded 2-thread runs of seeds 1, 3, 4, 5
        ("shiftnorm", shiftnorm): {1: "M1", 3: "L1", 4: "M4", 5: "M5"},
        ("drqv2", drqv2): {1: "P1", 3: "H6", 4: "K2", 5: "P5"},
    }
    others = [
        _recorded(pattern.format(run, seed), agent, seed)
        for (agent, pattern), runs in other_seeds.items()
        for seed, run in runs.items()
    ]
    assert judge(CHECK, [*randoms, t3, t2, *others], SATURATED_PUSH) == []


def test_at_one_thread_alone_each_learner_passes_1_of_5_shiftnorm_on_seed_5() -> None:
    """Every 1-thread run of this budget, judged without any 2-thread one (docs/learning-check.md
    "ShiftNorm's seed 5 at one thread"): ShiftNorm's seed 5 (T4, 214.4; 164.7 at 2 threads, M5) passes
    where its seed 2 (T3) failed, so with DrQ-v2's seed 2 (T2) both learners pass the shipped 1 of 5."""
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    t4 = _recorded("candidate-T4-shiftnorm-48px-b32-30k-fp32-avx2-1thread-seed5", "shiftnorm", 5)
    t3 = _recorded("candidate-T3-shiftnorm-48px-b32-30k-fp32-avx2-1thread-seed2", "shiftnorm", 2)
    t2 = _recorded("candidate-T2-drqv2-48px-b32-anneal10k-fp32-avx2-1thread-seed2", "drqv2", 2)
    assert judge(CHECK, [*randoms, t4], SATURATED_PUSH) == []
    assert judge({**CHECK, "thresholds": {"shiftnorm": 214.5}}, [*randoms, t4], SATURATED_PUSH) == [
        "shiftnorm seed 5: mean of the last 2 eval returns 214.4 < threshold 214.5",
        "shiftnorm: 0 of 1 seeds reached its threshold; at least 1 must",
    ]
    assert judge(CHECK, [*randoms, t2, t3, t4], SATURATED_PUSH) == []


def test_at_one_thread_action_shuffle_passes_seed_5_too_so_the_check_fails_there_at_either_count() -> None:
    """action_shuffle on seed 5 at 1 thread (T5a, docs/learning-check.md "action_shuffle on seed 5 at
    one thread"): 169.1 with an order gain of +73.9 (183.7 at 2 threads, R5a). Judged beside the
    healthy 1-thread T4 (214.4), the check fails on it alone: its pass of seed 5 is no one rounding's."""
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    t4 = _recorded("candidate-T4-shiftnorm-48px-b32-30k-fp32-avx2-1thread-seed5", "shiftnorm", 5)
    t5a = _recorded(
        "control-T5a-action_shuffle-shiftnorm-48px-b32-30k-fp32-avx2-1thread-seed5", "action_shuffle", 5
    )
    # as the command measured it: closed loop 179.4, its own actions shuffled 105.5
    t5a = replace(t5a, control_of="shiftnorm", closed_loop_return=179.4, shuffled_return=105.5)
    assert judge(CHECK, [*randoms, t4, t5a], SATURATED_PUSH) == [
        "control action_shuffle seed 5: mean of the last 2 eval returns 169.1 >= shiftnorm's threshold 150; "
        "the check cannot tell this broken build from a healthy one"
    ]


def test_the_shipped_rules_catch_this_budgets_four_controls_and_action_shuffle_only_on_the_last_2() -> None:
    """The four controls at this budget (runs R2a-R2d, ShiftNorm seed 2, fp32, AVX2-only EPYC;
    docs/learning-check.md "The four controls at this budget") are caught by conf/learn_check.yaml's
    rules beside the healthy N2 on the same seed; action_shuffle (146.0) only because the score is
    the mean of the last 2 evaluations: its last one, 154.4, reaches the threshold, and the order test
    (off here) would not catch it either (its final weights gain +73.5, the docs)."""
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    healthy = _recorded("candidate-N2-shiftnorm-48px-b32-30k-fp32-avx2-seed2", "shiftnorm", 2)
    controls = {
        name: replace(
            _recorded(f"control-{run}-{name}-shiftnorm-48px-b32-30k-fp32-avx2-seed2", name, 2),
            control_of="shiftnorm",
        )
        for run, name in [
            ("R2a", "action_shuffle"),
            ("R2b", "blind"),
            ("R2c", "reward_shuffle"),
            ("R2d", "actor_sign"),
        ]
    }
    scores = {name: round(r.score(CHECK["score_last_evals"]), 1) for name, r in controls.items()}
    assert scores == {"action_shuffle": 146.0, "blind": 74.9, "reward_shuffle": 74.9, "actor_sign": 58.9}
    assert judge(CHECK, [*randoms, healthy, *controls.values()], SATURATED_PUSH) == []
    assert judge(
        {**CHECK, "score_last_evals": 1}, [*randoms, healthy, *controls.values()], SATURATED_PUSH
    ) == [
        "control action_shuffle seed 2: final eval return 154.4 >= shiftnorm's threshold 150; "
        "the check cannot tell this broken build from a healthy one"
    ]


def test_the_shipped_rules_fail_this_budget_on_action_shuffles_seed_5_and_catch_it_on_seeds_2_and_4() -> None:
    """action_shuffle on every seed where the healthy ShiftNorm passes (control_seeds: R2a, R4a,
    R5a; docs/learning-check.md "action_shuffle on seeds 2, 4 and 5"): caught on 2 (146.0) and 4
    (95.1, after 213.4 at 10k frames), not on 5 (183.7, above the healthy M5's 164.7), so the
    shipped check fails at this budget, as `make learn-check` does."""
    # the action_shuffle runs the shipped check plans, each judged on its recorded curve
    shipped = planned_runs(CHECK, argparse.Namespace(agents=None, controls=["action_shuffle"], seeds=None))
    seeds = [seed for name, seed in shipped if name == "action_shuffle"]
    assert seeds == [2, 4, 5]
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    healthy_runs, control_runs = {2: "N2", 4: "M4", 5: "M5"}, {2: "R2a", 4: "R4a", 5: "R5a"}
    healthy = [
        _recorded(f"candidate-{healthy_runs[s]}-shiftnorm-48px-b32-30k-fp32-avx2-seed{s}", "shiftnorm", s)
        for s in seeds
    ]
    name = "control-{}-action_shuffle-shiftnorm-48px-b32-30k-fp32-avx2-seed{}"
    controls = [
        replace(_recorded(name.format(control_runs[s], s), "action_shuffle", s), control_of="shiftnorm")
        for s in seeds
    ]
    assert [round(r.score(CHECK["score_last_evals"]), 1) for r in controls] == [146.0, 95.1, 183.7]
    assert [round(r.score(CHECK["score_last_evals"]), 1) for r in healthy] == [170.1, 157.2, 164.7]
    assert judge(CHECK, [*randoms, *healthy, *controls], SATURATED_PUSH) == [
        "control action_shuffle seed 5: mean of the last 2 eval returns 183.7 >= shiftnorm's threshold 150; "
        "the check cannot tell this broken build from a healthy one"
    ]


def _seed_controls(seed: int, healthy_run: str) -> tuple[list[RunResult], RunResult, list[RunResult]]:
    """The random policies, ShiftNorm's healthy run on ``seed`` and its controls R<seed>a-c there
    (action_shuffle, blind, reward_shuffle), as the check reads them."""
    randoms = [_recorded(name, "random", s) for name, s in RANDOMS]
    run = f"candidate-{healthy_run}-shiftnorm-48px-b32-30k-fp32-avx2-seed{seed}"
    healthy = _recorded(run, "shiftnorm", seed)
    controls = [
        replace(
            _recorded(f"control-R{seed}{run}-{name}-shiftnorm-48px-b32-30k-fp32-avx2-seed{seed}", name, seed),
            control_of="shiftnorm",
        )
        for run, name in [("a", "action_shuffle"), ("b", "blind"), ("c", "reward_shuffle")]
    ]
    return randoms, healthy, controls


def test_on_seed_5_the_shipped_rules_catch_three_controls_and_fail_only_on_action_shuffle() -> None:
    """The four controls run on ShiftNorm's seed 5 (R5a-R5d, docs/learning-check.md "blind and
    reward_shuffle on seed 5", "actor_sign on seed 5"), judged beside the healthy M5 (164.7): blind
    sits at the saturated push, reward_shuffle's score (119.2) and actor_sign's (11.3) are caught, so
    the check's one failure there is action_shuffle's (183.7)."""
    randoms, healthy, controls = _seed_controls(5, "M5")
    actor_sign = _recorded("control-R5d-actor_sign-shiftnorm-48px-b32-30k-fp32-avx2-seed5", "actor_sign", 5)
    controls.append(replace(actor_sign, control_of="shiftnorm"))
    assert [round(r.score(CHECK["score_last_evals"]), 1) for r in controls] == [183.7, 75.0, 119.2, 11.3]
    assert judge(CHECK, [*randoms, healthy, *controls], SATURATED_PUSH) == [
        "control action_shuffle seed 5: mean of the last 2 eval returns 183.7 >= shiftnorm's threshold 150; "
        "the check cannot tell this broken build from a healthy one"
    ]
    # reward_shuffle left the push at its last evaluation (163.2): judged on it alone, it passes too
    assert judge({**CHECK, "score_last_evals": 1}, [*randoms, healthy, *controls], SATURATED_PUSH) == [
        f"control {name} seed 5: final eval return {last} >= shiftnorm's threshold 150; "
        "the check cannot tell this broken build from a healthy one"
        for name, last in [("action_shuffle", 178.2), ("reward_shuffle", 163.2)]
    ]
    # actor_sign is caught on its score alone, not only beside the healthy run
    assert judge(CHECK, [*randoms, controls[-1]], SATURATED_PUSH) == []


def test_on_seed_4_the_shipped_rules_catch_all_four_controls() -> None:
    """The four controls run on ShiftNorm's seed 4 (R4a-R4d, docs/learning-check.md "blind and
    reward_shuffle on seed 4", "actor_sign on seed 4"), judged beside the healthy M4 (157.2): each
    stays below 150, so on seed 4 the check passes where on seed 5 it fails on action_shuffle."""
    randoms, healthy, controls = _seed_controls(4, "M4")
    actor_sign = _recorded("control-R4d-actor_sign-shiftnorm-48px-b32-30k-fp32-avx2-seed4", "actor_sign", 4)
    controls.append(replace(actor_sign, control_of="shiftnorm"))
    assert [round(r.score(CHECK["score_last_evals"]), 1) for r in controls] == [95.1, 75.3, 75.3, 16.8]
    assert judge(CHECK, [*randoms, healthy, *controls], SATURATED_PUSH) == []
    # caught on its score alone, not only beside the healthy run
    assert judge(CHECK, [*randoms, controls[-1]], SATURATED_PUSH) == []


# DrQ-v2 at 120k frames (runs D1, D2, D4, D5): seed -> the order test's (closed loop, own actions
# shuffled) as the command measured them (None: not run, below the threshold)
AT_120K_ORDER = {1: None, 2: (161.1, 112.4), 4: (246.6, 79.8), 5: (164.3, 106.4)}


def _drqv2_at_120k(seed: int) -> RunResult:
    run = _recorded(f"candidate-D{seed}-drqv2-48px-b32-anneal10k-120k-fp32-avx2-seed{seed}", "drqv2", seed)
    order = AT_120K_ORDER[seed]
    return run if order is None else replace(run, closed_loop_return=order[0], shuffled_return=order[1])


def test_at_twice_drqv2s_budget_seed_4_scores_above_every_untrained_law_and_action_shuffle_does_not() -> None:
    """DrQ-v2 at 120k frames on seed 4 (D4, docs/learning-check.md "Twice DrQ-v2's budget on these
    cores") and the action_shuffle build of DrQ-v2 at the same budget and seed (D4a). Judged at a
    threshold of 240, above the best untrained feedback law of any of seeds 2, 4 and 5 (234.8), with
    the best constant action (174.5 on seed 4) to beat and the order test on: D4 passes, D4a is
    caught. At the shipped 60k frames the same seed's run (K2) scores 202.7, which fails there."""
    check = {**CHECK, "thresholds": {"drqv2": 240}, "min_gain_over_shuffled_order": 30}
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    d4 = _drqv2_at_120k(4)
    d4a = _recorded(
        "control-D4a-action_shuffle-drqv2-48px-b32-anneal10k-120k-fp32-avx2-seed4", "action_shuffle", 4
    )
    d4a = replace(d4a, control_of="drqv2")
    assert round(d4.score(2), 1) == 246.8 and round(d4a.score(2), 1) == 74.9
    assert judge(check, [*randoms, d4, d4a], BEST_CONSTANT) == []
    # D4's first 60k frames are K2's curve, to the printed digit: K2 is D4 stopped at 60k frames
    k2 = _recorded("candidate-K2-drqv2-48px-b32-anneal10k-fp32-avx2-seed4", "drqv2", 4)
    assert d4.curve[:7] == k2.curve
    assert judge(check, [*randoms, k2], BEST_CONSTANT) == [
        "drqv2 seed 4: mean of the last 2 eval returns 202.7 < threshold 240",
        "drqv2: 0 of 1 seeds reached its threshold; at least 1 must",
    ]
    # the control would be caught only if it stays below the threshold: a D4a that scored as D4 does fails
    as_healthy = replace(d4a, curve=d4.curve)
    assert judge(check, [*randoms, d4, as_healthy], BEST_CONSTANT) == [
        "control action_shuffle seed 4: mean of the last 2 eval returns 246.8 >= drqv2's threshold 240; "
        "the check cannot tell this broken build from a healthy one"
    ]


def test_at_twice_drqv2s_budget_seed_1_falls_back_below_the_threshold_so_one_of_two_seeds_passes() -> None:
    """DrQ-v2 at 120k frames on seed 1 (D1, docs/learning-check.md "DrQ-v2's seed 1 at 120k frames"):
    P1 continued, it peaks at 223.7 (80k frames), below the best untrained law of seeds 2, 4 and 5,
    and ends at 132.0. Judged with D4 at 240: one of the two seeds passes, and from that record the
    rule "1 of 5" would fail a healthy build 3/28 of the time, over the 5% bound."""
    check = {**CHECK, "thresholds": {"drqv2": 240}, "min_gain_over_shuffled_order": 30}
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    d1 = _drqv2_at_120k(1)
    d4 = _drqv2_at_120k(4)
    p1 = _recorded("candidate-P1-drqv2-48px-b32-anneal10k-fp32-avx2-seed1", "drqv2", 1)
    assert d1.curve[:7] == p1.curve  # D1 is P1 continued, to the printed digit
    assert round(d1.score(2), 1) == 132.0
    assert max(value for _, value in d1.curve) < 234.8  # never above the best untrained law
    # alone, D1 fails 240 (beside the best constant action) as it fails the shipped 150 (beside the push)
    for threshold, to_beat in ((150, SATURATED_PUSH), (240, BEST_CONSTANT)):
        alone = {**check, "thresholds": {"drqv2": threshold}}
        assert judge(alone, [*randoms, d1], to_beat) == [
            f"drqv2 seed 1: mean of the last 2 eval returns 132.0 < threshold {threshold}",
            "drqv2: 0 of 1 seeds reached its threshold; at least 1 must",
        ]
    # with D4, "1 of n" passes and "every seed" does not
    assert judge(check, [*randoms, d1, d4], BEST_CONSTANT) == []
    assert judge({**check, "min_passing_seeds": None}, [*randoms, d1, d4], BEST_CONSTANT) == [
        "drqv2 seed 1: mean of the last 2 eval returns 132.0 < threshold 240"
    ]
    # 1 pass of 2 recorded: P(0 of 5 pass) = E[(1 - p)^5], p ~ Beta(2, 2) = 6 B(2, 7) = 6 * 1! 6! / 8! = 3/28
    assert healthy_failure_rate(5, 1, passed=1, runs=2) == pytest.approx(3 / 28)


def test_shiftnorm_at_drqv2s_budget_on_seed_4_passes_at_150_but_not_above_the_best_constant() -> None:
    """ShiftNorm at 60k frames on seed 4 (S4, docs/learning-check.md "ShiftNorm at DrQ-v2's budget"):
    M4 continued, it peaks at 212.9 and scores 171.1, a pass at the shipped 150 (order gain +82.8)
    and below seed 4's best constant action (174.5); paired with DrQ-v2's K2 at the same budget, -31.6."""
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    s4 = _recorded("candidate-S4-shiftnorm-48px-b32-60k-fp32-avx2-seed4", "shiftnorm", 4)
    s4 = replace(s4, closed_loop_return=182.1, shuffled_return=99.3)  # as the command measured them
    m4 = _recorded("candidate-M4-shiftnorm-48px-b32-30k-fp32-avx2-seed4", "shiftnorm", 4)
    assert s4.curve[:4] == m4.curve  # S4 is M4 continued, to the printed digit
    assert round(s4.score(2), 1) == 171.1
    check = {**CHECK, "min_gain_over_shuffled_order": 30}
    assert judge(check, [*randoms, s4], SATURATED_PUSH) == []
    # a threshold that beats seed 4's best constant action (174.5) fails S4
    above_best = {**check, "thresholds": {"shiftnorm": 175}}
    assert judge(above_best, [*randoms, s4], BEST_CONSTANT) == [
        "shiftnorm seed 4: mean of the last 2 eval returns 171.1 < threshold 175",
        "shiftnorm: 0 of 1 seeds reached its threshold; at least 1 must",
    ]
    k2 = _recorded("candidate-K2-drqv2-48px-b32-anneal10k-fp32-avx2-seed4", "drqv2", 4)
    assert round(s4.score(2) - k2.score(2), 1) == -31.6


def test_at_twice_drqv2s_budget_seed_2_stays_on_its_plateau_so_one_of_three_seeds_clears_240() -> None:
    """DrQ-v2 at 120k frames on seed 2 (D2, docs/learning-check.md "DrQ-v2 at 120k frames on seeds 2
    and 5"): H5 continued, it stays at 150-195 from 30k frames on and scores 177.4, a pass of the
    shipped rules (order gain +48.6) but below the best untrained law of its own seed (234.8). With
    D1 and D4 at 240, one of three seeds passes, and "1 of 5" would fail a healthy build 1/6 of the
    time from that record."""
    check = {**CHECK, "thresholds": {"drqv2": 240}, "min_gain_over_shuffled_order": 30}
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    d2 = _drqv2_at_120k(2)
    h5 = _recorded("candidate-H5-drqv2-48px-b32-anneal10k-fp32-avx2-seed2", "drqv2", 2)
    assert d2.curve[:7] == h5.curve  # D2 is H5 continued, to the printed digit
    assert round(d2.score(2), 1) == 177.4
    plateau = [value for frame, value in d2.curve if frame >= 30000]
    assert 150 < min(plateau) < max(plateau) < 234.8  # from 30k frames on, between 150 and seed 2's best law
    # alone: a pass of the shipped rules (150, the push to beat, order gain 48.6 >= 30), a fail at 240
    shipped = {**CHECK, "min_gain_over_shuffled_order": 30}
    assert judge(shipped, [*randoms, d2], SATURATED_PUSH) == []
    assert judge(check, [*randoms, d2], BEST_CONSTANT) == [
        "drqv2 seed 2: mean of the last 2 eval returns 177.4 < threshold 240",
        "drqv2: 0 of 1 seeds reached its threshold; at least 1 must",
    ]
    d1, d4 = _drqv2_at_120k(1), _drqv2_at_120k(4)
    assert judge(check, [*randoms, d1, d2, d4], BEST_CONSTANT) == []  # "1 of n": D4 alone carries it
    # 1 pass of 3 recorded: P(0 of 5) = E[(1 - p)^5], p ~ Beta(2, 3) = B(2, 8) / B(2, 3) = (1/72) / (1/12)
    assert healthy_failure_rate(5, 1, passed=1, runs=3) == pytest.approx(1 / 6)


def test_at_twice_drqv2s_budget_seed_5_ends_below_its_best_constant_so_one_of_four_seeds_clears_240() -> None:
    """DrQ-v2 at 120k frames on seed 5 (D5, docs/learning-check.md "DrQ-v2 at 120k frames on seeds 2
    and 5"): P5 continued, it scores 168.8 (order gain +57.9), below seed 5's best constant action
    (174.5). With D1, D2 and D4 at 240, one of four seeds passes, and "1 of 5" would fail a healthy
    build 2/9 of the time from that record; at the shipped 150, three of the four pass."""
    check = {**CHECK, "thresholds": {"drqv2": 240}, "min_gain_over_shuffled_order": 30}
    randoms = [_recorded(name, "random", seed) for name, seed in RANDOMS]
    d5 = _drqv2_at_120k(5)
    p5 = _recorded("candidate-P5-drqv2-48px-b32-anneal10k-fp32-avx2-seed5", "drqv2", 5)
    assert d5.curve[:7] == p5.curve  # D5 is P5 continued, to the printed digit
    assert round(d5.score(2), 1) == 168.8 < BEST_CONSTANT[5]
    # alone, beside seed 5's best constant action, it fails any threshold that beats that action
    above_best = {**check, "thresholds": {"drqv2": 175}}
    assert judge(above_best, [*randoms, d5], BEST_CONSTANT) == [
        "drqv2 seed 5: mean of the last 2 eval returns 168.8 < threshold 175",
        "drqv2: 0 of 1 seeds reached its threshold; at least 1 must",
    ]
    at_120k = [_drqv2_at_120k(seed) for seed in (1, 2, 4, 5)]
    assert [round(r.score(2), 1) for r in at_120k] == [132.0, 177.4, 246.8, 168.8]
    # at 240, "2 of n" fails: only D4 passes
    assert judge({**check, "min_passing_seeds": 2}, [*randoms, *at_120k], BEST_CONSTANT)[-1] == (
        "drqv2: 1 of 4 seeds reached its threshold; at least 2 must"
    )
    # at the shipped 150 (the push to beat), three of the four pass: D1 alone fails
    shipped = {**CHECK, "min_gain_over_shuffled_order": 30}
    assert judge({**shipped, "min_passing_seeds": None}, [*randoms, *at_120k], SATURATED_PUSH) == [
        "drqv2 seed 1: mean of the last 2 eval returns 132.0 < threshold 150"
    ]
    # 1 pass of 4 recorded: P(0 of 5) = E[(1 - p)^5], p ~ Beta(2, 4) = B(2, 9) / B(2, 4) = (1/90) / (1/20)
    assert healthy_failure_rate(5, 1, passed=1, runs=4) == pytest.approx(2 / 9)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("score_last_evals", 0, "score_last_evals=0 (allowed: an integer >= 1)"),
        (
            "min_passing_seeds",
            6,
            "min_passing_seeds=6 (allowed: null for every seed, or 1 to 5, the number of seeds)",
        ),
        ("max_healthy_failure_rate", 5, "max_healthy_failure_rate=5 (allowed: a number between 0 and 1)"),
        (
            "recorded_runs",
            {"drqv2": {"32-true": {"passed": 4, "runs": 3}}},
            "recorded_runs.drqv2.32-true={'passed': 4, 'runs': 3} "
            "(allowed: {passed: P, runs: R}, 0 <= P <= R)",
        ),
        (  # a record without its precision (the form before 2026-12-21)
            "recorded_runs",
            {"drqv2": {"passed": 3, "runs": 4}},
            "recorded_runs.drqv2.passed: not a trainer.precision (allowed: 32-true, bf16-mixed, 16-mixed)",
        ),
        (
            "recorded_runs",
            {"drqv3": {"passed": 1, "runs": 1}},
            "recorded_runs names 'drqv3' (allowed: the agent configs, ddpg, drqv2, random,",
        ),
    ],
)
def test_bad_judging_keys_are_refused_in_one_line(tmp_path: Path, key: str, value: int, message: str) -> None:
    OmegaConf.save(OmegaConf.create({**CHECK, key: value}), tmp_path / "check.yaml")
    with pytest.raises(ValueError, match=re.escape(f"{tmp_path / 'check.yaml'}: {message}")):
        load_check_config(tmp_path / "check.yaml")


def test_a_check_config_without_a_threshold_for_one_of_its_agents_is_refused(tmp_path: Path) -> None:
    bad = {**CHECK, "agents": ["drqv2", "sac"], "thresholds": {"drqv2": 150}}
    OmegaConf.save(OmegaConf.create(bad), tmp_path / "check.yaml")
    with pytest.raises(ValueError, match=r"thresholds has no value for sac$"):
        load_check_config(tmp_path / "check.yaml")


def _log_run(
    client,
    experiment_id: str,
    name: str,
    curve: list[tuple[int, float]],
    status: str,
    precision: str = "32-true",
    threads: str | None = None,
) -> None:
    run = client.create_run(experiment_id, run_name=name)
    client.log_param(run.info.run_id, "trainer.precision", precision)  # as shiftnorm-train logs it
    if threads is not None:
        client.set_tag(run.info.run_id, "env.torch_threads", threads)  # as log_environment tags it
    for frame, value in curve:
        client.log_metric(run.info.run_id, "eval/episode_reward", value, step=frame)
    client.set_terminated(run.info.run_id, status)


def test_a_run_logged_as_precision_32_is_judged_as_32_true(tmp_path: Path) -> None:
    """trainer.precision=32 and 32-true are one precision (the config takes both): one record."""
    import mlflow

    from shiftnorm.learn_check_store import read_newest_run

    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    experiment = client.create_experiment("learn-check")
    _log_run(client, experiment, "drqv2-cartpole_swingup-s1", [(0, 25.0)], "FINISHED", precision="32")
    assert read_newest_run([tmp_path], "drqv2-cartpole_swingup-s1")[3] == "32-true"


def _one_seed_check(tmp_path: Path) -> tuple[Path, object, str]:
    """tmp_path/check.yaml: the shipped rules for DrQ-v2 and its blind control on seed 1; and an
    empty store in its work folder, tmp_path/work (returned with its MLflow client and experiment)."""
    import mlflow

    config = {**CHECK, "agents": ["drqv2"], "seeds": [1], "agent_overrides": {}}
    config |= {"controls": {"blind": {**CHECK["controls"]["blind"], "agent": "drqv2"}}, "control_seeds": [1]}
    OmegaConf.save(OmegaConf.create(config), tmp_path / "check.yaml")
    work = tmp_path / "work"
    work.mkdir()
    client = mlflow.MlflowClient(f"sqlite:///{work}/mlflow.db")
    return work, client, client.create_experiment("learn-check")


def test_no_train_judges_the_newest_runs_in_the_store_and_passes_them(tmp_path: Path, capsys) -> None:
    """The command's pass path: runs in <work>/mlflow.db (logged here through MLflow's client: a
    learner that reached 200, the random policy at ~21) judged by --no-train against the shipped
    config's rules, the constant actions computed for real; exit 0, passed, one CSV per run."""
    work, client, experiment = _one_seed_check(tmp_path)
    _log_run(client, experiment, "random-cartpole_swingup-s1", [(0, 20.0), (10000, 22.0)], "FINISHED")
    # an older, failed run of the same cell is shadowed by the newest
    _log_run(client, experiment, "drqv2-cartpole_swingup-s1", [(0, 25.0)], "FAILED")
    curve = [(0, 25.0), (10000, 190.0), (20000, 200.0)]  # scores 195: the mean of its last 2
    _log_run(client, experiment, "drqv2-cartpole_swingup-s1", curve, "FINISHED", precision="bf16-mixed")
    # the blind control, below drqv2's threshold: a broken build the check tells apart
    _log_run(client, experiment, "control-blind-cartpole_swingup-s1", [(0, 25.0), (20000, 70.0)], "FINISHED")
    main(["--config", str(tmp_path / "check.yaml"), "--work", str(work), "--no-train", "num_eval_episodes=1"])
    out = capsys.readouterr().out
    assert "learning check passed (3 runs" in out
    report = json.loads((work / "learn-check.json").read_text())
    assert report["passed"] and report["failures"] == []
    # the rule's rate is the record of the precision the judged learner ran in (the FAILED run's
    # 32-true is shadowed, and the control's precision is not the learner's)
    assert [line.split(":")[0] for line in report["seed_rule"]] == ["drqv2 in bf16-mixed"]
    assert 70.0 < report["saturated_push_return"]["1"] < 80.0  # cartpole_swingup's +-1 push, as measured
    assert [(r["agent"], r["status"], r["curve"][-1][1], r["score"]) for r in report["runs"]] == [
        ("random", "FINISHED", 22.0, 21.0),
        ("drqv2", "FINISHED", 200.0, 195.0),
        ("blind", "FINISHED", 70.0, 47.5),
    ]
    assert report["runs"][2]["control_of"] == "drqv2"
    with (work / "curves" / "drqv2-s1.csv").open() as f:
        assert [(int(r["frame"]), float(r["eval_return"])) for r in csv.DictReader(f)] == curve


def test_a_controls_only_invocation_is_not_called_a_pass_of_the_check(tmp_path: Path, capsys) -> None:
    """Judging one control at a time (``--controls blind``) with no failure is not the check's
    verdict: no learner was judged, so the output must not say "learning check passed", the report's
    ``passed`` stays false (``complete`` false), and no learner's seed rule is stated."""
    work, client, experiment = _one_seed_check(tmp_path)
    _log_run(client, experiment, "random-cartpole_swingup-s1", [(0, 20.0), (10000, 22.0)], "FINISHED")
    _log_run(client, experiment, "control-blind-cartpole_swingup-s1", [(0, 25.0), (20000, 70.0)], "FINISHED")
    argv = ["--config", str(tmp_path / "check.yaml"), "--work", str(work), "--no-train"]
    main([*argv, "num_eval_episodes=1", "--controls", "blind"])  # no failure: returns, exit 0
    out = capsys.readouterr().out
    assert "learning check passed" not in out
    assert out.splitlines()[-1].startswith("no failure in the 2 runs judged (curves in ")
    report = json.loads((work / "learn-check.json").read_text())
    assert (report["passed"], report["complete"], report["failures"]) == (False, False, [])
    assert report["seed_rule"] == []
    # the same store judged whole (the learner's run added) is the check's verdict
    curve = [(0, 25.0), (10000, 190.0), (20000, 200.0)]
    _log_run(client, experiment, "drqv2-cartpole_swingup-s1", curve, "FINISHED")
    main([*argv, "num_eval_episodes=1"])
    assert "learning check passed (3 runs" in capsys.readouterr().out
    report = json.loads((work / "learn-check.json").read_text())
    assert (report["passed"], report["complete"]) == (True, True)
    assert [line.split(":")[0] for line in report["seed_rule"]] == ["drqv2 in 32-true"]


def test_no_train_also_from_judges_the_newest_run_of_each_name_across_several_stores(
    tmp_path: Path, capsys
) -> None:
    """Seeds trained in separate work folders are judged together: each run is the newest of its name
    across --work and --also-from, whichever store holds it. Here the newer learner run is in the
    second store and the newer control run in the first, so neither "first store wins" nor "last
    store wins" would pass: the older control (190) would reach the threshold and fail the check,
    the older learner (FAILED) would fail it too. The threads each run logged are reported."""
    import time

    import mlflow

    config = {**CHECK, "agents": ["drqv2"], "seeds": [1], "agent_overrides": {}}
    config |= {"controls": {"blind": {**CHECK["controls"]["blind"], "agent": "drqv2"}}, "control_seeds": [1]}
    OmegaConf.save(OmegaConf.create(config), tmp_path / "check.yaml")
    first, second = tmp_path / "a", tmp_path / "b"
    clients = {}
    for folder in (first, second):
        folder.mkdir()
        clients[folder] = mlflow.MlflowClient(f"sqlite:///{folder}/mlflow.db")
        clients[folder].create_experiment("learn-check")
    ids = {folder: clients[folder].get_experiment_by_name("learn-check").experiment_id for folder in clients}

    def log(folder: Path, *args, **kwargs) -> None:
        _log_run(clients[folder], ids[folder], *args, **kwargs)
        time.sleep(0.01)  # distinct start times (milliseconds)

    log(first, "random-cartpole_swingup-s1", [(0, 20.0), (10000, 22.0)], "FINISHED")
    log(first, "drqv2-cartpole_swingup-s1", [(0, 25.0)], "FAILED")
    log(second, "control-blind-cartpole_swingup-s1", [(0, 25.0), (20000, 190.0)], "FINISHED")
    curve = [(0, 25.0), (10000, 190.0), (20000, 200.0)]  # scores 195
    log(second, "drqv2-cartpole_swingup-s1", curve, "FINISHED", threads="1")
    log(first, "control-blind-cartpole_swingup-s1", [(0, 25.0), (20000, 70.0)], "FINISHED", threads="2")
    argv = ["--config", str(tmp_path / "check.yaml"), "--work", str(first), "--no-train"]
    main([*argv, "--also-from", str(second), "num_eval_episodes=1"])
    out = capsys.readouterr().out
    assert "learning check passed (3 runs" in out
    report = json.loads((first / "learn-check.json").read_text())
    assert [(r["agent"], r["status"], r["score"], r["threads"]) for r in report["runs"]] == [
        ("random", "FINISHED", 21.0, ""),
        ("drqv2", "FINISHED", 195.0, "1"),
        ("blind", "FINISHED", 47.5, "2"),
    ]
    drqv2_line = next(line for line in out.splitlines() if line.startswith("drqv2 "))
    assert "32-true, 1" in drqv2_line
    # each run's wall time is MLflow's (end minus start), not the 0 of a run not trained now
    for r in report["runs"]:
        info = mlflow.MlflowClient(f"sqlite:///{first if r['agent'] != 'drqv2' else second}/mlflow.db")
        run = info.get_run(r["run_id"]).info
        assert r["wall_s"] == pytest.approx((run.end_time - run.start_time) / 1000) and r["wall_s"] >= 0


def test_also_from_is_refused_without_no_train_or_without_a_store(tmp_path: Path, capsys) -> None:
    """--also-from only reads (runs train into --work alone), and only a folder with a check's store;
    a bad use exits 2 in one line and writes nothing."""
    work = tmp_path / "work"
    with pytest.raises(SystemExit) as exc:
        main(["--agents", "drqv2", "--work", str(work), "--also-from", str(tmp_path)])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "shiftnorm-learn-check: --also-from: only with --no-train (runs train into --work alone)"
    ]
    with pytest.raises(SystemExit) as exc:
        main(["--agents", "drqv2", "--work", str(work), "--no-train", "--also-from", str(tmp_path)])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"shiftnorm-learn-check: --also-from {tmp_path}: no MLflow store {tmp_path / 'mlflow.db'} "
        "(allowed: a check's --work)"
    ]
    assert not work.exists()


@pytest.mark.system
def test_the_command_runs_each_agent_and_the_random_policy_and_fails_below_threshold(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A tiny real check: the random policy and DrQ-v2, one seed, a threshold no tiny run reaches.
    A tracking URI in the environment (a user's server, say) must not take the runs from the check's store."""
    elsewhere = tmp_path / "elsewhere.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{elsewhere}")
    config = {
        **CHECK,
        "agents": ["drqv2"],
        "seeds": [1],
        "thresholds": {"drqv2": 1.0e6},
        "agent_overrides": {},
        "controls": {},  # tests/test_learning_check_controls.py runs a control's copy of the code
        "learner_overrides": [
            "agent.model.num_expl_steps=100",
            "agent.model.hidden_dim=32",
            "agent.model.feature_dim=16",
        ],
    }
    OmegaConf.save(OmegaConf.create(config), tmp_path / "check.yaml")
    tiny = [
        *CHEAP_PIXELS,
        # fp32 eager, not the preset's perf.cpu_mode=auto, which compiles on a CPU with native bf16
        # (this test's subject is the command, not the mode; tests/test_cpu_mode.py checks auto's)
        "perf.cpu_mode=manual",
        "trainer.precision=32-true",
        "task.num_train_frames=1000",
        "agent.loop.num_seed_frames=400",
        "agent.replay.batch_size=8",
        # evaluations at frames 0 and 1000 only: two are what score_last_evals=2 averages, and
        # evaluation is most of a tiny run (1000 frames an episode)
        "eval_every_frames=1000",
        "num_eval_episodes=1",
        "log_every_frames=100",
    ]
    work = tmp_path / "work"
    seed_mlflow_store(work)
    with pytest.raises(SystemExit) as exc:
        main(["--config", str(tmp_path / "check.yaml"), "--work", str(work), *tiny])
    assert exc.value.code == 1
    report = json.loads((work / "learn-check.json").read_text())
    assert not report["passed"]
    assert [(r["agent"], r["status"]) for r in report["runs"]] == [
        ("random", "FINISHED"),
        ("drqv2", "FINISHED"),
    ]
    assert report["failures"][0].startswith("drqv2 seed 1: mean of the last 2 eval returns")
    assert not elsewhere.exists()
    for name in ("random-s1", "drqv2-s1"):
        with (work / "curves" / f"{name}.csv").open() as f:
            rows = list(csv.DictReader(f))
        assert [int(r["frame"]) for r in rows] == [0, 1000]
        # cartpole_swingup's reward is in [0, 1] per frame, 1000 frames an episode
        assert all(0.0 <= float(r["eval_return"]) <= 1000.0 for r in rows)


def test_the_command_rejects_an_agent_without_threshold(tmp_path: Path, capsys) -> None:
    """The console script's entry point, in-process (a process of its own costs ~8 s of imports)."""
    with pytest.raises(SystemExit) as exc:
        main(["--agents", "sac", "--work", str(tmp_path / "work")])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "shiftnorm-learn-check: --agents sac: no threshold (allowed: drqv2, shiftnorm, random)"
    ]
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.learning
def test_both_agents_learn_cartpole_swingup(tmp_path: Path) -> None:
    """The learning check itself (`make learn-check` runs the same command): ~7 h on 2 CPU cores
    (5 seeds, each: the random policy 5-8 min, DrQ-v2 26-45 min, ShiftNorm 19-26 min; 4 controls
    on one seed, 26-34 min each; docs/learning-check.md)."""
    proc = subprocess.run(
        [sys.executable, "-m", "shiftnorm.learn_check", "--work", str(tmp_path)],
        check=False,
        timeout=10 * 3600,
    )
    assert proc.returncode == 0, (tmp_path / "learn-check.json").read_text()
