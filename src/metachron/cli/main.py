"""Entry point of the ``metachron`` command: one sub-command per module of this package.

Each module in :data:`COMMANDS` exposes ``add_parser(subparsers)`` and ``run(args) -> int``.
User errors (:class:`~metachron.errors.MetachronError`) are reported in one line on stderr
with exit status 2 and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from metachron import __version__
from metachron.errors import MetachronError

#: Sub-command modules, in the order ``metachron --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "demo",
    "simulate",
    "analyze",
    "plot",
    "stability",
    "phase_model",
    "phase_reduce",
    "ensemble",
    "reproduce",
    "twisted",
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors point to the relevant ``--help``."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n(see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every sub-command registered."""
    parser = _Parser(
        prog="metachron",
        description=(
            "Simulate and analyse hydrodynamic synchronization and metachronal waves in "
            "arrays of beating flagella (Wakahara & Uchida)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"metachron {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    subparsers.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"metachron.cli.{name}")
        module.add_parser(subparsers)
    return parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:  # let the sub-command report it, so the message points to its own --help
        sub = _subparsers(parser)[args.command]
        sub.error(f"unrecognized arguments: {' '.join(extras)}")
    try:
        status: int = args.func(args)
    except MetachronError as exc:
        print(f"metachron {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"metachron {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"metachron {args.command}: interrupted", file=sys.stderr)
        return 130
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
