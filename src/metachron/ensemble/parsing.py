"""Parsers of the ensemble's command-line lists: ``--n-flagella 10,30,50``, ``--bc open``,
``--shape 8x8,16x16``."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from metachron.errors import ParameterError
from metachron.lattice import parse_shape
from metachron.params import ARRAY_BOUNDARIES


def parse_int_list(name: str, text: str | Iterable[int]) -> tuple[int, ...]:
    """Parse ``"10,30,50"`` into ``(10, 30, 50)``; a malformed list raises ParameterError."""
    if not isinstance(text, str):
        return tuple(int(v) for v in text)
    items = [s.strip() for s in text.split(",")]
    if not text.strip() or any(not s for s in items):
        raise ParameterError(name, text, "a comma-separated list of integers, e.g. 10,30,50")
    out: list[int] = []
    for s in items:
        try:
            out.append(int(s))
        except ValueError:
            raise ParameterError(name, text,
                                 f"a comma-separated list of integers ({s!r} is not one)") from None
    return tuple(out)


def parse_bc_list(text: str | Sequence[str]) -> tuple[str, ...]:
    """Parse ``"periodic"``, ``"open"`` or ``"periodic,open"``."""
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
    if not items or any(s not in ARRAY_BOUNDARIES for s in items) or len(set(items)) != len(items):
        raise ParameterError("--bc", text, "periodic, open, or periodic,open")
    return tuple(items)


def parse_shape_list(text: str) -> tuple[tuple[int, int], ...]:
    """Parse ``"8x8,16x16"`` into ``((8, 8), (16, 16))``; a malformed list raises
    ParameterError (naming ``--shape``)."""
    items = [s.strip() for s in str(text).split(",")]
    if not str(text).strip() or any(not s for s in items):
        raise ParameterError("--shape", text, "a comma-separated list of ROWSxCOLS, e.g. 8x8,16x16")
    shapes = tuple(parse_shape(s) for s in items)
    if len(set(shapes)) != len(shapes):
        raise ParameterError("--shape", text, "each shape may be given only once")
    return shapes
