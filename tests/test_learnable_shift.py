import math

import pytest
import torch
import torch.nn.functional as F

from shiftnorm.aug.learnable_shift import DRQV2_SHIFT_STD_PAD4, LearnableShift


def _images(n=4, c=9, size=16):
    g = torch.Generator().manual_seed(0)
    return torch.randint(0, 256, (n, c, size, size), generator=g).float()


def test_default_sigma_is_the_spread_of_drqv2_uniform_shift():
    assert pytest.approx(torch.arange(-4, 5).float().std(unbiased=False).item()) == DRQV2_SHIFT_STD_PAD4
    shift = LearnableShift()
    torch.testing.assert_close(shift.sigma, torch.full((2,), DRQV2_SHIFT_STD_PAD4))
    torch.testing.assert_close(shift.mu, torch.zeros(2))


def test_mu_zero_sigma_zero_is_identity():
    x = _images()
    shift = LearnableShift(pad=4, sigma_init=1.0)
    torch.testing.assert_close(shift.mean_shift(x), x, atol=1e-3, rtol=0)  # sigma = 0 path
    with torch.no_grad():
        shift.rho.fill_(-60.0)  # sigma = softplus(-60) ~ 1e-26
    torch.testing.assert_close(shift(x), x, atol=1e-3, rtol=0)


def test_integer_mu_with_sigma_zero_is_the_replicate_padded_crop():
    x = _images()
    pad, size = 4, x.shape[-1]
    shift = LearnableShift(pad=pad, mu_init=0.0)
    with torch.no_grad():
        shift.mu.copy_(torch.tensor([2.0, -3.0]))
    padded = F.pad(x, (pad,) * 4, mode="replicate")
    crop = padded[:, :, pad - 3 : pad - 3 + size, pad + 2 : pad + 2 + size]
    torch.testing.assert_close(shift.mean_shift(x), crop, atol=1e-3, rtol=0)


def test_one_shift_per_image_clamped_to_the_padded_area():
    torch.manual_seed(0)
    shift = LearnableShift(pad=4, sigma_init=3.0)
    deltas = shift.sample_shifts(20_000)
    assert deltas.shape == (20_000, 2)
    assert deltas.abs().max() <= 4.0
    assert (deltas.abs() == 4.0).any()  # some were clamped
    inner = deltas[(deltas.abs() < 1.0).all(dim=1)]
    assert len(inner) > 1000 and deltas.std(dim=0).min() > 2.0  # spread per image, not one per batch


def test_shift_gradients_reach_mu_and_sigma_and_match_finite_differences():
    torch.manual_seed(0)
    x = _images(n=3, size=12).double()
    weights = torch.randn_like(x)
    shift = LearnableShift(pad=4, mu_init=0.3, sigma_init=1.2).double()

    def loss(mu, rho):
        torch.manual_seed(7)  # the same eps in every evaluation
        with torch.no_grad():
            shift.mu.copy_(mu)
            shift.rho.copy_(rho)
        return (shift(x) * weights).sum()

    mu0, rho0 = shift.mu.detach().clone(), shift.rho.detach().clone()
    value = loss(mu0, rho0)
    value.backward()
    g_mu, g_rho = shift.mu.grad.clone(), shift.rho.grad.clone()
    assert g_mu.abs().min() > 0 and g_rho.abs().min() > 0
    eps = 1e-5
    for i in range(2):
        e = torch.zeros(2, dtype=torch.double)
        e[i] = eps
        fd_mu = (loss(mu0 + e, rho0) - loss(mu0 - e, rho0)) / (2 * eps)
        fd_rho = (loss(mu0, rho0 + e) - loss(mu0, rho0 - e)) / (2 * eps)
        assert g_mu[i].item() == pytest.approx(fd_mu.item(), rel=1e-4)
        assert g_rho[i].item() == pytest.approx(fd_rho.item(), rel=1e-4)
    assert math.isfinite(value.item())


def test_mean_shift_clamps_mu_to_the_padded_area_on_both_sides():
    x = _images()
    pad, size = 4, x.shape[-1]
    shift = LearnableShift(pad=pad)
    with torch.no_grad():
        shift.mu.copy_(torch.tensor([6.5, -7.0]))  # beyond +pad in x, beyond -pad in y
    padded = F.pad(x, (pad,) * 4, mode="replicate")
    crop = padded[:, :, 0:size, 2 * pad : 2 * pad + size]  # dx = +4, dy = -4
    torch.testing.assert_close(shift.mean_shift(x), crop, atol=1e-3, rtol=0)


@pytest.mark.parametrize("sigma_init", [0.0, -1.0])
def test_sigma_init_must_be_positive(sigma_init):
    with pytest.raises(ValueError, match=f"sigma_init must be > 0 pixels, got {sigma_init}"):
        LearnableShift(sigma_init=sigma_init)


def test_views_equal_the_shift_of_repeated_images_bit_for_bit():
    """views(x, K) pads each image once: the same shifts, values and gradients as forward(x.repeat(K))."""
    aug = LearnableShift(pad=4, mu_init=0.3, sigma_init=1.7)
    x = torch.rand(5, 9, 20, 20, generator=torch.Generator().manual_seed(0)) * 255
    results = []
    for shift in (lambda: aug(x.repeat(3, 1, 1, 1)), lambda: aug.views(x, 3)):
        aug.zero_grad()
        torch.manual_seed(7)
        out = shift()
        (out * torch.linspace(-1, 1, out.numel()).view_as(out)).sum().backward()
        results.append((out.detach(), aug.mu.grad.clone(), aug.rho.grad.clone()))
    (out_a, mu_a, rho_a), (out_b, mu_b, rho_b) = results
    assert out_b.shape == (15, 9, 20, 20)
    assert torch.equal(out_a, out_b) and torch.equal(mu_a, mu_b) and torch.equal(rho_a, rho_b)


def test_views_refuse_non_square_images_by_their_size():
    with pytest.raises(ValueError, match="square images expected, got 8x6"):
        LearnableShift(pad=2).views(torch.zeros(2, 3, 8, 6), k=2)
