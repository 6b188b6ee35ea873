"""ShiftNorm: DrQ-v2 with a learnable shift G(mu, sigma) and its two regularizers (Sections 2.3-2.5).

One ``training_step`` follows Algorithm 2: the encoder, critic (+ projector) and the shift (mu, sigma)
descend the total objective (Eq. 10) built from the critic TD loss (Eq. 7), the BYOL similarity
(Eq. 8) and the batch-statistics regularizer (Eq. 9); then the momentum encoder, the actor (as in
DrQ-v2) and the target critic are updated.

Choices where the paper is silent or ambiguous (each exposed in conf/agent/shiftnorm.yaml):
- g_xi = conv encoder + critic trunk (the 50-d state the critic reads); f_xi = MLP(50, hidden, 128)
  with ReLU (A.2 suggests "ReLU and MLP"); no BYOL predictor by default (Eq. 8 has none).
- Eq. 9 reads each conv layer's BatchNorm *input* (post-ReLU), per channel, for all K*B shifted
  images; E(.|X) over "the overall observations" is a running average (rate ``batchstats_ref_rate``)
  of the same statistics on *unshifted* observations (``UnshiftedStatsReference``), fed by a no-grad
  forward of the online encoder that leaves BatchNorm's buffers alone. Its gradient reaches only
  mu, sigma (Eq. 9 is written R_omega).
- K shifted views are encoded in one pass and mixed in the trunks (Theorem 2.2's E_{x'}[.] over
  views): ``view_mixing`` says whether BatchNorm sees view-averaged features or single views
  (nets/actor_critic.BatchNormTrunk); the default, per_view_norm, normalizes each view as acting does.
- mu, sigma follow ``aug_optimizer``: sgd (default), the plain step of Algorithm 2 lines 24-25 (F.1
  names Adam for the policy and Q-function networks only), or adam. The step is taken on mu and on
  rho (sigma = softplus(rho)), so sigma's own step is sigmoid(rho)^2 ~ 0.85x line 25's at sigma_0.
- BatchNorm modes: acting and evaluation use running statistics (eval mode); every forward inside
  an update, the target and the momentum networks included, uses batch statistics (train mode) by
  default. Target and momentum networks average the BatchNorm buffers as they average weights.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator

import torch
import torch.nn.functional as F
from torch import nn

from shiftnorm.agents.drqv2 import DrQV2
from shiftnorm.agents.merged_backward import backward_merged_at_first_conv
from shiftnorm.agents.online import evaluation_mode, soft_update
from shiftnorm.aug.learnable_shift import LearnableShift
from shiftnorm.data.batch import Batch
from shiftnorm.nets.actor_critic import BatchNormTrunk, mlp
from shiftnorm.nets.encoder import BatchNormConvEncoder, FirstConv

LayerStats = list[tuple[torch.Tensor, torch.Tensor]]  # per conv layer: channel means, variances
AUG_OPTIMIZERS = ("sgd", "adam")


def similarity_loss_eq8(online: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 8 (BYOL): ||f(g(x'_t)) - f~(g~(x_t))||^2 of the L2-normalized projections = 2 - 2 cos."""
    return (2.0 - 2.0 * F.cosine_similarity(online, target.detach(), dim=-1)).mean()


def batchstats_regularizer_eq9(shifted: LayerStats, reference: LayerStats) -> torch.Tensor:
    """Eq. 9: sum_l ||mu_l(x') - E[mu_l(x)|X]||_2 + sum_l ||sigma_l^2(x') - E[sigma_l^2(x)|X]||_2.

    ``shifted`` holds per conv layer l the shifted batch's channel means and variances, ``reference``
    the running estimate of their expectation over unshifted observations X.
    """
    terms = [
        torch.linalg.vector_norm(mean - ref_mean) + torch.linalg.vector_norm(var - ref_var)
        for (mean, var), (ref_mean, ref_var) in zip(shifted, reference, strict=True)
    ]
    return torch.stack(terms).sum()


