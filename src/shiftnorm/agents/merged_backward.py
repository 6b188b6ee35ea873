"""ShiftNorm's two gradient streams (Eq. 9 to mu, sigma only; Eq. 7 + 8 to everything) with conv 1's
input gradient and the shift's backward run once instead of twice (an fp32 speed-up of the update).

Eq. 9's pass stops at conv 1's output. The Eq. 7 (+ 8) backward then fills every weight gradient,
conv 1's included, from its own gradient alone: the forward was cut at conv 1's input
(``BatchNormConvEncoder.forward(cut_at_first_conv=True)``). At conv 1's output the two gradients add
up, and conv 1's input gradient of the sum, linear in it, carries both to mu and sigma through the
pixel normalization and the shift: the same gradients as two full passes, to rounding.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from shiftnorm.nets.encoder import BatchNormConvEncoder, FirstConv


def backward_merged_at_first_conv(
    eq9_term: torch.Tensor,
    other_terms: torch.Tensor,
    first: FirstConv,
    encoder: BatchNormConvEncoder,
    backward: Callable[[torch.Tensor], None],
) -> None:
    """``eq9_term`` (alpha * Eq. 9) reaches the shift only; ``other_terms`` reach everything through
    ``backward`` (the LightningModule's ``manual_backward``)."""
    (grad_eq9,) = torch.autograd.grad(eq9_term, first.output, retain_graph=True)
    reached: list[torch.Tensor] = []
    handle = first.output.register_hook(reached.append)  # observes the other terms' gradient there
    try:
        backward(other_terms)
    finally:
        handle.remove()
    torch.autograd.backward(first.input, encoder.first_conv_input_grad(first, reached[0] + grad_eq9))
