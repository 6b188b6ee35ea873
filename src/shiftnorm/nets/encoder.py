"""DrQ-v2's conv encoder: 4 conv layers 3x3, 32 channels, stride 2 then 1, ReLU after each."""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from shiftnorm.nets.init import drqv2_init


def to_encoder_layout(x: torch.Tensor, channels_last: bool) -> torch.Tensor:
    """The image batch in the memory format the conv weights use (no copy when it already is).

    Channels-last (NHWC) lets oneDNN / cuDNN run the convs, BatchNorm and ReLU without reordering;
    the values and the flattened feature order are the same in either format.
    """
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x


class _NCHWWithChannelsLastGrad(torch.autograd.Function):
    """Forward: an NCHW copy (flattening it is then a view, in NCHW feature order). Backward: the
    gradient handed back in channels-last format, as the layer before produced its output; an NCHW
    gradient there sends BatchNorm's backward down a mixed-format path about 9x slower on CPU."""

    @staticmethod
    def forward(ctx: object, x: torch.Tensor) -> torch.Tensor:
        return x.contiguous()

    @staticmethod
    def backward(ctx: object, grad: torch.Tensor) -> torch.Tensor:
        return grad.contiguous(memory_format=torch.channels_last)


def flatten_features(h: torch.Tensor, channels_last: bool) -> torch.Tensor:
    """(B, C, H, W) -> (B, C*H*W) in NCHW order, whatever the memory format."""
    return (_NCHWWithChannelsLastGrad.apply(h) if channels_last else h).flatten(1)


class _ChannelMeanVar(torch.autograd.Function):
    """Per-channel mean and unbiased variance of a (N, C, H, W) batch, in fp32 whatever its dtype.

    Two passes (the mean, then the sum of squared deviations), each a plain sum: torch.var's
    one-pass (Welford) reduction took 2.5x (NCHW) to 4x (channels-last) longer at these sizes, and
    its autograd graph keeps more intermediates. Backward is the closed form d mean/dh = 1/n,
    d var/dh = 2 (h - mean) / (n - 1), in one fused multiply-add.
    """

    @staticmethod
    def forward(ctx: Any, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        n = h.numel() // h.shape[1]
        mean = h.sum(dim=(0, 2, 3), dtype=torch.float32) / n
        centred = h - mean.view(1, -1, 1, 1)  # fp32 for bf16 h too (type promotion)
        var = centred.square_().sum(dim=(0, 2, 3)) / (n - 1)
        ctx.save_for_backward(h, mean)
        return mean, var

    @staticmethod
    def backward(ctx: Any, grad_mean: torch.Tensor, grad_var: torch.Tensor) -> torch.Tensor:
        h, mean = ctx.saved_tensors
        n = h.numel() // h.shape[1]
        per_channel = (1, -1, 1, 1)
        grad = torch.addcmul(
            (grad_mean / n).view(per_channel),
            h - mean.view(per_channel),
            (grad_var * (2.0 / (n - 1))).view(per_channel),
        )
        return grad.to(h.dtype)


def channel_mean_var(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 9's statistics of one layer: fp32 channel means and unbiased variances over (N, H, W)."""
    return _ChannelMeanVar.apply(h)


def conv_output_size(image_size: int, num_layers: int = 4) -> int:
    size = (image_size - 3) // 2 + 1  # 3x3, stride 2, no padding
    return size - 2 * (num_layers - 1)  # 3x3, stride 1


class ConvEncoder(nn.Module):
    def __init__(self, obs_shape: tuple[int, int, int], num_filters: int = 32) -> None:
        super().__init__()
        self.channels_last = False  # set by shiftnorm.agents.execution with the weights' format
        channels, height, width = obs_shape
        if height != width:
            raise ValueError(f"square observations expected, got {height}x{width}")
        self.convnet = nn.Sequential(
            nn.Conv2d(channels, num_filters, 3, stride=2),
            nn.ReLU(),
            nn.Conv2d(num_filters, num_filters, 3, stride=1),
            nn.ReLU(),
            nn.Conv2d(num_filters, num_filters, 3, stride=1),
            nn.ReLU(),
            nn.Conv2d(num_filters, num_filters, 3, stride=1),
            nn.ReLU(),
        )
        self.repr_dim = num_filters * conv_output_size(height) ** 2  # 32 * 35 * 35 at 84x84
        self.apply(drqv2_init)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """obs: float pixels in [0, 255], (B, C, H, W) -> flat features (B, repr_dim)."""
        h = self.convnet(to_encoder_layout(obs, self.channels_last) / 255.0 - 0.5)
        return flatten_features(h, self.channels_last)


class BatchNormConvEncoder(nn.Module):
    """ShiftNorm's encoder (F.3): DrQ-v2's convnet with BatchNorm after each ReLU.

    ``forward(obs, with_stats=True)`` also returns, per conv layer, the batch mean and (unbiased)
    variance per channel of the BatchNorm *input*: the statistics Eq. 9 compares. With
    ``track_running=False`` BatchNorm normalizes as its mode says but leaves its running buffers
    alone (Eq. 9's reference forward on unshifted observations must not move them).
    """

    def __init__(self, obs_shape: tuple[int, int, int], num_filters: int = 32, num_layers: int = 4) -> None:
        super().__init__()
        self.channels_last = False  # set by shiftnorm.agents.execution with the weights' format
        channels, height, width = obs_shape
        if height != width:
            raise ValueError(f"square observations expected, got {height}x{width}")
        strides = [2] + [1] * (num_layers - 1)
        in_channels = [channels] + [num_filters] * (num_layers - 1)
        self.convs = nn.ModuleList(
            nn.Conv2d(c, num_filters, 3, stride=s) for c, s in zip(in_channels, strides, strict=True)
        )
        self.norms = nn.ModuleList(nn.BatchNorm2d(num_filters) for _ in range(num_layers))
        self.num_filters = num_filters
        self.repr_dim = num_filters * conv_output_size(height, num_layers) ** 2
        self.apply(drqv2_init)

    def forward(self, obs: torch.Tensor, with_stats: bool = False, track_running: bool = True):
        h = to_encoder_layout(obs, self.channels_last) / 255.0 - 0.5
        stats = []
        for conv, norm in zip(self.convs, self.norms, strict=True):
            h = torch.relu(conv(h))
            if with_stats:  # in fp32 under bf16 autocast: Eq. 9 takes small differences of them
                stats.append(channel_mean_var(h))
            if track_running or not norm.training:
                h = norm(h)
            else:  # batch statistics, running buffers untouched
                h = F.batch_norm(h, None, None, norm.weight, norm.bias, True, 0.0, norm.eps)
        h = flatten_features(h, self.channels_last)
        return (h, stats) if with_stats else h
