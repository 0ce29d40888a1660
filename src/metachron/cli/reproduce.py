"""``metachron reproduce``: the paper's Figs. 2-5, movies and report (being written)."""

from __future__ import annotations

import argparse

from metachron.errors import MetachronError


def add_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``reproduce``."""
    p = subparsers.add_parser("reproduce", help="reproduce the paper's figures (in progress)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``metachron reproduce``."""
    raise MetachronError("reproduce is not available yet")