class UnshiftedStatsReference(nn.Module):
    """E(mu_l(x)|X) and E(sigma_l^2(x)|X) of Eq. 9: running per-channel means and variances of each
    conv layer's BatchNorm input over unshifted observations, averaged at ``rate`` per update (the
    paper gives no rate). The first batch initializes them; they are buffers, saved in checkpoints.
    """

    def __init__(self, num_layers: int, channels: int, rate: float) -> None:
        super().__init__()
        if not 0.0 < rate <= 1.0:
            raise ValueError(f"batchstats_ref_rate must be in (0, 1], got {rate}")
        self.rate = rate
        self.register_buffer("mean", torch.zeros(num_layers, channels))
        self.register_buffer("var", torch.ones(num_layers, channels))
        self.register_buffer("initialized", torch.zeros((), dtype=torch.bool))

    @torch.no_grad()
    def update(self, unshifted: LayerStats) -> None:
        batch_mean = torch.stack([m for m, _ in unshifted]).to(self.mean.dtype)
        batch_var = torch.stack([v for _, v in unshifted]).to(self.var.dtype)
        weight = torch.where(self.initialized, self.rate, 1.0).to(self.mean.dtype)  # no host sync
        self.mean.lerp_(batch_mean, weight)
        self.var.lerp_(batch_var, weight)
        self.initialized.fill_(True)

    def stats(self) -> LayerStats:
        return list(zip(self.mean.unbind(0), self.var.unbind(0), strict=True))


def total_objective_eq10(
    critic_eq7: torch.Tensor,
    batchstats_eq9: torch.Tensor | None,
    similarity_eq8: torch.Tensor | None,
    alpha: float,
    lam: float,
) -> torch.Tensor:
    """Eq. 10: J = J_Q + alpha * R + lambda * L; a switched-off term (None) contributes nothing."""
    total = critic_eq7
    if batchstats_eq9 is not None:
        total = total + alpha * batchstats_eq9
    if similarity_eq8 is not None:
        total = total + lam * similarity_eq8
    return total


def momentum_update(target: nn.Module, online: nn.Module, tau_m: float) -> None:
    """xi_bar <- (1 - tau_m) * xi_bar + tau_m * xi (Lemma 2.2, Algorithm 2 line 29)."""
    soft_update(target, online, tau_m)


