"""The encoders' forward written out by hand in float64: DrQ-v2's conv stack (pixels / 255 - 0.5,
3x3 convs at stride 2 then 1, ReLU after each), ShiftNorm's (F.3: BatchNorm after each ReLU), the
per-layer statistics Eq. 9 reads, both BatchNorm modes, and the cut at conv 1 that the merged
backward uses. The loss-value tests take these for granted."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from shiftnorm.nets.encoder import BatchNormConvEncoder, ConvEncoder, conv_output_size

OBS = (6, 21, 21)  # odd size: the stride-2 conv floors


def _obs(batch: int = 5, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (batch, *OBS), generator=g).float()


def _convs64(x: torch.Tensor, convs, norm_after=None) -> tuple[torch.Tensor, list]:
    """Conv -> ReLU (-> norm) per layer in float64; the stride is 2 for the first layer only."""
    h, inputs = x.double() / 255.0 - 0.5, []
    for i, conv in enumerate(convs):
        h = torch.relu(F.conv2d(h, conv.weight.double(), conv.bias.double(), stride=2 if i == 0 else 1))
        inputs.append(h)
        if norm_after is not None:
            h = norm_after(i, h)
    return h.flatten(1), inputs


def _batch_norm64(h: torch.Tensor, norm, mean=None, var=None) -> torch.Tensor:
    """BatchNorm in float64: on batch statistics (biased variance) unless given running ones."""
    if mean is None:
        mean, var = h.mean((0, 2, 3)), h.var((0, 2, 3), unbiased=False)
    shape = (1, -1, 1, 1)
    out = (h - mean.view(shape)) / torch.sqrt(var.view(shape) + norm.eps)
    return out * norm.weight.double().view(shape) + norm.bias.double().view(shape)


def _randomize_norms(enc: BatchNormConvEncoder) -> None:
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for n in enc.norms:
            n.weight.copy_(torch.rand(n.num_features, generator=g) + 0.5)
            n.bias.copy_(torch.rand(n.num_features, generator=g) - 0.5)
            n.running_mean.copy_(torch.rand(n.num_features, generator=g))
            n.running_var.copy_(torch.rand(n.num_features, generator=g) + 0.5)


@pytest.mark.parametrize("channels_last", [False, True])
def test_conv_encoder_is_drqv2s_stack(channels_last):
    torch.manual_seed(0)
    enc = ConvEncoder(OBS, num_filters=8)
    convs = [m for m in enc.convnet if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 4 and enc.repr_dim == 8 * conv_output_size(21) ** 2 == 8 * 4 * 4
    if channels_last:
        enc = enc.to(memory_format=torch.channels_last)
        enc.channels_last = True
    obs = _obs()
    ref, _ = _convs64(obs, convs)
    out = enc(obs.clone())
    assert out.shape == (5, enc.repr_dim)
    torch.testing.assert_close(out.double(), ref, rtol=1e-5, atol=1e-6)


def test_conv_output_size_is_the_stride_2_then_stride_1_arithmetic():
    assert conv_output_size(84) == 35 and conv_output_size(21) == 4
    assert conv_output_size(84, num_layers=2) == 39


def test_batchnorm_encoder_train_mode_normalizes_each_relu_output_by_its_batch_and_reports_eq9_stats():
    torch.manual_seed(1)
    enc = BatchNormConvEncoder(OBS, num_filters=8)
    _randomize_norms(enc)
    before = [(n.running_mean.clone(), n.running_var.clone()) for n in enc.norms]
    obs = _obs(seed=1)
    ref, inputs = _convs64(obs, enc.convs, lambda i, h: _batch_norm64(h, enc.norms[i]))
    out, stats = enc(obs.clone(), with_stats=True)
    torch.testing.assert_close(out.double(), ref, rtol=1e-4, atol=1e-5)
    assert len(stats) == 4
    for (mean, var), h, norm, (m0, v0) in zip(stats, inputs, enc.norms, before, strict=True):
        # Eq. 9's statistics: of BatchNorm's input, the *unbiased* variance
        torch.testing.assert_close(mean.double(), h.mean((0, 2, 3)), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(var.double(), h.var((0, 2, 3), unbiased=True), rtol=1e-4, atol=1e-6)
        # the running buffers moved by momentum 0.1 towards them, once
        torch.testing.assert_close(norm.running_mean, 0.9 * m0 + 0.1 * mean.detach(), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(norm.running_var, 0.9 * v0 + 0.1 * var.detach(), rtol=1e-5, atol=1e-6)
        assert norm.num_batches_tracked.item() == 1


@pytest.mark.parametrize("with_stats", [False, True])
def test_batchnorm_encoder_untracked_forward_normalizes_by_the_batch_and_leaves_the_buffers(with_stats):
    torch.manual_seed(2)
    enc = BatchNormConvEncoder(OBS, num_filters=8)
    _randomize_norms(enc)
    before = [{k: v.clone() for k, v in n.state_dict().items()} for n in enc.norms]
    obs = _obs(seed=2)
    ref, _ = _convs64(obs, enc.convs, lambda i, h: _batch_norm64(h, enc.norms[i]))
    got = enc(obs.clone(), with_stats=with_stats, track_running=False)
    out = got[0] if with_stats else got
    torch.testing.assert_close(out.double(), ref, rtol=1e-4, atol=1e-5)
    for n, b in zip(enc.norms, before, strict=True):
        for k, v in n.state_dict().items():
            assert torch.equal(v, b[k]), k


def test_batchnorm_encoder_eval_mode_uses_the_running_statistics_and_still_reports_batch_stats():
    torch.manual_seed(3)
    enc = BatchNormConvEncoder(OBS, num_filters=8)
    _randomize_norms(enc)
    enc.eval()
    obs = _obs(seed=3)

    def running(i, h):
        n = enc.norms[i]
        return _batch_norm64(h, n, n.running_mean.double(), n.running_var.double())

    ref, inputs = _convs64(obs, enc.convs, running)
    out, stats = enc(obs.clone(), with_stats=True)
    torch.testing.assert_close(out.double(), ref, rtol=1e-4, atol=1e-5)
    for (mean, var), h in zip(stats, inputs, strict=True):
        torch.testing.assert_close(var.double(), h.var((0, 2, 3), unbiased=True), rtol=1e-4, atol=1e-6)
        torch.testing.assert_close(mean.double(), h.mean((0, 2, 3)), rtol=1e-5, atol=1e-6)


def test_batchnorm_encoder_cut_at_conv_1_gives_the_same_forward_and_conv_1s_input_gradient():
    torch.manual_seed(4)
    enc = BatchNormConvEncoder(OBS, num_filters=8, num_layers=3)
    assert len(enc.convs) == len(enc.norms) == 3 and enc.repr_dim == 8 * conv_output_size(21, 3) ** 2
    obs = _obs(seed=4).requires_grad_(True)
    g = torch.randn(5, enc.repr_dim, generator=torch.Generator().manual_seed(5))

    full, _ = enc(obs, with_stats=True, track_running=False)
    (full * g).sum().backward()
    ref_obs_grad, ref_w_grad = obs.grad.clone(), enc.convs[1].weight.grad.clone()
    obs.grad = None
    enc.zero_grad(set_to_none=True)

    h, stats, first = enc(obs, with_stats=True, track_running=False, cut_at_first_conv=True)
    torch.testing.assert_close(h, full)
    assert len(stats) == 3 and first.output.shape[1] == 8
    first.output.retain_grad()
    (h * g).sum().backward()
    assert obs.grad is None  # conv 1 read its input detached: the caller runs that gradient
    torch.testing.assert_close(enc.convs[1].weight.grad, ref_w_grad)
    grad_input = enc.first_conv_input_grad(first, first.output.grad)
    # the input is x / 255 - 0.5, so d/d(obs) is d/dx / 255
    first.input.backward(grad_input)
    torch.testing.assert_close(obs.grad, ref_obs_grad, rtol=1e-5, atol=1e-9)


def test_encoders_default_to_drqv2s_32_filters():
    assert ConvEncoder(OBS).repr_dim == BatchNormConvEncoder(OBS).repr_dim == 32 * 4 * 4
    assert all(n.num_features == 32 for n in BatchNormConvEncoder(OBS).norms)


def test_batchnorm_and_eq9_share_one_reduction_in_every_eager_layout(monkeypatch):
    """BatchNorm and Eq. 9 share one reduction per layer (shiftnorm.nets.batchnorm_stats); without
    Eq. 9, eager fp32 NCHW takes BatchNorm alone, channels-last the same shared sums."""
    import shiftnorm.nets.encoder as encoder_module

    calls = []
    shared = encoder_module.batch_norm_with_stats

    def counting(*args, **kwargs):
        calls.append(1)
        return shared(*args, **kwargs)

    monkeypatch.setattr(encoder_module, "batch_norm_with_stats", counting)
    enc = BatchNormConvEncoder(OBS, num_filters=8)
    enc(_obs(), with_stats=True)
    assert len(calls) == 4
    enc(_obs())  # no statistics asked for: BatchNorm alone
    enc = enc.to(memory_format=torch.channels_last)
    enc.channels_last = True
    enc(_obs(), with_stats=True)  # eager channels-last shares the plain sums (until 2026-12-21: apart)
    assert len(calls) == 8
    enc(_obs())  # no statistics asked for: the same sums, so that Eq. 9 off changes nothing else
    assert len(calls) == 12


def test_encoders_refuse_non_square_observations():
    for cls in (ConvEncoder, BatchNormConvEncoder):
        with pytest.raises(ValueError, match="square observations expected, got 20x21"):
            cls((3, 20, 21))
