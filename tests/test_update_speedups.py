"""The speed-ups of ShiftNorm's update change nothing they should not (issue: "results must not change").

- Eq. 9's channel statistics are two plain sums with a closed-form backward (``channel_mean_var``).
- BatchNorm and Eq. 9 share one reduction (``batch_norm_with_stats``): BatchNorm's own kernel in eager
  fp32 NCHW, the plain sums elsewhere.
- ReLU and the pixel normalization's subtraction run in place.
- Eq. 9's gradient stream joins the main one at conv 1's output (fp32), so conv 1's input gradient and
  the shift's backward run once.
The arithmetic order changed, so the figures are compared with stated tolerances: each function
against float64, and one whole update (its losses, every gradient that reaches a parameter, the
BatchNorm buffers) against the same update computed as before, by a forward written here.
"""

from __future__ import annotations

import copy

import hydra
import pytest
import torch
import torch.nn.functional as F
from torch.optim.optimizer import register_optimizer_step_pre_hook

import shiftnorm.agents.shiftnorm as shiftnorm_module
from shiftnorm.agents.execution import apply_execution
from shiftnorm.agents.shiftnorm import ShiftNorm
from shiftnorm.nets.batchnorm_stats import batch_norm_with_stats, channel_mean_var
from shiftnorm.nets.encoder import BatchNormConvEncoder

from .agent_harness import fit_on, random_batch
from .conftest import compose_config

DIMS = (0, 2, 3)
LAYOUTS = [(torch.float32, False), (torch.float32, True), (torch.bfloat16, True)]


def _post_relu(dtype: torch.dtype, channels_last: bool, seed: int = 0) -> torch.Tensor:
    """Post-ReLU activations as Eq. 9 sees them: half zeros, a channel-dependent mean and spread."""
    g = torch.Generator().manual_seed(seed)
    scale = torch.linspace(0.1, 2.0, 8).view(1, 8, 1, 1)
    h = torch.relu(torch.randn(64, 8, 13, 13, generator=g) * scale + 0.2).to(dtype)
    if channels_last:
        h = h.contiguous(memory_format=torch.channels_last)
    return h.requires_grad_(True)


