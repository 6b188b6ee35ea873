"""The learners, one LightningModule each: DrQ-v2, ShiftNorm (Eq. 7-10: ``shiftnorm.py``), SAC, DDPG."""
