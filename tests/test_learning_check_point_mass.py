"""The candidate task point_mass_dense (docs/learning-check.md "point_mass_dense"): its recorded runs
judged by the check's own rules at a threshold above every untrained feedback law drawn on it, with
the best constant action to beat and the order test on."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from shiftnorm.config.compose import CONF_DIR
from shiftnorm.learn_check import load_check_config
from shiftnorm.learn_check_judge import RunResult, judge, paired_differences
from shiftnorm.learn_check_store import read_curve

CURVES = Path(__file__).resolve().parents[1] / "docs" / "learning-check"
# the shipped rules (score = the mean of the last 2 evaluations, the order test's gain of 30, 1 of n)
# with the candidate's threshold: 700, above the best of the 200 untrained feedback laws drawn on
# seeds 1 and 2 (692.8, seed 1)
CHECK = {
    **load_check_config(CONF_DIR / "learn_check.yaml"),
    "task": "point_mass_dense",
    "thresholds": {"drqv2": 700, "shiftnorm": 700},
    "min_gain_over_shuffled_order": 30,
}
BEST_CONSTANT = {1: 65.2, 2: 41.9, 3: 88.1}  # the best constant action per seed, as the command measured it
# each 120k-frame run's order test as the command printed it: (closed loop, own actions shuffled)
ORDER = {"PM3": (683.2, 272.1), "PM4": (717.9, 210.1)}


def _run(name: str, agent: str, seed: int, control_of: str | None = None) -> RunResult:
    kind = "random" if agent == "random" else "candidate" if control_of is None else "control"
    (path,) = CURVES.glob(f"{kind}-{name}-*seed{seed}.csv")
    run = RunResult(agent, seed, name, "FINISHED", 0, 0.0, read_curve(path), control_of=control_of)
    if name in ORDER:
        run = replace(run, closed_loop_return=ORDER[name][0], shuffled_return=ORDER[name][1])
    return run


def test_at_120k_frames_both_learners_pass_seed_1_far_above_chance() -> None:
    random = _run("PM1", "random", 1)
    drqv2, shiftnorm = _run("PM3", "drqv2", 1), _run("PM4", "shiftnorm", 1)
    assert round(random.mean_return, 1) == 48.7
    assert round(drqv2.score(2), 1) == 822.9 and round(shiftnorm.score(2), 1) == 731.4
    assert judge(CHECK, [random, drqv2, shiftnorm], BEST_CONSTANT) == []
    # paired on the seed, one budget for both: ShiftNorm - DrQ-v2
    assert round(paired_differences(CHECK, [random, drqv2, shiftnorm])["shiftnorm - drqv2"][1], 1) == -91.5


def test_the_60k_frame_runs_are_the_120k_ones_stopped_early_and_fail_the_threshold() -> None:
    """PM1 (DrQ-v2, 60k frames) and PM2 (ShiftNorm, 30k) are PM3 and PM4 to the printed digit up to
    their end: the budget changes nothing before it, and the runs repeat on this machine type."""
    random = _run("PM1", "random", 1)
    pm1, pm3 = _run("PM1", "drqv2", 1), _run("PM3", "drqv2", 1)
    pm2, pm4 = _run("PM2", "shiftnorm", 1), _run("PM4", "shiftnorm", 1)
    assert pm3.curve[: len(pm1.curve)] == pm1.curve and pm4.curve[: len(pm2.curve)] == pm2.curve
    assert judge(CHECK, [random, pm1], BEST_CONSTANT) == [
        "drqv2 seed 1: mean of the last 2 eval returns 299.5 < threshold 700",
        "drqv2: 0 of 1 seeds reached its threshold; at least 1 must",
    ]


def test_a_pass_without_the_order_gain_would_fail() -> None:
    """PM3's score with its own actions in a random order scoring as its closed loop: not shown to act
    on its pixels, so the threshold alone does not pass it."""
    random, drqv2 = _run("PM1", "random", 1), _run("PM3", "drqv2", 1)
    no_gain = replace(drqv2, shuffled_return=drqv2.closed_loop_return)
    assert judge(CHECK, [random, no_gain], BEST_CONSTANT) == [
        "drqv2 seed 1: its own actions in a random order score 683.2, 0.0 below its closed loop's 683.2 "
        "(at least 30 needed): not shown to act on its pixels",
        "drqv2: 0 of 1 seeds reached its threshold; at least 1 must",
    ]


def test_drqv2_seed_2_fails_at_120k_frames_and_one_of_two_seeds_passes_the_agent() -> None:
    """PM5, DrQ-v2's seed 2 at 120k frames: below 15 until 80k frames, 135.6, a fail; judged with
    seed 1 (PM3) the agent passes "1 of n" (the shipped k), which a 5% failure rate cannot rest on."""
    randoms = [_run("PM1", "random", 1), _run("PM5", "random", 2)]
    pm3, pm5 = _run("PM3", "drqv2", 1), _run("PM5", "drqv2", 2)
    assert round(randoms[1].mean_return, 1) == 29.4 and round(pm5.score(2), 1) == 135.6
    assert judge(CHECK, [randoms[1], pm5], BEST_CONSTANT) == [
        "drqv2 seed 2: mean of the last 2 eval returns 135.6 < threshold 700",
        "drqv2: 0 of 1 seeds reached its threshold; at least 1 must",
    ]
    assert judge(CHECK, [*randoms, pm3, pm5], BEST_CONSTANT) == []


def test_the_blind_control_of_drqv2_stays_at_chance_on_seed_1() -> None:
    """PM6: DrQ-v2 whose losses see another transition's pixels, seed 1, 120k frames (the CPU's fast
    mode, bf16, on the AVX-512 BF16 EPYC): never above 14, caught far below 700, where the healthy
    build scored 822.9 (PM3, fp32) on the same seed."""
    random, drqv2 = _run("PM1", "random", 1), _run("PM3", "drqv2", 1)
    blind = _run("PM6", "blind", 1, control_of="drqv2")
    assert max(r for _, r in blind.curve) < 14 and round(blind.score(2), 1) == 5.5
    assert judge(CHECK, [random, drqv2, blind], BEST_CONSTANT) == []
    # the same wiring catches a control that scores as the healthy build
    seeing = replace(blind, curve=drqv2.curve)
    assert judge(CHECK, [random, drqv2, seeing], BEST_CONSTANT) == [
        "control blind seed 1: mean of the last 2 eval returns 822.9 >= drqv2's threshold 700; "
        "the check cannot tell this broken build from a healthy one"
    ]


def test_in_the_fast_mode_drqv2_fails_both_seeds_and_scores_as_its_blind_control() -> None:
    """PM7 and PM8: DrQ-v2 at 120k frames in the CPU's fast mode (bf16, compiled, on the AVX-512
    BF16 EPYC), seeds 1 and 2: 6.2 and 10.8, at chance, where fp32 on the AVX2 EPYC scored 822.9
    on seed 1 (PM3). Seed 1's healthy build and its blind control (PM6) score within 1 of each
    other: at this budget whether DrQ-v2 learns point_mass_dense is a draw of seed and rounding."""
    randoms = [_run("PM1", "random", 1), _run("PM5", "random", 2)]
    pm7, pm8 = _run("PM7", "drqv2", 1), _run("PM8", "drqv2", 2)
    blind = _run("PM6", "blind", 1, control_of="drqv2")
    assert (round(pm7.score(2), 1), round(pm8.score(2), 1)) == (6.2, 10.8)
    assert abs(pm7.score(2) - blind.score(2)) < 1
    # the fp32 and bf16 runs of seed 1 agree to 0.01 for 20k frames, then part (30k: 15.3 against 5.6)
    pm3 = _run("PM3", "drqv2", 1)
    assert all(abs(a[1] - b[1]) < 0.01 for a, b in zip(pm7.curve[:3], pm3.curve[:3], strict=True))
    assert pm3.curve[3][1] - pm7.curve[3][1] > 9
    assert judge(CHECK, [*randoms, pm7, pm8], BEST_CONSTANT)[-1] == (
        "drqv2: 0 of 2 seeds reached its threshold; at least 1 must"
    )


def test_a_shorter_anneal_learns_seed_1_in_the_fast_mode_yet_misses_700_and_not_seeds_2_and_3() -> None:
    """PM9-PM11: DrQ-v2's noise annealed over 2.5k env steps (20k frames) instead of 10k (80k at
    action repeat 8), fast mode. Seed 1 leaves chance where PM7 (10k) never did, its best evaluations
    above every untrained law drawn (692.8), but ends at 556.5 and 684.5: 620.5 fails 700. Seeds 2
    and 3 stay at chance (seed 2 as at 10k steps in both modes, PM5 and PM8)."""
    randoms = [_run("PM1", "random", 1), _run("PM5", "random", 2), _run("PM11", "random", 3)]
    pm9, pm10, pm11 = _run("PM9", "drqv2", 1), _run("PM10", "drqv2", 2), _run("PM11", "drqv2", 3)
    assert max(r for _, r in pm9.curve) > 850 and sum(r > 692.8 for _, r in pm9.curve) == 2
    assert [round(r.score(2), 1) for r in (pm9, pm10, pm11)] == [620.5, 12.9, 4.4]
    assert round(randoms[2].mean_return, 1) == 46.5
    assert judge(CHECK, [*randoms, pm9, pm10, pm11], BEST_CONSTANT) == [
        "drqv2 seed 1: mean of the last 2 eval returns 620.5 < threshold 700",
        "drqv2 seed 2: mean of the last 2 eval returns 12.9 < threshold 700",
        "drqv2 seed 3: mean of the last 2 eval returns 4.4 < threshold 700",
        "drqv2: 0 of 3 seeds reached its threshold; at least 1 must",
    ]
