"""DrQ-v2's conv encoder: 4 conv layers 3x3, 32 channels, stride 2 then 1, ReLU after each."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from shiftnorm.nets.batchnorm_stats import batch_norm_with_stats, channel_mean_var, native_stats_are_exact
from shiftnorm.nets.init import drqv2_init


def to_encoder_layout(x: torch.Tensor, channels_last: bool) -> torch.Tensor:
    """The image batch in the memory format the conv weights use (no copy when it already is).

    Channels-last (NHWC) lets oneDNN / cuDNN run the convs and ReLU without reordering (a train-mode
    BatchNorm there takes the plain sums of nets/batchnorm_stats.py); the values and the flattened
    feature order are the same in either format.
    """
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x


def normalize_pixels(x: torch.Tensor) -> torch.Tensor:
    """[0, 255] -> [-0.5, 0.5] as DrQ-v2: x / 255 - 0.5, the subtraction in place on the quotient
    (the same values as ``x / 255.0 - 0.5``, one image-sized buffer less)."""
    return (x / 255.0).sub_(0.5)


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


class FirstConv(NamedTuple):
    """A forward cut at conv 1: its input (with the graph behind it) and its output."""

    input: torch.Tensor
    output: torch.Tensor


def conv_output_size(image_size: int, num_layers: int = 4) -> int:
    size = (image_size - 3) // 2 + 1  # 3x3, stride 2, no padding
    return size - 2 * (num_layers - 1)  # 3x3, stride 1


class ConvEncoder(nn.Module):
    def __init__(self, obs_shape: tuple[int, int, int], num_filters: int = 32) -> None:
        super().__init__()
        self.channels_last = False  # set by shiftnorm.agents.execution with the weights' format
        self.compiled = False  # set by shiftnorm.agents.execution when it compiles this module
        channels, height, width = obs_shape
        if height != width:
            raise ValueError(f"square observations expected, got {height}x{width}")
        # ReLU in place on each conv's fresh output (a conv's backward does not need its output): the
        # same values, one activation-sized buffer less to write per layer
        self.convnet = nn.Sequential(
            nn.Conv2d(channels, num_filters, 3, stride=2),
            nn.ReLU(inplace=True),
            nn.Conv2d(num_filters, num_filters, 3, stride=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(num_filters, num_filters, 3, stride=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(num_filters, num_filters, 3, stride=1),
            nn.ReLU(inplace=True),
        )
        self.repr_dim = num_filters * conv_output_size(height) ** 2  # 32 * 35 * 35 at 84x84
        self.apply(drqv2_init)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """obs: float pixels in [0, 255], (B, C, H, W) -> flat features (B, repr_dim)."""
        h = self.convnet(normalize_pixels(to_encoder_layout(obs, self.channels_last)))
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
        self.compiled = False  # set by shiftnorm.agents.execution when it compiles this module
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

    def forward(
        self,
        obs: torch.Tensor,
        with_stats: bool = False,
        track_running: bool = True,
        cut_at_first_conv: bool = False,
    ):
        """``cut_at_first_conv``: conv 1 reads its input detached, and the forward returns
        ``(h, stats, FirstConv)`` (that input and conv 1's output), so the caller runs conv 1's input
        gradient itself (``first_conv_input_grad``), once for gradients that reach conv 1's output in
        separate passes."""
        x = normalize_pixels(to_encoder_layout(obs, self.channels_last))
        h, first = x.detach() if cut_at_first_conv else x, None
        stats = []
        for conv, norm in zip(self.convs, self.norms, strict=True):
            out = conv(h)
            if cut_at_first_conv and first is None:
                first = FirstConv(x, out)
                h = torch.relu(out)  # not in place: conv 1's output is a backward target
            else:
                h = torch.relu_(out)  # in place, as in ConvEncoder
            # BatchNorm in train mode on one reduction shared with Eq. 9: its own kernel in eager fp32
            # NCHW on CPU, the plain fp32 sums elsewhere and under compile (batchnorm_stats), so
            # Eq. 9 compares what BatchNorm normalized with, and the same sums serve when Eq. 9 is off
            if norm.training and (with_stats or not native_stats_are_exact(h)):
                h, mean, var = batch_norm_with_stats(h, norm, track_running)
                if with_stats:
                    stats.append((mean, var))
                continue
            if with_stats:  # running-statistics BatchNorm: Eq. 9's batch statistics on their own
                stats.append(channel_mean_var(h))
            if track_running or not norm.training:
                h = norm(h)
            else:  # batch statistics, running buffers untouched
                h = F.batch_norm(h, None, None, norm.weight, norm.bias, True, 0.0, norm.eps)
        h = flatten_features(h, self.channels_last)
        if cut_at_first_conv:
            return h, stats, first
        return (h, stats) if with_stats else h

    def first_conv_input_grad(self, first: FirstConv, grad_output: torch.Tensor) -> torch.Tensor:
        """d(<grad_output, conv 1's output>)/d(conv 1's input), for a forward cut at conv 1."""
        conv = self.convs[0]
        # the real input, not torch.nn.grad.conv2d_input's expanded placeholder, which the CPU kernel
        # first copies out into a full-size contiguous tensor (~0.2 s at 512 x 9 x 84 x 84)
        return torch.ops.aten.convolution_backward(
            grad_output,
            first.input.detach(),
            conv.weight.detach(),
            None,
            conv.stride,
            conv.padding,
            conv.dilation,
            False,
            [0, 0],
            conv.groups,
            [True, False, False],
        )[0]
