"""metachron: synchronization and metachronal waves in arrays of beating flagella.

A direct numerical simulation of the elastohydrodynamic array model of Wakahara & Uchida
(Eq. 1), the observables of its synchronized states, and the phase-reduction theory that
explains them.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("metachron")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
