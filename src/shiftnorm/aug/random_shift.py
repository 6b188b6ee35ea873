"""DrQ-v2's random shift: replicate-pad by ``pad`` pixels, then crop back at a random integer offset.

The crop is done by bilinear ``grid_sample`` on a grid moved by whole pixels, which equals an integer
crop of the padded image. ``shift_by_pixels`` is shared with ShiftNorm's learnable shift.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def shift_by_pixels(x: torch.Tensor, shift: torch.Tensor, pad: int) -> torch.Tensor:
    """Translate each image by ``shift`` pixels (B, 2) = (dx, dy), replicate padding, bilinear.

    Output pixel (i, j) samples the padded image at (i + pad + dy, j + pad + dx); shift = 0 is the
    identity and an integer shift equals the integer crop of the replicate-padded image.
    """
    if x.shape[-2] != x.shape[-1]:
        raise ValueError(f"square images expected, got {x.shape[-2]}x{x.shape[-1]}")
    return shift_padded(F.pad(x, (pad, pad, pad, pad), mode="replicate"), shift, pad)


def shift_padded(padded: torch.Tensor, shift: torch.Tensor, pad: int) -> torch.Tensor:
    """``shift_by_pixels`` on images already replicate-padded by ``pad`` (so one padding can serve
    several shifted copies of an image)."""
    n, size = padded.shape[0], padded.shape[-1]
    h = size - 2 * pad
    # pixel centres of the padded image in grid_sample's [-1, 1] coordinates (align_corners=False)
    eps = 1.0 / size
    base = torch.linspace(-1.0 + eps, 1.0 - eps, size, device=padded.device, dtype=padded.dtype)[
        pad : pad + h
    ]
    grid_y, grid_x = torch.meshgrid(base, base, indexing="ij")
    grid = torch.stack([grid_x, grid_y], dim=-1).unsqueeze(0)  # (1, h, w, 2), last dim (x, y)
    offset = (shift.to(padded.dtype) * (2.0 / size)).view(n, 1, 1, 2)
    return F.grid_sample(padded, grid + offset, padding_mode="zeros", align_corners=False)


class RandomShift(nn.Module):
    """Uniform integer shifts in [-pad, pad] per image, independently in x and y."""

    def __init__(self, pad: int = 4) -> None:
        super().__init__()
        self.pad = pad

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shift = torch.randint(-self.pad, self.pad + 1, (x.shape[0], 2), device=x.device)
        return shift_by_pixels(x, shift, self.pad)
