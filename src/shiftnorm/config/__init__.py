"""A run's configuration: keys declared (``keys``), conf/ composed (``compose``), checked (``validate``)."""
