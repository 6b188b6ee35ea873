"""ShiftNorm's TRANSFORM (Section 2.3): a shift drawn from a learnable Gaussian G(mu, sigma).

Per image, delta = mu + sigma * eps with eps ~ N(0, I) in (x, y) pixels (the reparameterization),
clamped to the padded area [-pad, pad], applied by replicate padding and bilinear ``grid_sample``
(the same sampler as DrQ-v2's random shift), so gradients reach mu and sigma through the grid.
sigma = softplus(rho) keeps it positive; rho is the optimized parameter.

The unit the parameters live in (``units``) is a reading the paper does not state; it sets how far
one optimizer step moves the shift. ``pixels``: mu and sigma are pixels. ``normalized``:
``grid_sample``'s coordinates, in which DrQ-v2 adds its shift, 1 unit = (size + 2 pad) / 2 pixels
(46 px at 84 + 2*4), so the same learning rate moves the shift 46x further per Adam step and 46^2x
further per SGD step. Whatever the unit, ``mu_px`` and ``sigma`` are pixels, and so is every shift
sampled and every logged value.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from shiftnorm.aug.random_shift import shift_by_pixels, shift_padded
from shiftnorm.aug.shift_units import pixels_per_unit

# Default sigma_0: the standard deviation of DrQ-v2's uniform integer shift on {-4..4},
# sqrt((9^2 - 1) / 12) = 2.582 px, so ShiftNorm starts as spread out as DrQ-v2's augmentation.
DRQV2_SHIFT_STD_PAD4 = math.sqrt((9**2 - 1) / 12)


def inverse_softplus(y: float) -> float:
    return y + math.log(-math.expm1(-y))


class LearnableShift(nn.Module):
    def __init__(
        self,
        pad: int = 4,
        mu_init: float = 0.0,
        sigma_init: float = DRQV2_SHIFT_STD_PAD4,
        units: str = "pixels",
        image_size: int = 84,
    ) -> None:
        super().__init__()
        if sigma_init <= 0:
            raise ValueError(f"sigma_init must be > 0 pixels, got {sigma_init}")
        self.pad = pad
        self.units = units
        self.px_per_unit = pixels_per_unit(units, image_size, pad)
        # the optimized parameters, (x, y), in `units`; mu_init and sigma_init are pixels
        self.mu = nn.Parameter(torch.full((2,), float(mu_init) / self.px_per_unit))
        self.rho = nn.Parameter(torch.full((2,), inverse_softplus(sigma_init / self.px_per_unit)))

    def _to_pixels(self, value: torch.Tensor) -> torch.Tensor:
        return value if self.px_per_unit == 1.0 else value * self.px_per_unit

    @property
    def mu_px(self) -> torch.Tensor:
        return self._to_pixels(self.mu)

    @property
    def sigma(self) -> torch.Tensor:
        """sigma in pixels."""
        return self._to_pixels(F.softplus(self.rho))

    def sample_shifts(self, n: int, device: torch.device | None = None) -> torch.Tensor:
        """delta = mu + sigma * eps in pixels, one (dx, dy) per image, clamped to [-pad, pad]."""
        eps = torch.randn(n, 2, device=device if device is not None else self.mu.device)
        return (self.mu_px + self.sigma * eps).clamp(-self.pad, self.pad)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x' = TRANSFORM(x, G(mu, sigma)) for a float batch (B, C, H, W)."""
        return shift_by_pixels(x, self.sample_shifts(x.shape[0], x.device), self.pad)

    def views(self, x: torch.Tensor, k: int) -> torch.Tensor:
        """K shifted views of each image, (K*B, C, H, W) ordered as ``x.repeat(k, 1, 1, 1)``: the same
        values and shifts as ``forward(x.repeat(k, 1, 1, 1))``, each image padded once, not K times."""
        if x.shape[-2] != x.shape[-1]:
            raise ValueError(f"square images expected, got {x.shape[-2]}x{x.shape[-1]}")
        padded = F.pad(x, (self.pad,) * 4, mode="replicate").repeat(k, 1, 1, 1)
        return shift_padded(padded, self.sample_shifts(padded.shape[0], x.device), self.pad)

    def mean_shift(self, x: torch.Tensor) -> torch.Tensor:
        """TRANSFORM with sigma = 0: every image shifted by mu (Algorithm 2, line 9)."""
        shift = self.mu_px.clamp(-self.pad, self.pad).expand(x.shape[0], 2)
        return shift_by_pixels(x, shift, self.pad)
