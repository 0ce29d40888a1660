"""Entry point of the ``metachron`` command: one sub-command per module of this package.

Each module in :data:`COMMANDS` exposes ``HELP`` (its one-line summary), ``add_parser(subparsers)``
and ``run(args) -> int``. User errors (:class:`~metachron.errors.MetachronError`) are reported in
one line on stderr with exit status 2 and no traceback.

Start-up is kept short (docs/benchmarks.md): a command module imports only ``argparse`` and
light metachron modules at its top and the numerical stack inside ``run``, after validating its
options; ``main`` builds the full options of the one command named on the command line, and only
the one-line summaries of the others.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence
from typing import Any

from metachron.errors import Interrupted, MetachronError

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
    "sweep",
    "reproduce",
    "twisted",
    "chevron",
)

#: Commands that may use Dask (their ``--scheduler``); the others never do.
DASK_COMMANDS = frozenset({"ensemble", "sweep", "reproduce"})


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors point to the relevant ``--help``.

    Values such as ``-1e-3``, ``-inf`` and ``-nan`` are read as numbers (argparse's own rule
    knows only ``-1`` and ``-.5``), so that ``--dt -1e-3`` is refused by the range check that
    names the option, not as "expected one argument".
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n(see '{self.prog} --help')\n")


class _Version(argparse.Action):
    """``--version``: the installed version, read only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="show the version and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        from metachron import __version__

        print(f"metachron {__version__}")
        parser.exit()


def _module_name(command: str) -> str:
    return command.replace("-", "_")


def _command_in(argv: Sequence[str]) -> str | None:
    """The sub-command named in ``argv`` (its first word that is not an option), if known."""
    for word in argv:
        if not word.startswith("-"):
            return word if _module_name(word) in COMMANDS else None
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser, every sub-command registered.

    Parameters
    ----------
    only
        A command name (as typed, e.g. ``"phase-model"``): register its options only, and the
        other commands by their summary (what ``main`` needs). None: every command's options.
    """
    parser = _Parser(
        prog="metachron",
        description=(
            "Simulate and analyse hydrodynamic synchronization and metachronal waves in "
            "arrays of beating flagella (Wakahara & Uchida)."
        ),
    )
    parser.add_argument("--version", action=_Version)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    subparsers.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"metachron.cli.{name}")
        if only is None or _module_name(only) == name:
            module.add_parser(subparsers)
        else:
            subparsers.add_parser(name.replace("_", "-"), help=module.HELP, add_help=False)
    return parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


#: Exit status of a command whose reader closed its output (``| head``): 128 + SIGPIPE, as a
#: shell reports for a process killed by the signal.
CLOSED_PIPE_STATUS = 141


def _closed_pipe() -> int:
    """Leave quietly when the reader of stdout has gone (``metachron ... --json | head``).

    The unflushed rest of stdout is discarded: stdout is pointed at the null device, so the
    interpreter's final flush does not raise a second ``BrokenPipeError`` (the recipe of the
    Python documentation, "Note on SIGPIPE").
    """
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a file descriptor (captured, replaced)
        pass
    return CLOSED_PIPE_STATUS


def hide_dask() -> None:
    """Make ``import dask`` and ``import distributed`` fail in this process, if not imported.

    xarray, when Dask is installed, imports ``dask`` and ``dask.array`` on its first variable
    (to recognise Dask arrays) and ``dask.distributed`` on every netCDF write (to look for a
    Dask scheduler): 0.3 s of CPU that a command which never uses Dask does not need
    (docs/benchmarks.md, "Start-up latency"). xarray then caches Dask as absent for the rest
    of the process, so this is done only for such a command run as its own process
    (:func:`main` with ``argv`` None), never by a Python caller.
    """
    for name in ("dask", "distributed"):
        sys.modules.setdefault(name, None)  # type: ignore[arg-type]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Called with ``argv`` None (the ``metachron`` program), a command that never uses Dask
    runs with it hidden (:func:`hide_dask`).
    """
    own_process = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    command = _command_in(argv)
    if own_process and command is not None and _module_name(command) not in DASK_COMMANDS:
        hide_dask()
    parser = build_parser(only=command or "")
    args, extras = parser.parse_known_args(argv)
    if extras:  # let the sub-command report it, so the message points to its own --help
        sub = _subparsers(parser)[args.command]
        sub.error(f"unrecognized arguments: {' '.join(extras)}")
    try:
        status: int = args.func(args)
    except Interrupted as exc:  # the work so far is in a checkpoint; exit as the signal asks
        print(f"metachron {args.command}: {exc}", file=sys.stderr)
        return 128 + exc.signum
    except MetachronError as exc:
        print(f"metachron {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return _closed_pipe()
    except OSError as exc:
        print(f"metachron {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"metachron {args.command}: interrupted", file=sys.stderr)
        return 130
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
