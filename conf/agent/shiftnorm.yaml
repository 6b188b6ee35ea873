# ShiftNorm, "with all" (F.5): DrQ-v2's backbone (inherited from drqv2.yaml: Table 3's shared values)
# plus the learnable shift and both regularizers. Values from Table 3 / F.1 unless marked "choice".
defaults:
  - drqv2
  - _self_

name: shiftnorm

model:
  _target_: shiftnorm.agents.shiftnorm.ShiftNorm
  aug_lr: 2.0e-6  # Table 3 / F.1 augmentation learning rate, for mu and sigma
  # choice: sgd = Algorithm 2 lines 24-25's plain step mu <- mu - lr * grad (F.1 names Adam only for the
  # policy and Q-function networks); adam moves each of mu, sigma by at most ~aug_lr units per update.
  # The step is on rho (sigma = softplus(rho)): sigma's is sigmoid(rho)^2 ~ 0.85x line 25's at sigma_0
  aug_optimizer: sgd
  # choice: the unit mu and sigma live in (the paper does not say), so how far one step moves them:
  # pixels, or normalized = grid_sample's coordinates, where DrQ-v2 adds its shift (1 unit = 46 px at
  # 84 + 2*4). Logged aug/* values are pixels either way. README's choices table; docs/shift-units.md
  shift_units: pixels
  mu_init: 0.0  # mu_0 (pixels)
  # choice: sigma_0 = std of DrQ-v2's uniform integer shift on {-4..4}, sqrt(80/12) = 2.582 px; the paper gives none
  sigma_init: 2.581988897
  num_views: 2  # choice: K shifted views mixed per observation (Section 2.4 gives no K)
  # choice: where the K views are mixed (Theorem 2.2 / §2.4 do not say). per_view_norm: the trunks'
  # BatchNorm normalizes each view, then the views are averaged before tanh, so its running statistics
  # are those of single views, as acting sees; features: average encoder features before the trunk
  view_mixing: per_view_norm
  act_with_mean_shift: true  # Algorithm 2 line 9: act on the observation shifted by mu (sigma = 0)
  use_similarity_eq8: true
  use_batchstats_eq9: true
  alpha: 0.01  # Table 3: weight of the batch-statistics regularizer R (Eq. 9) in Eq. 10
  lam: 0.005  # Table 3: lambda, weight of the similarity loss L (Eq. 8) in Eq. 10
  similarity_dim: 128  # Table 3
  similarity_predictor: false  # choice: Eq. 8 has no BYOL predictor; true adds MLP(128, hidden, 128)
  momentum_tau: 1.0e-4  # Table 3 / F.1: tau_m
  batchstats_grad_to_encoder: false  # choice: Eq. 9 is written R_omega, so it moves only mu, sigma
  # choice: rate of the running average of unshifted statistics that is Eq. 9's E(.|X) (paper gives none)
  batchstats_ref_rate: 0.01
  update_bn_mode: train  # choice: BatchNorm on batch statistics in every forward of an update
