"""Image augmentations: DrQ-v2's random shift and ShiftNorm's learnable shift G(μ, σ) (§2.3 TRANSFORM)."""
