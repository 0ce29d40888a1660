"""Time-steppers for Eq. (1), registered by name.

``paper``
    Explicit Euler, the paper's scheme (dt = 1e-5).
``sbdf2`` (default)
    Second-order IMEX BDF: linear part implicit in the coupling's mode basis.
``sbdf3``
    Third-order IMEX BDF: fewer steps than sbdf2 for the same accuracy, fused like it.
``imex-euler``
    First-order IMEX Euler.
``sbdf2-adaptive``
    SBDF2 with sub-steps chosen from a local error estimate (``dt`` is the loop's step).
"""

from metachron.schemes import adaptive, explicit, imex
from metachron.schemes.base import Stepper, get_scheme, register, scheme_names

DEFAULT_SCHEME = "sbdf2"

__all__ = [
    "DEFAULT_SCHEME",
    "Stepper",
    "adaptive",
    "explicit",
    "get_scheme",
    "imex",
    "register",
    "scheme_names",
]
