"""The speed-ups of ShiftNorm's update change nothing they should not (issue: "results must not change").

Eq. 9's channel statistics moved from torch's mean + var to ``channel_mean_var`` (two plain sums and a
closed-form backward). The arithmetic order changed, so the figures are compared with stated tolerances:
the statistics and their gradients against float64, and one whole update (its losses, and every
gradient that reaches a parameter) against the same update with the previous statistics.
"""

from __future__ import annotations

import copy

import hydra
import pytest
import torch
from torch.optim.optimizer import register_optimizer_step_pre_hook

import shiftnorm.nets.encoder as encoder_module
from shiftnorm.nets.encoder import channel_mean_var

from .agent_harness import fit_on, random_batch
from .conftest import compose_config

DIMS = (0, 2, 3)


def _reference(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The statistics as the update computed them before: torch's mean and (one-pass) unbiased var."""
    h32 = h.float()
    return h32.mean(dim=DIMS), h32.var(dim=DIMS, unbiased=True)


@pytest.mark.parametrize(
    ("dtype", "channels_last"), [(torch.float32, False), (torch.float32, True), (torch.bfloat16, True)]
)
def test_channel_mean_var_and_its_gradient_match_float64(dtype: torch.dtype, channels_last: bool) -> None:
    g = torch.Generator().manual_seed(0)
    # post-ReLU activations as Eq. 9 sees them: half zeros, a channel-dependent mean and spread
    scale = torch.linspace(0.1, 2.0, 8).view(1, 8, 1, 1)
    h = torch.relu(torch.randn(64, 8, 13, 13, generator=g) * scale + 0.2).to(dtype)
    if channels_last:
        h = h.contiguous(memory_format=torch.channels_last)
    h.requires_grad_(True)
    mean, var = channel_mean_var(h)
    assert mean.dtype == var.dtype == torch.float32  # fp32 statistics for bf16 activations too

    h64 = h.detach().double().requires_grad_(True)
    n = h64.numel() // 8
    ref_mean = h64.sum(dim=DIMS) / n
    ref_var = ((h64 - ref_mean.view(1, -1, 1, 1)) ** 2).sum(dim=DIMS) / (n - 1)
    torch.testing.assert_close(mean.double(), ref_mean, rtol=2e-6, atol=1e-7)
    torch.testing.assert_close(var.double(), ref_var, rtol=2e-6, atol=1e-7)

    w_mean, w_var = torch.randn(8, generator=g), torch.randn(8, generator=g)
    (mean * w_mean).sum().add((var * w_var).sum()).backward()
    ((ref_mean * w_mean.double()).sum() + (ref_var * w_var.double()).sum()).backward()
    assert h.grad.dtype == dtype
    assert h.grad.is_contiguous(memory_format=torch.channels_last) == channels_last
    # fp32: rounding of the closed form; bf16: the gradient is rounded to bf16 (8 bits of mantissa)
    rtol, atol = (1e-5, 1e-9) if dtype == torch.float32 else (8e-3, 1e-7)
    torch.testing.assert_close(h.grad.double(), h64.grad, rtol=rtol, atol=atol)


def _one_update(agent, batch, stats_fn, mp: pytest.MonkeyPatch) -> tuple[dict, dict]:
    """Fit ``agent`` on one batch; returns its logged losses and the gradient of every parameter as each
    optimizer saw it when it stepped."""
    mp.setattr(encoder_module, "channel_mean_var", stats_fn)
    names = {id(p): name for name, p in agent.named_parameters()}
    grads: dict[str, torch.Tensor] = {}

    def record(optimizer, *_):
        for group in optimizer.param_groups:
            for p in group["params"]:
                if p.grad is not None:
                    grads[names[id(p)]] = p.grad.detach().clone()

    logged: dict[str, float] = {}
    mp.setattr(
        agent, "record", lambda metrics, frames: logged.update({k: float(v) for k, v in metrics.items()})
    )
    handle = register_optimizer_step_pre_hook(record)
    try:
        torch.manual_seed(123)  # the same shifts and action noise in both updates
        fit_on(agent, [batch])
    finally:
        handle.remove()
    return logged, grads


@pytest.mark.parametrize("agent_name", ["shiftnorm", "shiftnorm_xstats"])
def test_an_update_with_the_new_statistics_equals_the_previous_one(
    agent_name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = compose_config([f"agent={agent_name}", "agent.model.hidden_dim=32", "agent.model.feature_dim=16"])
    torch.manual_seed(0)
    agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=(9, 24, 24), action_shape=(2,))
    batch = random_batch((9, 24, 24), 2, batch_size=16, seed=3)
    with monkeypatch.context() as mp:
        before_losses, before_grads = _one_update(copy.deepcopy(agent), batch, _reference, mp)
    with monkeypatch.context() as mp:
        after_losses, after_grads = _one_update(copy.deepcopy(agent), batch, channel_mean_var, mp)

    assert before_losses["train/loss_batchstats_eq9"] > 0  # Eq. 9 is on and not trivially zero
    assert before_losses.keys() == after_losses.keys()
    for key, value in before_losses.items():
        assert after_losses[key] == pytest.approx(value, rel=1e-5, abs=1e-7), key
    # every parameter with a gradient, mu and rho (which Eq. 9 reaches) among them
    assert before_grads.keys() == after_grads.keys() and {"aug.mu", "aug.rho"} <= before_grads.keys()
    for name, grad in before_grads.items():
        scale = grad.abs().max().item()
        torch.testing.assert_close(after_grads[name], grad, rtol=1e-4, atol=1e-5 * scale, msg=name)
