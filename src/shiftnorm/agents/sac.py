"""Pixel SAC (Haarnoja et al., 2018) as in SAC-AE (Yarats et al., 2019) and DrQ (Kostrikov et al., 2020).

No augmentation. One ``training_step`` is one SAC update: the critic (and the conv encoder) on a
1-step soft clipped double-Q target from the target critic and its own target encoder; then, every
``actor_update_every_steps`` env steps, the tanh-Gaussian actor on detached encoder features and
the temperature alpha toward the target entropy; every ``critic_target_update_every_steps`` env
steps, the soft update of both target networks. The periods count env steps (SAC-AE's and DrQ's
``step % freq == 0``), so the module keeps no counter and resumes exactly.

Shared with DrQ-v2 (not copied): the conv encoder, the critic (LayerNorm trunk + twin Q MLPs), the
MLP and weight init, ``soft_update``, the acting and logging base. The actor's own trunk reads the
critic-trained encoder's detached features: SAC-AE's and DrQ's tied conv layers.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import Normal

from shiftnorm.agents.online import OnlineAgent, evaluation_mode, soft_update
from shiftnorm.nets.actor_critic import Critic, GaussianActor
from shiftnorm.nets.encoder import ConvEncoder


def tanh_gaussian_log_prob(u: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(a | s) of a = tanh(u), u ~ N(mu, exp(log_std)), summed over action dims -> (B, 1).

    Change of variables (SAC, Haarnoja et al. 2018, App. C): log N(u; mu, std) - sum log(1 - tanh(u)^2),
    with log(1 - tanh(u)^2) written in its stable form 2 (log 2 - u - softplus(-2u)), as DrQ's TanhTransform.
    """
    log_normal = Normal(mu, log_std.exp()).log_prob(u).sum(-1, keepdim=True)
    log_det_jacobian = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return log_normal - log_det_jacobian.sum(-1, keepdim=True)


