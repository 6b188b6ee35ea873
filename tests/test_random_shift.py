import torch
import torch.nn.functional as F

from shiftnorm.aug.random_shift import RandomShift, shift_by_pixels


def _images(n=3, c=9, size=12):
    g = torch.Generator().manual_seed(0)
    return torch.randint(0, 256, (n, c, size, size), generator=g).float()


def test_zero_shift_is_identity():
    x = _images()
    out = shift_by_pixels(x, torch.zeros(x.shape[0], 2), pad=4)
    torch.testing.assert_close(out, x, atol=1e-3, rtol=0)


def test_integer_shift_equals_replicate_padded_crop():
    x = _images()
    pad, size = 4, x.shape[-1]
    shifts = torch.tensor([[3, -2], [-4, 4], [1, 0]])
    out = shift_by_pixels(x, shifts, pad)
    padded = F.pad(x, (pad,) * 4, mode="replicate")
    for i, (dx, dy) in enumerate(shifts.tolist()):
        crop = padded[i, :, pad + dy : pad + dy + size, pad + dx : pad + dx + size]
        torch.testing.assert_close(out[i], crop, atol=1e-3, rtol=0)


def test_random_shift_outputs_are_integer_crops_within_pad():
    torch.manual_seed(1)
    x = _images(n=16)
    pad, size = 4, x.shape[-1]
    out = RandomShift(pad)(x)
    padded = F.pad(x, (pad,) * 4, mode="replicate")
    seen = set()
    for i in range(x.shape[0]):
        matches = [
            (dx, dy)
            for dx in range(-pad, pad + 1)
            for dy in range(-pad, pad + 1)
            if torch.allclose(
                out[i], padded[i, :, pad + dy : pad + dy + size, pad + dx : pad + dx + size], atol=1e-3
            )
        ]
        assert matches, f"image {i} is not an integer crop of the padded image"
        seen.add(matches[0])
    assert len(seen) > 4  # one shift per image, not one per batch


def test_random_shift_draws_every_integer_in_minus_pad_to_pad_uniformly(monkeypatch):
    import shiftnorm.aug.random_shift as rs

    drawn = []

    def recording(x, shift, pad):
        drawn.append(shift)
        return x

    monkeypatch.setattr(rs, "shift_by_pixels", recording)
    torch.manual_seed(0)
    n, pad = 18_000, 4
    RandomShift(pad)(torch.zeros(n, 1, 8, 8))
    (shift,) = drawn
    assert shift.shape == (n, 2) and not shift.is_floating_point()
    for axis in range(2):
        counts = torch.bincount(shift[:, axis] + pad, minlength=2 * pad + 1)
        assert len(counts) == 2 * pad + 1  # nothing outside [-pad, pad]
        # each of the 9 values: expected 2000, binomial s.d. 42; 5 s.d. bound each count
        assert (counts - n / (2 * pad + 1)).abs().max() < 5 * 42


def test_half_pixel_shift_in_float64_is_the_exact_mean_of_two_neighbours():
    """The grid is built in the images' dtype: in float64 a half-pixel shift interpolates exactly
    (a float32 grid would be off by ~1e-4 of a grey level)."""
    x = _images(n=2, size=12).double()
    pad = 4
    out = shift_by_pixels(x, torch.tensor([[0.5, 0.0], [0.0, -0.5]], dtype=torch.float64), pad)
    padded = F.pad(x, (pad,) * 4, mode="replicate")
    size = x.shape[-1]

    def window(i: int, dy: int, dx: int) -> torch.Tensor:
        return padded[i, :, pad + dy : pad + dy + size, pad + dx : pad + dx + size]

    right = 0.5 * (window(0, 0, 0) + window(0, 0, 1))
    up = 0.5 * (window(1, -1, 0) + window(1, 0, 0))
    torch.testing.assert_close(out[0], right, rtol=0, atol=1e-9)
    torch.testing.assert_close(out[1], up, rtol=0, atol=1e-9)
