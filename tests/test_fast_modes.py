"""The fast execution modes compute the same update as fp32 eager, to their precision.

One real update (the agent's own ``training_step`` through Lightning) on one fixed batch, from the
same initial weights and the same RNG state, in fp32 eager and in each fast mode. Compared: the
logged losses (Eq. 7 critic loss, Eq. 10 total for ShiftNorm, the actor loss) and every gradient as
its optimizer steps.

Tolerances. channels_last in fp32 only changes the order of the conv kernels' sums: losses within
rel 1e-5, each gradient tensor within 1e-4 in relative L2 norm; the actor loss within rel 5e-5, as it
comes after the critic's Adam step, which scales each gradient entry by its own size, so rounding in
the tiniest entries moves weights by up to a full step (ShiftNorm's: 1.3e-5 at one thread, 2 threads
within 1e-5).

bf16 autocast keeps 8 mantissa bits: losses within rel 2e-2 (measured: <= 5e-3); gradients are sums
with heavy cancellation (a bias gradient sums B*H*W terms of both signs), so per tensor they are
compared by direction, cosine >= 0.9 (measured: >= 0.94), and all gradients together within 0.15
relative L2 (measured: 0.06 to 0.10). torch.compile (with bf16 and channels_last: the fast CPU mode)
is held to the bf16 bounds. Biases right before a BatchNorm get a gradient that is zero in exact
arithmetic (BatchNorm removes a constant shift); those are only checked to stay negligible.
"""

from __future__ import annotations

import hydra
import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader

from shiftnorm.agents.execution import apply_execution

from .agent_harness import Batches, random_batch
from .conftest import TINY, compose_config

OBS = (9, 32, 32)  # small images, real 4-layer encoders (9x9 features)
BATCH = 16

# mode: (trainer precision, channels_last, torch.compile)
MODES = {
    "bf16": ("bf16-mixed", False, False),
    "channels_last": ("32-true", True, False),
    "bf16+channels_last": ("bf16-mixed", True, False),
    "compile": ("32-true", False, True),  # fp32 compiled: once ShiftNorm's update failed only here
    "bf16+channels_last+compile": ("bf16-mixed", True, True),  # the fast CPU mode
}
LOSSES = {
    "drqv2": ["train/critic_loss", "train/actor_loss"],
    "shiftnorm": ["train/loss_critic_eq7", "train/loss_total_eq10", "train/actor_loss"],
}


def _one_update(
    agent_name: str,
    precision: str,
    channels_last: bool,
    compile: bool = False,
    overrides: tuple[str, ...] = (),
):
    """(logged metrics, {param name: gradient at its optimizer step}, first conv output) of one update."""
    torch.manual_seed(0)  # identical initial weights in every mode
    cfg = compose_config([f"agent={agent_name}", *TINY, *overrides])
    agent = hydra.utils.instantiate(cfg.agent.model, obs_shape=OBS, action_shape=(2,))
    apply_execution(agent, channels_last=channels_last, compile=compile)
    names = {p: n for n, p in agent.named_parameters()}
    grads: dict[str, torch.Tensor] = {}

    def record_grads(opt: torch.optim.Optimizer, args, kwargs) -> None:
        for group in opt.param_groups:
            for p in group["params"]:
                if p.grad is not None:
                    grads[names[p]] = p.grad.detach().float().clone()

    make_optimizers = agent.configure_optimizers

    def configure_optimizers():
        optimizers = make_optimizers()
        for opt in optimizers:
            opt.register_step_pre_hook(record_grads)
        return optimizers

    agent.configure_optimizers = configure_optimizers
    first_conv = next(m for m in agent.encoder.modules() if isinstance(m, torch.nn.Conv2d))
    assert first_conv.weight.is_contiguous(memory_format=torch.channels_last) == channels_last
    seen: dict[str, torch.Tensor] = {}

    def keep_first_output(module, inputs, out) -> None:  # returns None: output unchanged
        seen.setdefault("out", out.detach())

    first_conv.register_forward_hook(keep_first_output)
    trainer = L.Trainer(
        max_epochs=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        accelerator="cpu",
        precision=precision,
    )
    torch.manual_seed(1)  # the same shifts and exploration noise in every mode
    batch = random_batch(OBS, 2, batch_size=BATCH, seed=3)
    graphs_before = torch._dynamo.utils.counters["stats"]["unique_graphs"]
    trainer.fit(agent, DataLoader(Batches([batch]), batch_size=None))
    compiled = torch._dynamo.utils.counters["stats"]["unique_graphs"] - graphs_before
    assert (compiled > 0) == compile  # torch.compile really ran (or really did not)
    return agent._last_logged, grads, seen["out"]


def _rel_norm(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm())


