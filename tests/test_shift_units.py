"""agent.model.shift_units: the unit mu and sigma are optimized in, and what stays in pixels.

One unit of grid_sample's normalized coordinates is (size + 2 pad) / 2 pixels: 46 at 84 + 2*4.
Expected values are written out here (46, 46^2), not read from the code.
"""

from __future__ import annotations

import math

import pytest
import torch

from shiftnorm.aug.learnable_shift import LearnableShift
from shiftnorm.train import _flat, resume_mismatches

from .conftest import TINY, compose_config

SIGMA0 = 2.581988897  # conf/agent/shiftnorm.yaml's sigma_init, pixels


def shifts(module: LearnableShift, n: int = 64) -> torch.Tensor:
    torch.manual_seed(0)
    return module.sample_shifts(n)


def test_both_units_start_at_the_same_shift_distribution_in_pixels():
    px = LearnableShift(4, 0.5, SIGMA0, units="pixels", image_size=84)
    norm = LearnableShift(4, 0.5, SIGMA0, units="normalized", image_size=84)
    assert norm.px_per_unit == 46.0 and px.px_per_unit == 1.0
    assert torch.allclose(norm.mu_px, torch.tensor([0.5, 0.5]), atol=1e-6)
    assert torch.allclose(norm.sigma, torch.tensor([SIGMA0] * 2), atol=1e-5)
    assert torch.allclose(norm.mu, torch.tensor([0.5 / 46] * 2))  # the parameter itself is in units
    assert torch.allclose(shifts(px), shifts(norm), atol=1e-5)  # the same pixel shifts
    assert LearnableShift(4, units="normalized", image_size=48).px_per_unit == 28.0  # (48 + 8) / 2


def _step(units: str, optimizer: str, lr: float = 1e-3) -> tuple[torch.Tensor, torch.Tensor]:
    """mu_px and sigma (pixels) moved by one step on loss = sum(w * delta) over sampled shifts."""
    module = LearnableShift(4, 0.0, SIGMA0, units=units, image_size=84)
    opt = (torch.optim.SGD if optimizer == "sgd" else torch.optim.Adam)(module.parameters(), lr=lr)
    before_mu, before_sigma = module.mu_px.detach().clone(), module.sigma.detach().clone()
    torch.manual_seed(1)
    w = torch.randn(32, 2)
    (w * shifts(module, 32)).sum().backward()
    opt.step()
    return module.mu_px.detach() - before_mu, module.sigma.detach() - before_sigma


def test_an_sgd_step_moves_the_shift_46_squared_times_further_in_normalized_units():
    mu_px, sigma_px = _step("pixels", "sgd")
    mu_n, sigma_n = _step("normalized", "sgd")
    assert torch.allclose(mu_n, 46**2 * mu_px, rtol=1e-4)
    # sigma = softplus(rho), so d sigma / d rho = sigmoid(rho) = 1 - exp(-sigma): an SGD step moves
    # sigma by lr * g * (1 - exp(-sigma))^2 in pixel units, and in normalized units by
    # lr * g * 46^2 * (1 - exp(-sigma/46))^2 pixels. At sigma_0 = 2.58 px the second factor is ~0.0035:
    # sigma moves only ~7x further, not 46^2x (softplus is near exp at 0.056 units)
    expected = 46**2 * ((1 - math.exp(-SIGMA0 / 46)) / (1 - math.exp(-SIGMA0))) ** 2
    assert 7.0 < expected < 7.8
    assert torch.allclose(sigma_n / sigma_px, torch.full((2,), expected), rtol=1e-2)


def test_an_adam_step_moves_the_shift_46_times_further_in_normalized_units():
    mu_px, _ = _step("pixels", "adam", lr=1e-3)
    mu_n, _ = _step("normalized", "adam", lr=1e-3)
    # Adam's first step is lr * sign(grad) per element: 1e-3 px, or 1e-3 units = 0.046 px
    assert torch.allclose(mu_px.abs(), torch.full((2,), 1e-3), rtol=1e-3)
    assert torch.allclose(mu_n.abs(), torch.full((2,), 0.046), rtol=1e-3)


def test_the_agent_logs_pixels_whatever_the_unit():
    import hydra

    for units in ("pixels", "normalized"):
        cfg = compose_config(["agent=shiftnorm", *TINY, f"agent.model.shift_units={units}"])
        agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=(9, 84, 84), action_shape=(1,))
        assert agent.aug.units == units
        assert torch.allclose(agent.aug.sigma, torch.tensor([SIGMA0] * 2), atol=1e-5)
        assert torch.allclose(agent.aug.mu_px, torch.zeros(2))


def test_resuming_across_a_change_of_unit_is_refused_in_one_line():
    saved = _flat(compose_config(["agent=shiftnorm", *TINY]))
    other = compose_config(["agent=shiftnorm", *TINY, "agent.model.shift_units=normalized"])
    assert resume_mismatches(other, saved) == [
        "agent.model.shift_units: checkpoint 'pixels', now 'normalized'"
    ]
    # a checkpoint written before the key existed trained in pixels
    older = {k: v for k, v in saved.items() if k != "agent.model.shift_units"}
    assert resume_mismatches(compose_config(["agent=shiftnorm", *TINY]), older) == []
    assert len(resume_mismatches(other, older)) == 1


@pytest.mark.parametrize("bad", ["cm", "Pixels"])
def test_an_unknown_unit_is_refused(bad, in_tmp, capsys):
    from shiftnorm.train import run

    with pytest.raises(SystemExit) as exit_info:
        run(compose_config(["agent=shiftnorm", *TINY, f"agent.model.shift_units={bad}"]), in_tmp)
    assert exit_info.value.code == 2
    assert f"agent.model.shift_units='{bad}': allowed 'pixels' or 'normalized'" in capsys.readouterr().err
