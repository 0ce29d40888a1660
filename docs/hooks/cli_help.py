"""MkDocs hook: expand ``<!-- cli-help: COMMAND -->`` into ``metachron COMMAND --help``.

The command-line page of the guide is generated from the argparse parser itself, so it lists
every command and option with its help text, units and default, and cannot fall out of date.
``<!-- cli-help: metachron -->`` inserts the top-level help.
"""

from __future__ import annotations

import contextlib
import io
import re
from typing import Any

_MARKER = re.compile(r"<!--\s*cli-help:\s*([\w-]+)\s*-->")


def _help_text(command: str) -> str:
    from metachron.cli.main import build_parser

    argv = ["--help"] if command == "metachron" else [command, "--help"]
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer), contextlib.suppress(SystemExit):
        build_parser().parse_args(argv)
    return buffer.getvalue().rstrip()


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """Expand every ``cli-help`` marker of a page into a fenced block."""

    def expand(match: re.Match[str]) -> str:
        return "```text\n" + _help_text(match.group(1)) + "\n```"

    return _MARKER.sub(expand, markdown)
