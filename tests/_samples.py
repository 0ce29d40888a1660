"""Comparison of ensemble sample datasets (shared by the resume and kill tests)."""

from __future__ import annotations

from typing import Any

#: Attributes that differ between two computations of the same sample.
VOLATILE = frozenset({"wall_seconds", "checksum"})


def assert_same_sample(a: Any, b: Any, *, by_repr: bool = False) -> None:
    """Every array of sample dataset ``b`` bit for bit in ``a``; every attribute but
    :data:`VOLATILE` equal (``by_repr``: equal as ``repr``, so that a NaN equals itself)."""
    for name in b.variables:
        assert a[name].values.tobytes() == b[name].values.tobytes(), name
    key = repr if by_repr else (lambda value: value)
    assert {k: key(v) for k, v in a.attrs.items() if k not in VOLATILE} == {
        k: key(v) for k, v in b.attrs.items() if k not in VOLATILE}