class ShiftNorm(DrQV2):
    def __init__(
        self,
        obs_shape: tuple[int, int, int],
        action_shape: tuple[int],
        lr: float,
        feature_dim: int,
        hidden_dim: int,
        critic_target_tau: float,
        stddev_schedule: dict,
        stddev_clip: float,
        num_expl_steps: int,
        shift_pad: int,
        aug_lr: float,
        aug_optimizer: str,
        mu_init: float,
        sigma_init: float,
        num_views: int,
        view_mixing: str,
        act_with_mean_shift: bool,
        use_similarity_eq8: bool,
        use_batchstats_eq9: bool,
        alpha: float,
        lam: float,
        similarity_dim: int,
        similarity_predictor: bool,
        momentum_tau: float,
        batchstats_grad_to_encoder: bool,
        batchstats_ref_rate: float,
        update_bn_mode: str = "train",
        log_every_frames: int = 1000,
        shift_units: str = "pixels",
    ) -> None:
        if aug_optimizer not in AUG_OPTIMIZERS:
            raise ValueError(f"aug_optimizer={aug_optimizer!r}: allowed 'sgd' or 'adam'")
        if update_bn_mode not in ("train", "eval"):
            raise ValueError(f"update_bn_mode={update_bn_mode!r}: allowed 'train' or 'eval'")
        if num_views < 1:
            raise ValueError(f"num_views must be >= 1, got {num_views}")
        self._shift_init = (mu_init, sigma_init)
        self.shift_units = shift_units  # read by make_aug, inside DrQ-v2's constructor
        self._image_size = obs_shape[-1]
        self.view_mixing = view_mixing  # read by make_trunk, inside DrQ-v2's constructor
        super().__init__(  # by keyword: a parameter added to DrQ-v2 cannot shift these silently
            obs_shape=obs_shape,
            action_shape=action_shape,
            lr=lr,
            feature_dim=feature_dim,
            hidden_dim=hidden_dim,
            critic_target_tau=critic_target_tau,
            stddev_schedule=stddev_schedule,
            stddev_clip=stddev_clip,
            num_expl_steps=num_expl_steps,
            shift_pad=shift_pad,
            log_every_frames=log_every_frames,
        )
        self.save_hyperparameters(logger=False)
        self.aug_lr = aug_lr
        self.aug_optimizer = aug_optimizer
        self.num_views = num_views
        self.act_with_mean_shift = act_with_mean_shift
        self.use_similarity_eq8 = use_similarity_eq8
        self.use_batchstats_eq9 = use_batchstats_eq9
        self.alpha, self.lam = alpha, lam
        self.momentum_tau = momentum_tau
        self.batchstats_grad_to_encoder = batchstats_grad_to_encoder
        self.update_bn_mode = update_bn_mode
        if use_batchstats_eq9:
            self.batchstats_reference = UnshiftedStatsReference(
                len(self.encoder.norms), self.encoder.num_filters, batchstats_ref_rate
            )
        if use_similarity_eq8:  # the projector and momentum networks exist only when Eq. 8 is on
            self.projector = mlp(feature_dim, hidden_dim, similarity_dim)
            self.predictor = (
                mlp(similarity_dim, hidden_dim, similarity_dim) if similarity_predictor else nn.Identity()
            )
            self.momentum_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
            self.momentum_trunk = copy.deepcopy(self.critic.trunk).requires_grad_(False)
            self.momentum_projector = copy.deepcopy(self.projector).requires_grad_(False)

    # F.3: BatchNorm encoder and trunks; Section 2.3: the learnable shift.
    def make_encoder(self, obs_shape: tuple[int, int, int]) -> nn.Module:
        return BatchNormConvEncoder(obs_shape)

    def make_trunk(self, repr_dim: int, feature_dim: int) -> nn.Module:
        return BatchNormTrunk(repr_dim, feature_dim, self.view_mixing)

    def make_aug(self, pad: int) -> nn.Module:
        mu_init, sigma_init = self._shift_init
        return LearnableShift(pad, mu_init, sigma_init, units=self.shift_units, image_size=self._image_size)

    def configure_optimizers(self) -> list[torch.optim.Optimizer]:
        critic_params = list(self.critic.parameters())
        if self.use_similarity_eq8:
            critic_params += list(self.projector.parameters()) + list(self.predictor.parameters())
        return [
            torch.optim.Adam(self.encoder.parameters(), lr=self.lr),
            torch.optim.Adam(critic_params, lr=self.lr),
            self.make_aug_optimizer(),
            torch.optim.Adam(self.actor.parameters(), lr=self.lr),
        ]

    def make_aug_optimizer(self) -> torch.optim.Optimizer:
        """mu, sigma at F.1's 2e-6: a plain gradient step (Algorithm 2 lines 24-25) or Adam."""
        if self.aug_optimizer == "sgd":
            return torch.optim.SGD(self.aug.parameters(), lr=self.aug_lr)
        return torch.optim.Adam(self.aug.parameters(), lr=self.aug_lr)

    def encode_for_acting(self, obs: torch.Tensor) -> torch.Tensor:
        """Algorithm 2 line 9: act on TRANSFORM(x_t) with sigma = 0, i.e. shifted by mu."""
        return self.encoder(self.aug.mean_shift(obs) if self.act_with_mean_shift else obs)

    def encode_views(
        self, obs: torch.Tensor, with_stats: bool = False
    ) -> tuple[torch.Tensor, LayerStats | None]:
        """K shifted views per observation encoded in one pass (Thm 2.2), mixed later by the trunks.

        Returns the features of every view (K, B, repr_dim) and, with ``with_stats``, the shifted
        batch's layer statistics for Eq. 9.
        """
        h, stats, _ = self.encode_views_cut(obs, with_stats, cut_at_first_conv=False)
        return h, stats

    def encode_views_cut(
        self, obs: torch.Tensor, with_stats: bool, cut_at_first_conv: bool
    ) -> tuple[torch.Tensor, LayerStats | None, FirstConv | None]:
        """``encode_views``, and with ``cut_at_first_conv`` (statistics included) the forward's cut at
        conv 1 for ``backward_merged_at_first_conv``."""
        views = self.aug.views(obs, self.num_views)  # (K*B, C, H, W), one shift per image
        first = None
        if cut_at_first_conv:
            h, stats, first = self.encoder(views, with_stats=True, cut_at_first_conv=True)
        elif with_stats:
            h, stats = self.encoder(views, with_stats=True)
        else:
            h, stats = self.encoder(views), None
        return h.view(self.num_views, obs.shape[0], -1), stats, first

    def batchstats_eq9(self, obs: torch.Tensor, shifted: LayerStats) -> torch.Tensor:
        """Eq. 9 of the shifted views' statistics against E(.|X), after X's running estimate takes in
        this batch's unshifted observations (a no-grad forward leaving BatchNorm's buffers alone)."""
        with torch.no_grad():
            _, unshifted = self.encoder(obs, with_stats=True, track_running=False)
        self.batchstats_reference.update(unshifted)
        return batchstats_regularizer_eq9(shifted, self.batchstats_reference.stats())

    def similarity_target(self, obs: torch.Tensor) -> torch.Tensor:
        """f~(g~(x_t)) of the momentum networks on the unshifted observation."""
        with torch.no_grad():
            return self.momentum_projector(self.momentum_trunk(self.momentum_encoder(obs)))

    def training_step(self, dataloader_iter: Iterator) -> None:
        """One update, as Algorithm 2: UpdateCritic (lines 17-29, with the shift), then UpdateActor."""
        batch = self.next_batch(dataloader_iter)
        stddev = self.stddev_schedule(batch.env_steps)
        self.set_target_bn_modes()
        h, losses, critic_info, first_conv = self.shift_objective_eq10(batch, stddev)
        grad_mu, grad_sigma = self.descend_eq10(losses, first_conv)
        if self.use_similarity_eq8:  # line 29
            momentum_update(self.momentum_encoder, self.encoder, self.momentum_tau)
            momentum_update(self.momentum_trunk, self.critic.trunk, self.momentum_tau)
            momentum_update(self.momentum_projector, self.projector, self.momentum_tau)
        actor_loss = self.update_actor(h.detach(), stddev)  # lines 31-37, exactly as DrQ-v2
        soft_update(self.critic_target, self.critic, self.critic_target_tau)  # line 28
        self.record_update(batch, losses, actor_loss, stddev, grad_mu, grad_sigma, critic_info)

    def set_target_bn_modes(self) -> None:
        """Target and momentum networks follow ``update_bn_mode`` (batch or running statistics)."""
        target_nets = [self.critic_target] + (
            [self.momentum_encoder, self.momentum_trunk] if self.use_similarity_eq8 else []
        )
        for net in target_nets:
            net.train(self.update_bn_mode == "train")

    def shift_objective_eq10(
        self, batch: Batch, stddev: float
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor | None], dict, FirstConv | None]:
        """Lines 17-23: Eq. 7 on the mixed shifted views x'_t, x'_{t+n}, Eq. 8 against the momentum
        networks on x_t, Eq. 9 from the same forward's statistics; returns every view's features,
        the losses, the critic's logs and the forward's cut at conv 1 (None when not merging)."""
        obs, next_obs = batch.obs.float(), batch.next_obs.float()
        h, stats, first_conv = self.encode_views_cut(
            obs, self.use_batchstats_eq9, cut_at_first_conv=self.merges_eq9_at_first_conv()
        )
        with torch.no_grad():
            if self.update_bn_mode == "train":
                next_h, _ = self.encode_views(next_obs)
            else:
                with evaluation_mode(self.encoder):
                    next_h, _ = self.encode_views(next_obs)
        features = self.critic.trunk(h)
        loss_eq7, critic_info = self.critic_loss(
            features, batch.action, batch.reward, batch.discount, next_h, stddev
        )
        loss_eq8 = None
        if self.use_similarity_eq8:
            online = self.predictor(self.projector(features))
            loss_eq8 = similarity_loss_eq8(online, self.similarity_target(obs))
        loss_eq9 = self.batchstats_eq9(obs, stats) if self.use_batchstats_eq9 else None
        loss_eq10 = total_objective_eq10(loss_eq7, loss_eq9, loss_eq8, self.alpha, self.lam)
        losses = {"eq7": loss_eq7, "eq8": loss_eq8, "eq9": loss_eq9, "eq10": loss_eq10}
        return h, losses, critic_info, first_conv

    def merges_eq9_at_first_conv(self) -> bool:
        """Whether the update takes ``backward_merged_at_first_conv``: where Eq. 9 reaches mu, sigma
        alone, in fp32 (it runs conv 1's input gradient by hand, in the weights' dtype) and eager (a
        compiled encoder is one autograd node: its conv 1 output is no input of its statistics)."""
        return (
            self.use_batchstats_eq9
            and not self.batchstats_grad_to_encoder
            and not torch.is_autocast_enabled(self.device.type)
            and not self.encoder.compiled
        )

    def descend_eq10(
        self, losses: dict[str, torch.Tensor | None], first_conv: FirstConv | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Lines 24-27: mu, sigma, the encoder and the critic (+ projector) step on Eq. 10's gradient,
        except that R_omega (Eq. 9) reaches only mu, sigma unless ``batchstats_grad_to_encoder``.
        Returns the norms of the gradients that reached mu and sigma."""
        encoder_opt, critic_opt, aug_opt, _ = self.optimizers()
        encoder_opt.zero_grad(set_to_none=True)
        critic_opt.zero_grad(set_to_none=True)
        aug_opt.zero_grad(set_to_none=True)
        if first_conv is not None:
            without_eq9 = total_objective_eq10(losses["eq7"], None, losses["eq8"], self.alpha, self.lam)
            backward_merged_at_first_conv(
                self.alpha * losses["eq9"], without_eq9, first_conv, self.encoder, self.manual_backward
            )
        elif losses["eq9"] is not None and not self.batchstats_grad_to_encoder:
            aug_params = list(self.aug.parameters())
            grads_eq9 = torch.autograd.grad(
                self.alpha * losses["eq9"], aug_params, retain_graph=True, allow_unused=True
            )
            without_eq9 = total_objective_eq10(losses["eq7"], None, losses["eq8"], self.alpha, self.lam)
            self.manual_backward(without_eq9)
            for p, g in zip(aug_params, grads_eq9, strict=True):
                if g is not None:
                    p.grad = g if p.grad is None else p.grad + g
        else:
            self.manual_backward(losses["eq10"])
        grad_mu, grad_sigma = self.shift_gradients()
        critic_opt.step()
        encoder_opt.step()
        aug_opt.step()
        return grad_mu, grad_sigma

    def update_actor(self, h: torch.Tensor, stddev: float) -> torch.Tensor:
        """UpdateActor on detached features (the encoder learns from the critic only)."""
        actor_opt = self.optimizers()[3]
        actor_loss = self.actor_loss(h, stddev)
        actor_opt.zero_grad(set_to_none=True)
        self.manual_backward(actor_loss)
        actor_opt.step()
        return actor_loss

    def record_update(
        self,
        batch: Batch,
        losses: dict[str, torch.Tensor | None],
        actor_loss: torch.Tensor,
        stddev: float,
        grad_mu: torch.Tensor,
        grad_sigma: torch.Tensor,
        critic_info: dict,
    ) -> None:
        mu, sigma = self.aug.mu_px.detach(), self.aug.sigma.detach()  # pixels, whatever shift_units
        metrics = {
            "train/critic_loss": losses["eq7"].detach(),
            "train/loss_critic_eq7": losses["eq7"].detach(),
            "train/loss_total_eq10": losses["eq10"].detach(),
            "train/actor_loss": actor_loss.detach(),
            "train/batch_reward": batch.reward.mean(),
            "train/stddev": stddev,
            "aug/mu_x": mu[0],
            "aug/mu_y": mu[1],
            "aug/sigma_x": sigma[0],
            "aug/sigma_y": sigma[1],
            # how far the optimizer has moved the shift from (mu_0, sigma_0), in pixels
            "aug/mu_drift": torch.linalg.vector_norm(mu - self._shift_init[0]),
            "aug/sigma_drift": torch.linalg.vector_norm(sigma - self._shift_init[1]),
            "aug/grad_norm_mu": grad_mu,
            "aug/grad_norm_sigma": grad_sigma,
            **critic_info,
        }
        if losses["eq8"] is not None:
            metrics["train/loss_similarity_eq8"] = losses["eq8"].detach()
        if losses["eq9"] is not None:
            metrics["train/loss_batchstats_eq9"] = losses["eq9"].detach()
        self.record(metrics, batch.frames)

    def shift_gradients(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Norms of dJ/dmu and dJ/dsigma per pixel (sigma = softplus(rho), so dJ/dsigma = dJ/drho /
        sigmoid(rho); in normalized units, a pixel is 1/px_per_unit of a unit)."""
        zero = torch.zeros((), device=self.device)
        g_mu = self.aug.mu.grad
        g_rho = self.aug.rho.grad
        norm_mu = g_mu.norm() if g_mu is not None else zero
        norm_sigma = (g_rho / torch.sigmoid(self.aug.rho.detach())).norm() if g_rho is not None else zero
        if self.aug.px_per_unit != 1.0:
            norm_mu, norm_sigma = norm_mu / self.aug.px_per_unit, norm_sigma / self.aug.px_per_unit
        return norm_mu, norm_sigma
