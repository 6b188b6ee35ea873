"""The replay buffer: frame storage, n-step sampling with frame-stack reconstruction, the on-disk archive."""