def tanh_gaussian_sample(mu: torch.Tensor, log_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A reparameterized action a = tanh(mu + std * eps) and its log-probability (B, 1)."""
    u = mu + log_std.exp() * torch.randn_like(mu)
    return torch.tanh(u), tanh_gaussian_log_prob(u, mu, log_std)


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """J(alpha) = E[alpha * (-log pi(a|s) - H_target)], the policy term held fixed (SAC-AE, DrQ).

    Its gradient in log alpha is alpha * (H - H_target) with H = E[-log pi]: alpha falls while the
    policy's entropy is above the target and rises while it is below.
    """
    return (log_alpha.exp() * (-log_prob - target_entropy).detach()).mean()


class SAC(OnlineAgent):
    def __init__(
        self,
        obs_shape: tuple[int, int, int],
        action_shape: tuple[int],
        lr: float,
        feature_dim: int,
        hidden_dim: int,
        critic_target_tau: float,
        encoder_target_tau: float,
        critic_target_update_every_steps: int,
        actor_update_every_steps: int,
        init_temperature: float,
        alpha_lr: float,
        alpha_betas: tuple[float, float],
        log_std_bounds: tuple[float, float],
        target_entropy: float | None,
        num_expl_steps: int,
        log_every_frames: int = 1000,
    ) -> None:
        super().__init__(log_every_frames=log_every_frames)
        self.save_hyperparameters(logger=False)
        action_dim = action_shape[0]
        self.lr = lr
        self.critic_target_tau = critic_target_tau
        self.encoder_target_tau = encoder_target_tau
        self.critic_target_update_every_steps = critic_target_update_every_steps
        self.actor_update_every_steps = actor_update_every_steps
        self.alpha_lr = alpha_lr
        self.alpha_betas = tuple(float(b) for b in alpha_betas)
        self.target_entropy = -float(action_dim) if target_entropy is None else float(target_entropy)
        self.num_expl_steps = num_expl_steps

        self.encoder = ConvEncoder(obs_shape)
        repr_dim = self.encoder.repr_dim
        self.actor = GaussianActor(repr_dim, action_dim, feature_dim, hidden_dim, tuple(log_std_bounds))
        self.critic = Critic(repr_dim, action_dim, feature_dim, hidden_dim)
        self.encoder_target = copy.deepcopy(self.encoder).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(init_temperature)))

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.exp()

    def configure_optimizers(self) -> list[torch.optim.Optimizer]:
        return [
            torch.optim.Adam(self.encoder.parameters(), lr=self.lr),
            torch.optim.Adam(self.critic.parameters(), lr=self.lr),
            torch.optim.Adam(self.actor.parameters(), lr=self.lr),
            torch.optim.Adam([self.log_alpha], lr=self.alpha_lr, betas=self.alpha_betas),
        ]

    @torch.no_grad()
    def act(self, obs: np.ndarray, env_step: int, eval_mode: bool) -> np.ndarray:
        with evaluation_mode(self):
            mu, log_std = self.actor(self.encoder(self._obs_tensor(obs)))
        if eval_mode:
            action = torch.tanh(mu)  # the mode of the squashed policy's pre-tanh Gaussian
        elif env_step < self.num_expl_steps:
            action = torch.empty_like(mu).uniform_(-1.0, 1.0)
        else:
            action, _ = tanh_gaussian_sample(mu, log_std)
        return action[0].float().cpu().numpy()

    def critic_loss(
        self, features, action, reward, discount, next_h, next_h_target
    ) -> tuple[torch.Tensor, dict]:
        """(Q1(s, a) - y)^2 + (Q2(s, a) - y)^2, y = r + gamma * (min(Q1', Q2')(s', a') - alpha log pi(a'|s')).

        a' ~ pi(.|s') is sampled on the online encoder's features ``next_h``; the target critic reads
        the target encoder's ``next_h_target``. ``discount`` is the sampler's gamma^n (n = 1 here); with
        n > 1 the entropy bonus of the intermediate steps would be missing from y.
        """
        with torch.no_grad():
            next_action, next_log_prob = tanh_gaussian_sample(*self.actor(next_h))
            target_q1, target_q2 = self.critic_target(next_h_target, next_action)
            target_v = torch.min(target_q1, target_q2) - self.alpha.detach() * next_log_prob
            target_q = reward + discount * target_v
        q1, q2 = self.critic.heads(features, action)
        loss = F.mse_loss(q1, target_q) + F.mse_loss(q2, target_q)
        return loss, {"train/critic_q": q1.mean(), "train/critic_target_q": target_q.mean()}

    def actor_loss(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """E[alpha log pi(a|s) - min(Q1, Q2)(s, a)], a reparameterized; returns the loss and log pi."""
        action, log_prob = tanh_gaussian_sample(*self.actor(h))
        q1, q2 = self.critic(h, action)
        return (self.alpha.detach() * log_prob - torch.min(q1, q2)).mean(), log_prob

    def training_step(self, dataloader_iter: Iterator) -> None:
        batch = self.next_batch(dataloader_iter)
        encoder_opt, critic_opt, actor_opt, alpha_opt = self.optimizers()

        # critic and encoder: the encoder is trained by the critic's loss only
        h = self.encoder(batch.obs.float())
        with torch.no_grad():
            next_obs = batch.next_obs.float()
            next_h, next_h_target = self.encoder(next_obs), self.encoder_target(next_obs)
        critic_loss, critic_info = self.critic_loss(
            self.critic.trunk(h), batch.action, batch.reward, batch.discount, next_h, next_h_target
        )
        encoder_opt.zero_grad(set_to_none=True)
        critic_opt.zero_grad(set_to_none=True)
        self.manual_backward(critic_loss)
        critic_opt.step()
        encoder_opt.step()
        metrics = {
            "train/critic_loss": critic_loss.detach(),
            "train/batch_reward": batch.reward.mean(),
            **critic_info,
        }

        if batch.env_steps % self.actor_update_every_steps == 0:
            # actor on detached features, then the temperature on the same sampled actions
            actor_loss, log_prob = self.actor_loss(h.detach())
            actor_opt.zero_grad(set_to_none=True)
            self.manual_backward(actor_loss)
            actor_opt.step()

            alpha_loss = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
            alpha_opt.zero_grad(set_to_none=True)
            self.manual_backward(alpha_loss)
            alpha_opt.step()
            metrics |= {
                "train/actor_loss": actor_loss.detach(),
                "train/alpha_loss": alpha_loss.detach(),
                "train/alpha": self.alpha.detach(),
                "train/entropy": -log_prob.detach().mean(),
            }

        if batch.env_steps % self.critic_target_update_every_steps == 0:
            # SAC-AE's split: the Q heads at critic_tau; its encoder, which holds the fc + LayerNorm
            # that sit here in critic.trunk, at encoder_tau (pytorch_sac_ae sac_ae.py, update)
            soft_update(self.critic_target.q1, self.critic.q1, self.critic_target_tau)
            soft_update(self.critic_target.q2, self.critic.q2, self.critic_target_tau)
            soft_update(self.critic_target.trunk, self.critic.trunk, self.encoder_target_tau)
            soft_update(self.encoder_target, self.encoder, self.encoder_target_tau)

        self.record(metrics, batch.frames)