def _stats64(h64: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    n = h64.numel() // h64.shape[1]
    mean = h64.sum(dim=DIMS) / n
    return mean, ((h64 - mean.view(1, -1, 1, 1)) ** 2).sum(dim=DIMS) / (n - 1)


@pytest.mark.parametrize(("dtype", "channels_last"), LAYOUTS)
def test_channel_mean_var_and_its_gradient_match_float64(dtype: torch.dtype, channels_last: bool) -> None:
    h = _post_relu(dtype, channels_last)
    mean, var = channel_mean_var(h)
    assert mean.dtype == var.dtype == torch.float32  # fp32 statistics for bf16 activations too

    h64 = h.detach().double().requires_grad_(True)
    ref_mean, ref_var = _stats64(h64)
    torch.testing.assert_close(mean.double(), ref_mean, rtol=2e-6, atol=1e-7)
    torch.testing.assert_close(var.double(), ref_var, rtol=2e-6, atol=1e-7)

    g = torch.Generator().manual_seed(1)
    w_mean, w_var = torch.randn(8, generator=g), torch.randn(8, generator=g)
    (mean * w_mean).sum().add((var * w_var).sum()).backward()
    ((ref_mean * w_mean.double()).sum() + (ref_var * w_var.double()).sum()).backward()
    assert h.grad.dtype == dtype
    assert h.grad.is_contiguous(memory_format=torch.channels_last) == channels_last
    # fp32: rounding of the closed form; bf16: the gradient is rounded to bf16 (8 bits of mantissa)
    rtol, atol = (1e-5, 1e-9) if dtype == torch.float32 else (8e-3, 1e-7)
    torch.testing.assert_close(h.grad.double(), h64.grad, rtol=rtol, atol=atol)


def _batch_norm64(h64, w64, b64, eps: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Train-mode BatchNorm written out: (h - mean) / sqrt(biased var + eps) * w + b, and the stats."""
    mean, var = _stats64(h64)
    n = h64.numel() // h64.shape[1]
    per_channel = (1, -1, 1, 1)
    biased = var * (n - 1) / n
    out = (h64 - mean.view(per_channel)) / torch.sqrt(biased.view(per_channel) + eps)
    return out * w64.view(per_channel) + b64.view(per_channel), mean, var


@pytest.mark.parametrize(("dtype", "channels_last"), LAYOUTS)
def test_batch_norm_with_stats_matches_float64(dtype: torch.dtype, channels_last: bool) -> None:
    """Output, statistics, every gradient and the running buffers against BatchNorm and Eq. 9's
    statistics written out in float64."""
    h = _post_relu(dtype, channels_last)
    norm = torch.nn.BatchNorm2d(8)
    with torch.no_grad():
        norm.weight.copy_(torch.linspace(0.5, 1.5, 8))
        norm.bias.copy_(torch.linspace(-0.3, 0.4, 8))
        norm.running_mean.fill_(0.2)
        norm.running_var.fill_(0.7)
    out, mean, var = batch_norm_with_stats(h, norm)

    h64, w64, b64 = (t.detach().double().requires_grad_(True) for t in (h, norm.weight, norm.bias))
    ref_out, ref_mean, ref_var = _batch_norm64(h64, w64, b64, norm.eps)

    assert out.dtype == dtype and mean.dtype == var.dtype == torch.float32
    assert out.is_contiguous(memory_format=torch.channels_last) == channels_last
    torch.testing.assert_close(mean.double(), ref_mean, rtol=2e-6, atol=1e-7)
    torch.testing.assert_close(var.double(), ref_var, rtol=2e-6, atol=1e-7)
    out_tol = dict(rtol=1e-5, atol=1e-5) if dtype == torch.float32 else dict(rtol=8e-3, atol=8e-3)
    torch.testing.assert_close(out.double(), ref_out, **out_tol)
    # the running buffers moved by momentum 0.1 towards the batch mean and *unbiased* variance, once
    torch.testing.assert_close(norm.running_mean.double(), 0.9 * 0.2 + 0.1 * ref_mean, rtol=1e-6, atol=1e-7)
    torch.testing.assert_close(norm.running_var.double(), 0.9 * 0.7 + 0.1 * ref_var, rtol=1e-6, atol=1e-7)
    assert norm.num_batches_tracked.item() == 1

    g = torch.Generator().manual_seed(2)
    g_out = torch.randn(h.shape, generator=g)
    w_mean, w_var = torch.randn(8, generator=g), torch.randn(8, generator=g)
    ((out.float() * g_out).sum() + (mean * w_mean).sum() + (var * w_var).sum()).backward()
    (
        (ref_out * g_out.double()).sum()
        + (ref_mean * w_mean.double()).sum()
        + (ref_var * w_var.double()).sum()
    ).backward()
    grad_tol = dict(rtol=1e-4, atol=1e-6) if dtype == torch.float32 else dict(rtol=2e-2, atol=2e-2)
    torch.testing.assert_close(h.grad.double(), h64.grad, **grad_tol)
    torch.testing.assert_close(norm.weight.grad.double(), w64.grad, **grad_tol)
    torch.testing.assert_close(norm.bias.grad.double(), b64.grad, **grad_tol)


def test_batch_norm_with_stats_can_leave_the_running_buffers_alone() -> None:
    norm = torch.nn.BatchNorm2d(8)
    before = {k: v.clone() for k, v in norm.state_dict().items()}
    batch_norm_with_stats(_post_relu(torch.float32, False), norm, track_running=False)
    for key, value in norm.state_dict().items():
        torch.testing.assert_close(value, before[key], rtol=0, atol=0, msg=key)


@pytest.mark.parametrize("used", ["mean", "var", "out"])
@pytest.mark.parametrize(("dtype", "channels_last"), LAYOUTS)
def test_batch_norm_with_stats_gradient_when_only_one_output_is_used(used, dtype, channels_last) -> None:
    """Eq. 9 reaches the statistics of a layer without its output (the next layer's gradient may be
    cut) and the critic its output without the statistics: each alone against float64."""
    h = _post_relu(dtype, channels_last, seed=3)
    norm = torch.nn.BatchNorm2d(8)
    out, mean, var = batch_norm_with_stats(h, norm, track_running=False)
    h64 = h.detach().double().requires_grad_(True)
    n = h64.numel() // 8
    mean64 = h64.mean(DIMS)
    var64 = h64.var(DIMS, unbiased=True)
    out64 = (h64 - mean64.view(1, -1, 1, 1)) / torch.sqrt(var64.view(1, -1, 1, 1) * (n - 1) / n + norm.eps)
    # a weight per statistic, or per output element (a per-channel sum of BatchNorm's output is
    # constant, so its gradient would be rounding noise)
    w = (
        torch.linspace(-1.0, 1.0, 8)
        if used != "out"
        else torch.randn(h.shape, generator=torch.Generator().manual_seed(4))
    )
    got, ref = {"mean": (mean, mean64), "var": (var, var64), "out": (out.float(), out64)}[used]
    (got * w).sum().backward()
    (ref * w.double()).sum().backward()
    tol = dict(rtol=1e-4, atol=1e-6) if dtype == torch.float32 else dict(rtol=2e-2, atol=2e-2)
    torch.testing.assert_close(h.grad.double(), h64.grad, **tol)


def test_native_statistics_are_used_exactly_for_eager_fp32_nchw_on_cpu() -> None:
    """BatchNorm's own CPU kernel accumulates in double only for fp32 NCHW; the rest takes the sums."""
    from shiftnorm.nets.batchnorm_stats import native_stats_are_exact

    h = torch.zeros(2, 3, 4, 4)
    assert native_stats_are_exact(h)
    assert not native_stats_are_exact(h.to(torch.bfloat16))
    assert not native_stats_are_exact(torch.zeros(2, 3, 4, 4, dtype=torch.float64))
    assert not native_stats_are_exact(h.contiguous(memory_format=torch.channels_last))
    assert not native_stats_are_exact(torch.zeros(2, 3, 4, 4, device="meta"))


def test_batch_norm_with_stats_refuses_running_statistics_or_a_cumulative_momentum() -> None:
    msg = "batch_norm_with_stats: a BatchNorm in train mode with a fixed momentum expected"
    h = _post_relu(torch.float32, False)
    with pytest.raises(ValueError, match=msg):
        batch_norm_with_stats(h, torch.nn.BatchNorm2d(8).eval())
    with pytest.raises(ValueError, match=msg):
        batch_norm_with_stats(h, torch.nn.BatchNorm2d(8, momentum=None))


def _previous_forward(self, obs, with_stats=False, track_running=True):
    """BatchNormConvEncoder.forward as it was before the speed-ups: torch's mean and (one-pass) var
    of each BatchNorm input in fp32, then the BatchNorm module itself."""
    h = obs.contiguous(memory_format=torch.channels_last) if self.channels_last else obs
    h = h / 255.0 - 0.5
    stats = []
    for conv, norm in zip(self.convs, self.norms, strict=True):
        h = torch.relu(conv(h))
        if with_stats:
            h32 = h.float()
            stats.append((h32.mean(dim=DIMS), h32.var(dim=DIMS, unbiased=True)))
        if track_running or not norm.training:
            h = norm(h)
        else:
            h = F.batch_norm(h, None, None, norm.weight, norm.bias, True, 0.0, norm.eps)
    h = h.contiguous().flatten(1)
    return (h, stats) if with_stats else h


def _one_update(agent, batch) -> tuple[dict, dict, dict]:
    """Fit ``agent`` on one batch; returns its logged losses, the gradient of every parameter as each
    optimizer saw it when it stepped, and the buffers after the update."""
    names = {id(p): name for name, p in agent.named_parameters()}
    grads: dict[str, torch.Tensor] = {}

    def record(optimizer, *_):
        for group in optimizer.param_groups:
            for p in group["params"]:
                if p.grad is not None:
                    grads[names[id(p)]] = p.grad.detach().clone()

    logged: dict[str, float] = {}
    agent.record = lambda metrics, frames: logged.update({k: float(v) for k, v in metrics.items()})
    handle = register_optimizer_step_pre_hook(record)
    try:
        torch.manual_seed(123)  # the same shifts and action noise in both updates
        fit_on(agent, [batch])
    finally:
        handle.remove()
    return logged, grads, {name: b.clone() for name, b in agent.named_buffers()}


@pytest.mark.parametrize(
    ("agent_name", "channels_last"), [("shiftnorm", False), ("shiftnorm_xstats", False), ("shiftnorm", True)]
)
def test_an_update_equals_the_one_before_the_speedups(
    agent_name: str, channels_last: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """fp32 NCHW takes BatchNorm's own statistics, channels-last the plain sums: both against the
    forward of before (torch's mean and var beside the BatchNorm module)."""
    cfg = compose_config([f"agent={agent_name}", "agent.model.hidden_dim=32", "agent.model.feature_dim=16"])
    torch.manual_seed(0)
    agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=(9, 24, 24), action_shape=(2,))
    apply_execution(agent, channels_last=channels_last)
    batch = random_batch((9, 24, 24), 2, batch_size=16, seed=3)
    with monkeypatch.context() as mp:
        mp.setattr(BatchNormConvEncoder, "forward", _previous_forward)
        mp.setattr(ShiftNorm, "merges_eq9_at_first_conv", lambda self: False)  # two separate passes
        before_losses, before_grads, before_buffers = _one_update(copy.deepcopy(agent), batch)
    merged = []
    merge = shiftnorm_module.backward_merged_at_first_conv
    monkeypatch.setattr(
        shiftnorm_module, "backward_merged_at_first_conv", lambda *a: merged.append(1) or merge(*a)
    )
    after_losses, after_grads, after_buffers = _one_update(copy.deepcopy(agent), batch)
    assert merged == [1]  # the fp32 update took the merged backward

    assert before_losses["train/loss_batchstats_eq9"] > 0  # Eq. 9 is on and not trivially zero
    assert before_losses.keys() == after_losses.keys()
    # channels-last: the forward of before normalized with CPU BatchNorm's one-pass channels-last
    # statistics (~3e-5 off in the variance here, see the buffers below); every train-mode BatchNorm
    # now takes the plain sums (~1e-7 off), so the two agree to ~1e-4, not 1e-5
    loss_rel = 1e-4 if channels_last else 1e-5
    for key, value in before_losses.items():
        assert after_losses[key] == pytest.approx(value, rel=loss_rel, abs=1e-7), key
    # every parameter with a gradient, mu and rho (which Eq. 9 reaches) among them
    assert before_grads.keys() == after_grads.keys() and {"aug.mu", "aug.rho"} <= before_grads.keys()
    for name, grad in before_grads.items():
        # a bias right before a BatchNorm has zero gradient in exact arithmetic (~1e-8 of rounding):
        # it is compared at its layer's weight-gradient scale
        weight = before_grads.get(name.removesuffix("bias") + "weight", grad)
        scale = max(grad.abs().max().item(), weight.abs().max().item())
        # channels-last: ~3e-5 of the scale apart (measured 1.6e-5 to 3.5e-5), the reference's own error
        atol = (1e-4 if channels_last else 1e-5) * scale
        torch.testing.assert_close(after_grads[name], grad, rtol=1e-4, atol=atol, msg=name)
    assert before_buffers.keys() == after_buffers.keys()
    # channels-last: the forward of before normalized with CPU BatchNorm's channels-last statistics,
    # themselves ~3e-5 off in the variance at these sizes (the plain sums are ~1e-7 off)
    buffer_tol = dict(rtol=1e-4, atol=1e-5) if channels_last else dict(rtol=1e-5, atol=1e-6)
    for name, buffer in before_buffers.items():  # running statistics, counts, Eq. 9's reference
        torch.testing.assert_close(after_buffers[name], buffer, **buffer_tol, msg=name)


@pytest.mark.parametrize(("dtype", "channels_last"), [*LAYOUTS, (torch.bfloat16, False)])
def test_eq9_reads_the_statistics_batchnorm_normalized_with_in_every_eager_layout(
    dtype: torch.dtype, channels_last: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each BatchNorm of an encoder in train mode, asked for Eq. 9's statistics, normalizes with the
    very mean and variance it hands out, in eager fp32 NCHW, channels-last and bf16 alike, and both
    are float64's to fp32 rounding. (Until 2026-12-21 eager channels-last and bf16 kept BatchNorm's
    one-pass kernel beside a second reduction, pinned bitwise to keep one learning-check seed: run P.)"""
    import shiftnorm.nets.encoder as encoder_module

    checked = []

    def checking(h, norm, track_running=True):
        out, mean, var = batch_norm_with_stats(h, norm, track_running)
        h64 = h.detach().double()
        ref_mean, ref_var = _stats64(h64)
        n = h64.numel() // h64.shape[1]
        torch.testing.assert_close(mean.double(), ref_mean, rtol=1e-5, atol=1e-7)
        torch.testing.assert_close(var.double(), ref_var, rtol=1e-5, atol=1e-7)
        # the output is BatchNorm's normalization by those statistics (biased variance), in float64
        invstd = torch.rsqrt(var.double() * ((n - 1) / n) + norm.eps).view(1, -1, 1, 1)
        w, b = norm.weight.detach().double().view(1, -1, 1, 1), norm.bias.detach().double().view(1, -1, 1, 1)
        expected = (h64 - mean.double().view(1, -1, 1, 1)) * invstd * w + b
        tol = dict(rtol=1e-5, atol=1e-5) if dtype == torch.float32 else dict(rtol=8e-3, atol=8e-3)
        torch.testing.assert_close(out.double(), expected, **tol)
        checked.append(norm)
        return out, mean, var

    monkeypatch.setattr(encoder_module, "batch_norm_with_stats", checking)
    torch.manual_seed(0)
    encoder = BatchNormConvEncoder((9, 24, 24))
    with torch.no_grad():  # weights and biases away from 1 and 0, so that a mix-up of the two shows
        for norm in encoder.norms:
            norm.weight.uniform_(0.5, 1.5)
            norm.bias.uniform_(-0.5, 0.5)
    apply_execution(encoder, channels_last=channels_last)
    obs = torch.rand(16, 9, 24, 24, generator=torch.Generator().manual_seed(1)) * 255
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == torch.bfloat16):
        _, stats = encoder(obs, with_stats=True)
    assert checked == list(encoder.norms) and len(stats) == len(encoder.norms)
