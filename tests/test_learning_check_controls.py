"""The learning check's negative controls: each patch applies to this code, breaks what it says it
breaks (checked on the patched sampler's values against the real one), runs from its own copy of the
package, and is judged against its agent's threshold; which runs an invocation makes."""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shiftnorm
from shiftnorm.config.compose import CONF_DIR
from shiftnorm.learn_check import load_check_config, planned_runs, reuses_baseline
from shiftnorm.learn_check_controls import build_control_tree, control_env
from shiftnorm.learn_check_judge import RunResult, judge, paired_differences
from shiftnorm.replay.sampler import NStepSampler
from shiftnorm.replay.storage import FrameRingStorage

CHECK = load_check_config(CONF_DIR / "learn_check.yaml")
SAMPLER_CONTROLS = ("blind", "action_shuffle", "reward_shuffle")


def _storage() -> FrameRingStorage:
    """Two 40-step episodes, each frame, action and reward numbered by its step."""
    storage = FrameRingStorage(200, (3, 4, 4), (1,))
    for episode in range(2):
        for t in range(40):
            step = 40 * episode + t
            frame = np.full((3, 4, 4), step % 250, np.uint8)
            storage.add(frame, np.array([step], np.float32), float(step), 1.0, t == 0)
    return storage


def _patched_sampler(tree: Path):
    """The control's shiftnorm/replay/sampler.py, imported from its copy under another module name."""
    spec = importlib.util.spec_from_file_location(
        "control_sampler", tree / "shiftnorm" / "replay" / "sampler.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.NStepSampler


@pytest.mark.parametrize("name", SAMPLER_CONTROLS)
def test_each_sampler_control_applies_and_breaks_what_it_names(name: str, tmp_path: Path) -> None:
    tree = build_control_tree(name, CHECK["controls"][name], tmp_path)
    storage, positions = _storage(), np.array([5, 12, 20, 47, 60, 33])
    real = NStepSampler(nstep=3, discount=0.99, frame_stack=3).gather(storage, positions)
    broken = _patched_sampler(tree)(nstep=3, discount=0.99, frame_stack=3).gather(storage, positions)
    # what each control breaks, and nothing else
    same = {"obs", "action", "reward", "discount", "next_obs"}
    if name == "blind":  # transition i sees transition i-1's observations
        np.testing.assert_array_equal(broken.obs, np.roll(real.obs, 1, axis=0))
        np.testing.assert_array_equal(broken.next_obs, np.roll(real.next_obs, 1, axis=0))
        same -= {"obs", "next_obs"}
    elif name == "action_shuffle":  # transition i gets transition i-1's action (actions are step numbers)
        np.testing.assert_array_equal(real.action[:, 0], positions + 1)
        np.testing.assert_array_equal(broken.action[:, 0], np.roll(positions + 1, 1))
        same -= {"action"}
    else:  # transition i gets transition i-1's n-step reward: r_{p+1} + 0.99 r_{p+2} + 0.99^2 r_{p+3}
        earned = [p + 1 + 0.99 * (p + 2) + 0.99**2 * (p + 3) for p in positions]
        np.testing.assert_allclose(real.reward[:, 0], earned, rtol=1e-6)
        np.testing.assert_allclose(broken.reward[:, 0], np.roll(earned, 1), rtol=1e-6)
        same -= {"reward"}
    for key in same:
        np.testing.assert_array_equal(getattr(broken, key), getattr(real, key), err_msg=key)


def test_every_control_s_patch_applies_and_its_run_imports_the_copy(tmp_path: Path) -> None:
    """Every shipped control (the actor-sign flip too) applies to this code; a process given the
    control's environment imports its copy, and records the control as the code it ran."""
    package = Path(shiftnorm.__file__).resolve().parent
    ours = {p.relative_to(package): p.read_bytes() for p in package.rglob("*.py")}
    for name, spec in CHECK["controls"].items():
        tree = build_control_tree(name, spec, tmp_path)
        copy = {p.relative_to(tree / "shiftnorm"): p.read_bytes() for p in (tree / "shiftnorm").rglob("*.py")}
        assert copy.keys() == ours.keys(), name
        assert len([f for f in ours if ours[f] != copy[f]]) == 1, name  # the one file its patch names
    env = control_env({"PATH": "/usr/bin:/bin"}, "blind", tree, "abc123")
    out = subprocess.run(
        [sys.executable, "-c", "import shiftnorm.learn_check_controls as m, os; print(m.__file__)"],
        env={**env, "PYTHONNOUSERSITE": "1"},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert Path(out).is_relative_to(tree)
    assert env["SHIFTNORM_GIT_COMMIT"] == "abc123 + learning-check control blind"


def test_a_patch_that_does_not_apply_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.patch"
    bad.write_text(
        "--- a/src/shiftnorm/replay/sampler.py\n+++ b/src/shiftnorm/replay/sampler.py\n"
        "@@ -1,1 +1,1 @@\n-no such line\n+anything\n"
    )
    with pytest.raises(ValueError, match=r"^controls\.bad: .*bad\.patch does not apply to this code \("):
        build_control_tree("bad", {"patch": str(bad)}, tmp_path)


def _curve(value: float, status: str = "FINISHED", control_of: str | None = "drqv2", name: str = "blind"):
    return RunResult(name, 1, "id", status, 0, 1.0, [(0, value), (10000, value)], control_of)


def test_a_control_fails_the_check_when_it_reaches_its_agent_s_threshold() -> None:
    check = {**CHECK, "thresholds": {"drqv2": 150, "shiftnorm": 150}, "score_last_evals": 2}
    assert judge(check, [_curve(149.9)], {}) == []  # below: caught
    assert judge(check, [_curve(1e6, status="FAILED")], {}) == []  # a NaN loss ended it: caught
    assert judge(check, [_curve(150.0)], {}) == [
        "control blind seed 1: mean of the last 2 eval returns 150.0 >= drqv2's threshold 150; "
        "the check cannot tell this broken build from a healthy one"
    ]
    (missing,) = judge(check, [RunResult("blind", 1, "", "NOT_STARTED", 0, 0.0, [], "drqv2")], {})
    assert missing.startswith("control blind seed 1: run NOT_STARTED")


def test_paired_differences_are_seed_by_seed() -> None:
    check = {**CHECK, "agents": ["drqv2", "shiftnorm"], "score_last_evals": 1}
    runs = [
        RunResult("drqv2", 1, "a", "FINISHED", 0, 1.0, [(0, 1.0), (9, 180.0)]),
        RunResult("drqv2", 2, "b", "FINISHED", 0, 1.0, [(0, 1.0), (9, 160.0)]),
        RunResult("shiftnorm", 1, "c", "FINISHED", 0, 1.0, [(0, 1.0), (9, 190.5)]),
        RunResult("shiftnorm", 2, "d", "FAILED", 0, 1.0, [(0, 1.0)]),  # no pair on seed 2
        _curve(300.0, control_of="drqv2", name="blind"),  # a control is no learner
    ]
    assert paired_differences(check, runs) == {"shiftnorm - drqv2": {1: 10.5}}


def _plan(**kwargs) -> list[tuple[str, int]]:
    args = argparse.Namespace(**({"agents": None, "controls": None, "seeds": None} | kwargs))
    return planned_runs({**CHECK, "seeds": [1, 2], "control_seeds": [1]}, args)


def test_an_invocation_runs_everything_or_only_what_it_names() -> None:
    everything = _plan()
    assert everything[:2] == [("random", 1), ("random", 2)]
    assert everything[2:6] == [("drqv2", 1), ("drqv2", 2), ("shiftnorm", 1), ("shiftnorm", 2)]
    assert everything[6:] == [(c, 1) for c in CHECK["controls"]]  # the control seeds
    # one agent or one control at a time, with the random policy of its seeds
    assert _plan(agents=["shiftnorm"], seeds=[2]) == [("random", 2), ("shiftnorm", 2)]
    assert _plan(controls=["blind"]) == [("random", 1), ("blind", 1)]
    assert _plan(agents=["random"]) == [("random", 1), ("random", 2)]


def test_the_random_policy_s_finished_run_is_reused_only_by_a_partial_invocation() -> None:
    def reuses(**kwargs) -> bool:
        return reuses_baseline(CHECK, argparse.Namespace(**({"agents": None, "controls": None} | kwargs)))

    assert not reuses()  # the full check runs everything afresh
    assert reuses(controls=["blind"]) and reuses(agents=["shiftnorm"])
    assert not reuses(agents=["random", "drqv2"])  # named: run again


def test_an_unknown_control_or_agent_exits_2_in_one_line(capsys) -> None:
    for kwargs, line in [
        ({"controls": ["deaf"]}, "--controls deaf: no such control (allowed: blind, action_shuffle"),
        ({"agents": ["sac"]}, "--agents sac: no threshold (allowed: drqv2, shiftnorm, random)"),
    ]:
        with pytest.raises(SystemExit) as exc:
            _plan(**kwargs)
        assert exc.value.code == 2
        (err,) = capsys.readouterr().err.strip().splitlines()
        assert err.startswith(f"shiftnorm-learn-check: {line}")


@pytest.mark.parametrize(
    ("controls", "message"),
    [
        ({"deaf": {"agent": "drqv2", "patch": "x.patch"}}, "controls.deaf has no breaks"),
        ({"deaf": {"agent": "sac", "patch": "x.patch", "breaks": "."}}, "controls.deaf.agent='sac' has no"),
        (
            {"deaf": {"agent": "drqv2", "patch": "x.patch", "breaks": "."}},
            "controls.deaf.patch='x.patch': no",
        ),
    ],
)
def test_a_bad_control_is_refused_naming_its_key(tmp_path: Path, controls: dict, message: str) -> None:
    from omegaconf import OmegaConf

    OmegaConf.save(OmegaConf.create({**CHECK, "controls": controls}), tmp_path / "check.yaml")
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(".", r"\.")):
        load_check_config(tmp_path / "check.yaml")
