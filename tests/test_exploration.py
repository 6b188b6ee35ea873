"""DrQ-v2's exploration pieces on their own: the stddev schedule and the clipped, clamped noise."""

import pytest
import torch

from shiftnorm.nets.exploration import LinearSchedule, noisy_action


def test_linear_schedule_counts_env_steps():
    s = LinearSchedule(1.0, 0.1, 100_000)
    assert s(0) == 1.0 and s(100_000) == pytest.approx(0.1) and s(10**7) == pytest.approx(0.1)
    assert s(50_000) == pytest.approx(0.55)


def test_linear_schedule_interpolates_from_init_and_holds_final_after_the_duration():
    s = LinearSchedule(0.8, 0.2, 100)  # init != 1, so a product and a quotient by init differ
    assert s(0) == pytest.approx(0.8) and s(25) == pytest.approx(0.65) and s(100) == pytest.approx(0.2)
    assert s(250) == pytest.approx(0.2)  # not extrapolated past final (2.5x the duration would give -0.7)


def test_noisy_action_clips_noise_and_passes_gradient():
    torch.manual_seed(0)
    mean = torch.zeros(10_000, 1, requires_grad=True)
    a = noisy_action(mean, stddev=1.0, clip=0.3)
    assert a.abs().max() <= 0.3 + 1e-6
    a.sum().backward()
    torch.testing.assert_close(mean.grad, torch.ones_like(mean))


@pytest.mark.parametrize("mean", [0.99, -0.99])
def test_noisy_action_is_clamped_just_inside_both_bounds(mean):
    """Wide noise around a mean near a bound: half the actions fall outside (-1, 1) before the
    clamp; every one lands in [-1 + 1e-6, 1 - 1e-6], on the bound for those clamped."""
    torch.manual_seed(0)
    wide = noisy_action(torch.full((1000, 1), mean), stddev=5.0)
    eps = 1e-6
    assert wide.max() <= 1.0 - eps and wide.min() >= -1.0 + eps
    assert (wide == torch.tensor(1.0 - eps)).any() and (wide == torch.tensor(-1.0 + eps)).any()
