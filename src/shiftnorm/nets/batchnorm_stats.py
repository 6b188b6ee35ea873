"""Eq. 9's statistics of a layer (channel means and unbiased variances of BatchNorm's input), and
BatchNorm on batch statistics computed together with them.

Eq. 9 compares exactly the mean and variance that BatchNorm (train mode) normalizes its input with,
so the two share one reduction (``batch_norm_with_stats``) where the encoder uses it:
- eager fp32 NCHW on CPU: BatchNorm's own kernel (it accumulates in double), its mean and inverse
  std handed out;
- under torch.compile: two plain fp32 sums, the mean and then the squared deviations
  (``channel_stats``), and the normalization as one multiply-add; inductor's BatchNorm takes a
  Welford reduction, slower than two sums. CPU BatchNorm's own channels-last and bf16 kernels
  accumulate in one fp32 pass (measured 0.05-0.3% off in the variance at 512 x 32 x 41 x 41), too
  coarse to hand out for Eq. 9's small differences.
The plain sums serve eager channels-last and bf16 too. Until 2026-12-21 those modes kept BatchNorm's
own one-pass kernel beside a separate ``channel_mean_var``, only because the shared (more exact)
reduction changed the learning check's bf16 seed-1 run from 191.6 to 75.1 (run P,
docs/learning-check.md): a check that one rounding flips is the check's fault, not the reduction's.
Backward, either way: BatchNorm's own backward for the normalized output, plus the closed form of the
statistics' gradient for whatever reaches them, each part only when a gradient does.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

PER_CHANNEL = (1, -1, 1, 1)


def channel_stats(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """fp32 channel means and unbiased variances of (N, C, H, W) ``h`` (float64 for float64 ``h``),
    without autograd.

    Two passes, each a plain sum: torch.var's one-pass (Welford) reduction took 2.5x (NCHW) to 4x
    (channels-last) longer at these sizes, and under bf16 it first copied the activations to fp32.
    """
    n = h.numel() // h.shape[1]
    mean = h.sum(dim=(0, 2, 3), dtype=torch.promote_types(h.dtype, torch.float32)) / n
    centred = h - mean.view(PER_CHANNEL)  # fp32 for bf16 h too (type promotion)
    var = centred.square_().sum(dim=(0, 2, 3)) / (n - 1)
    return mean, var


def stats_gradient(
    h: torch.Tensor, mean: torch.Tensor, grad_mean: torch.Tensor | None, grad_var: torch.Tensor | None
) -> torch.Tensor:
    """d/dh of <grad_mean, mean(h)> + <grad_var, var(h)>: 1/n and 2 (h - mean) / (n - 1), in fp32."""
    n = h.numel() // h.shape[1]
    zeros = torch.zeros_like(mean)
    grad_mean = grad_mean if grad_mean is not None else zeros
    grad_var = grad_var if grad_var is not None else zeros
    return torch.addcmul(
        (grad_mean / n).view(PER_CHANNEL),
        h - mean.view(PER_CHANNEL),
        (grad_var * (2.0 / (n - 1))).view(PER_CHANNEL),
    )


class _ChannelMeanVar(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, var = channel_stats(h)
        ctx.save_for_backward(h, mean)
        return mean, var

    @staticmethod
    def backward(ctx: Any, grad_mean: torch.Tensor, grad_var: torch.Tensor) -> torch.Tensor:
        h, mean = ctx.saved_tensors
        return stats_gradient(h, mean, grad_mean, grad_var).to(h.dtype)


def channel_mean_var(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 9's statistics of one layer: fp32 (float64 for float64 ``h``) channel means and unbiased
    variances over (N, H, W)."""
    return _ChannelMeanVar.apply(h)


def native_stats_are_exact(h: torch.Tensor) -> bool:
    """Whether CPU BatchNorm's own statistics are as exact as ``channel_stats`` for ``h`` (module doc):
    eager fp32 NCHW on CPU. Other devices are not measured, so they take ``channel_stats``."""
    return (
        h.device.type == "cpu"
        and h.dtype == torch.float32
        and h.is_contiguous()
        and not torch.compiler.is_compiling()
    )


class _BatchNormWithStats(torch.autograd.Function):
    @staticmethod
    def forward(
        ctx: Any, h: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, eps: float
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        ctx.set_materialize_grads(False)
        n = h.numel() // h.shape[1]
        if native_stats_are_exact(h):
            out, mean, invstd = torch.native_batch_norm(h, weight, bias, None, None, True, 0.0, eps)
            # the biased variance BatchNorm used, recovered in float64 (C numbers), made unbiased
            var = ((invstd.double().reciprocal().square() - eps) * (n / (n - 1))).float()
        else:
            mean, var = channel_stats(h)
            invstd = torch.rsqrt(var * ((n - 1) / n) + eps)  # BatchNorm divides by the biased std
            scale = weight * invstd
            out = torch.addcmul((bias - mean * scale).view(PER_CHANNEL), h, scale.view(PER_CHANNEL)).to(
                h.dtype
            )
        ctx.save_for_backward(h, weight, mean, invstd)
        ctx.eps = eps
        return out, mean, var

    @staticmethod
    def backward(
        ctx: Any, grad_out: torch.Tensor | None, grad_mean: torch.Tensor | None, grad_var: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, ...]:
        h, weight, mean, invstd = ctx.saved_tensors
        grad_h = grad_weight = grad_bias = None
        if grad_out is not None:
            grad_h, grad_weight, grad_bias = torch.ops.aten.native_batch_norm_backward(
                grad_out, h, weight, None, None, mean, invstd, True, ctx.eps, list(ctx.needs_input_grad[:3])
            )
        if grad_mean is not None or grad_var is not None:
            grad_stats = stats_gradient(h, mean, grad_mean, grad_var)
            grad_h = grad_stats.to(h.dtype) if grad_h is None else grad_h.add_(grad_stats)
        return grad_h, grad_weight, grad_bias, None


def batch_norm_with_stats(
    h: torch.Tensor, norm: nn.BatchNorm2d, track_running: bool = True
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``norm(h)`` on batch statistics (train mode), and Eq. 9's statistics of ``h``: its fp32 (float64
    for float64 ``h``) channel means and unbiased variances, the very ones BatchNorm normalized with.

    ``track_running=False`` leaves the running buffers alone; otherwise they move as ``norm(h)``
    moves them (by ``momentum`` towards the batch mean and unbiased variance; ``num_batches_tracked``).
    """
    if not norm.training or norm.momentum is None:
        raise ValueError("batch_norm_with_stats: a BatchNorm in train mode with a fixed momentum expected")
    out, mean, var = _BatchNormWithStats.apply(h, norm.weight, norm.bias, norm.eps)
    if track_running and norm.track_running_stats:
        with torch.no_grad():
            norm.running_mean.lerp_(mean.detach().to(norm.running_mean.dtype), norm.momentum)
            norm.running_var.lerp_(var.detach().to(norm.running_var.dtype), norm.momentum)
            norm.num_batches_tracked.add_(1)
    return out, mean, var