def _cosine(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(torch.nn.functional.cosine_similarity(a.flatten(), b.flatten(), dim=0))


def _flat(grads: dict[str, torch.Tensor]) -> torch.Tensor:
    return torch.cat([grads[n].flatten() for n in sorted(grads)])


@pytest.fixture(scope="module")
def reference():
    return {name: _one_update(name, "32-true", False) for name in LOSSES}


# torch.compile runs inductor's C++ compiler (~20-35 s a case here): a system test, out of make test-fast
COMPILED = pytest.mark.system
MODE_PARAMS = [pytest.param(m, marks=COMPILED) if MODES[m][2] else m for m in MODES]


@pytest.mark.parametrize("mode", MODE_PARAMS)
@pytest.mark.parametrize("agent_name", list(LOSSES))
def test_fast_mode_matches_fp32_losses_and_gradients(agent_name, mode, reference):
    precision, channels_last, compile = MODES[mode]
    bf16 = precision == "bf16-mixed"
    ref_logged, ref_grads, ref_conv = reference[agent_name]
    logged, grads, conv_out = _one_update(agent_name, precision, channels_last, compile)

    # the mode really ran: bf16 conv outputs under autocast, NHWC activations with channels_last
    assert ref_conv.dtype == torch.float32 and ref_conv.is_contiguous()
    assert conv_out.dtype == (torch.bfloat16 if bf16 else torch.float32)
    assert conv_out.is_contiguous(memory_format=torch.channels_last) == channels_last

    for key in LOSSES[agent_name]:
        rel = 2e-2 if bf16 else 5e-5 if key == "train/actor_loss" else 1e-5
        assert logged[key] == pytest.approx(ref_logged[key], rel=rel), key

    assert set(grads) == set(ref_grads) and len(grads) > 10
    if agent_name == "shiftnorm":
        assert {"aug.mu", "aug.rho"} <= set(grads)  # the shift's gradients are compared too
    scale = _flat(ref_grads).norm()
    structurally_zero = {n for n, g in ref_grads.items() if g.norm() < 1e-6 * scale}
    assert structurally_zero <= {n for n in ref_grads if n.endswith(".bias")}
    for name in structurally_zero:
        assert grads[name].norm() < 1e-4 * scale, name
    compared = sorted(set(ref_grads) - structurally_zero)
    if bf16:
        worst = min(compared, key=lambda n: _cosine(grads[n], ref_grads[n]))
        assert _cosine(grads[worst], ref_grads[worst]) >= 0.9, worst
        # measured: DrQ-v2 0.06-0.10; ShiftNorm with view_mixing=per_view_norm 0.09-0.12 eager and
        # 0.21 with channels_last + compile (0.07 with features; fp32 + compile is exact, 0.0)
        assert _rel_norm(_flat(grads), _flat(ref_grads)) <= (0.25 if agent_name == "shiftnorm" else 0.15)
        if agent_name == "shiftnorm":
            # mu and sigma are a few % of the total gradient norm, so the overall bound cannot see a
            # wrong shift gradient: bound them on their own (measured 0.05-0.23 relative L2 in bf16)
            for name in ("aug.mu", "aug.rho"):
                assert _rel_norm(grads[name], ref_grads[name]) <= 0.35, name
    else:
        worst = max(compared, key=lambda n: _rel_norm(grads[n], ref_grads[n]))
        assert _rel_norm(grads[worst], ref_grads[worst]) <= 1e-4, worst


def test_fp32_update_is_reproducible_bit_for_bit():
    """The baseline the tolerances are measured against is itself exact (same seed, same numbers)."""
    a_logged, a_grads, _ = _one_update("shiftnorm", "32-true", False)
    b_logged, b_grads, _ = _one_update("shiftnorm", "32-true", False)
    assert a_logged == b_logged
    assert all(torch.equal(a_grads[n], b_grads[n]) for n in a_grads)


# --- Eq. 8 and Eq. 9 in bf16: each term's own gradient, which the overall bounds cannot see ---------
# Both terms are a few % of the gradients they reach (Eq. 9: 3.8% of mu's, 2.6% of rho's; Eq. 8 at the
# paper's lambda = 0.005: <1% of the encoder's), below bf16's rounding of the whole (7-13%), so a
# term dropped in bf16 alone passes every bound above (measured: mu's gradient 0.11 from fp32's
# without Eq. 9, within the 0.35 bound). Each term is checked on its own instead.
def _encoder_and_shift(grads: dict[str, torch.Tensor]) -> torch.Tensor:
    return torch.cat([grads[n].flatten() for n in sorted(grads) if n.startswith(("encoder.", "aug."))])


def test_bf16_computes_eq9s_own_gradient_on_mu_and_sigma():
    """Eq. 9's share: the gradient with it minus the gradient of the same update without it (the
    rest of that update is the same computation, BatchNorm's reduction included, so it cancels), in
    bf16 against fp32. Measured: 0.028 (mu) and 0.008 (rho) relative L2 (0.033 and 0.018 while eager
    bf16 took BatchNorm's own kernel); without Eq. 9 in bf16 the share is 0 (1.0)."""
    off = ("agent.model.use_batchstats_eq9=false",)
    shares = {}
    for precision in ("32-true", "bf16-mixed"):
        _, full, _ = _one_update("shiftnorm", precision, False)
        _, without, _ = _one_update("shiftnorm", precision, False, overrides=off)
        shares[precision] = {n: full[n] - without[n] for n in ("aug.mu", "aug.rho")}
    for name in ("aug.mu", "aug.rho"):
        exact, bf16 = shares["32-true"][name], shares["bf16-mixed"][name]
        assert exact.norm() > 0, name  # the term reaches mu and sigma at all
        assert _rel_norm(bf16, exact) <= 0.1, name


def test_bf16_computes_eq8s_gradient_on_the_encoder():
    """At lambda = 1 Eq. 8 is 37% of the encoder's and the shift's gradient (relative L2 of the
    gradient without it), which bf16's rounding (13%) cannot hide: bf16 stays within 0.25 of fp32;
    without Eq. 8 in bf16 it is 0.38 away (measured)."""
    lam = ("agent.model.lam=1.0",)
    _, exact, _ = _one_update("shiftnorm", "32-true", False, overrides=lam)
    _, bf16, _ = _one_update("shiftnorm", "bf16-mixed", False, overrides=lam)
    _, no_eq8, _ = _one_update(
        "shiftnorm", "32-true", False, overrides=(*lam, "agent.model.use_similarity_eq8=false")
    )
    assert _rel_norm(_encoder_and_shift(no_eq8), _encoder_and_shift(exact)) > 0.3  # Eq. 8 is visible here
    assert _rel_norm(_encoder_and_shift(bf16), _encoder_and_shift(exact)) <= 0.25
