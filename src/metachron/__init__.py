"""metachron: synchronization and metachronal waves in arrays of beating flagella.

A direct numerical simulation of the elastohydrodynamic array model of Wakahara & Uchida
(Eq. 1), the observables of its synchronized states, and the phase-reduction theory that
explains them.

Importing this package loads nothing else (``__version__`` is read on first use), so a command
or a script pays only for the modules it imports (docs/benchmarks.md, start-up).
"""

from typing import Any

__all__ = ["__version__"]


def _read_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("metachron")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "0.0.0+unknown"


def __getattr__(name: str) -> Any:
    if name == "__version__":
        value = _read_version()
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
