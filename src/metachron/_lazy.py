"""Lazy package faces (PEP 562): a public name is imported from its home on first use.

A package that re-exports names of heavy submodules (xarray, scipy, numba) builds its
``__getattr__`` and ``__dir__`` here, so importing the package, or one light submodule of it,
does not load the others' dependencies (the command line's start-up, issue 20).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_face(
    package: str, namespace: dict[str, Any], homes: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` of ``package`` whose names live in the modules ``homes``.

    Parameters
    ----------
    package
        The package's ``__name__`` (for the error message).
    namespace
        The package's ``globals()``: a name is cached there once imported.
    homes
        Public name -> module that defines it.
    """

    def getattr_(name: str) -> Any:
        try:
            home = homes[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(home), name)
        namespace[name] = value
        return value

    def dir_() -> list[str]:
        return sorted(set(namespace) | set(homes))

    return getattr_, dir_
