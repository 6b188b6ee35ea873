"""The unit the learned shift's mu and sigma are optimized in (a reading the paper does not state).

``pixels``: mu and sigma are pixels. ``normalized``: ``grid_sample``'s coordinates, in which DrQ-v2
adds its shift: [-1, 1] spans the padded image, so 1 unit = (size + 2 pad) / 2 pixels (46 px at
84 + 2*4). Kept free of torch so that the report can state a run's bounds without importing it.
"""

from __future__ import annotations

SHIFT_UNITS = ("pixels", "normalized")


def pixels_per_unit(units: str, image_size: int, pad: int) -> float:
    """How many pixels one unit of mu, sigma is: 1, or half the padded image (grid_sample's [-1, 1])."""
    if units not in SHIFT_UNITS:
        raise ValueError(f"shift_units={units!r}: allowed 'pixels' or 'normalized'")
    return 1.0 if units == "pixels" else (image_size + 2 * pad) / 2
