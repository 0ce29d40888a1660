"""Re-export of :mod:`metachron.statistics` (the one copy), kept so existing imports work."""

from metachron.statistics import Z95, mean_and_error, sign_balance_p, wilson_interval

__all__ = ["Z95", "mean_and_error", "sign_balance_p", "wilson_interval"]
