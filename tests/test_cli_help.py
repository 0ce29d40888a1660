"""Every sub-command and option of ``metachron`` has a help text; ``--version`` works."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

import metachron
from metachron.cli.main import build_parser, main


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert len(actions) == 1
    return dict(actions[0].choices)


COMMANDS = sorted(subcommands())


def test_the_expected_commands_exist() -> None:
    expected = {"demo", "simulate", "analyze", "plot", "ensemble", "reproduce",
                "phase-reduce", "stability", "phase-model"}
    assert expected <= set(COMMANDS)


def test_every_command_has_a_summary() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {choice.dest: choice.help for choice in sub._choices_actions}
    for name in COMMANDS:
        assert helps.get(name), f"metachron {name} has no one-line help"


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help(command: str) -> None:
    parser = subcommands()[command]
    assert parser.description, f"metachron {command} has no description"
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        name = "/".join(action.option_strings) or action.dest
        assert action.help, f"metachron {command} {name}: no help"
        assert action.help.strip(), f"metachron {command} {name}: empty help"


@pytest.mark.parametrize("command", COMMANDS)
def test_help_exits_zero(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: metachron {command}")


def test_version_from_the_console_script() -> None:
    proc = subprocess.run([sys.executable, "-m", "metachron.cli.main", "--version"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"metachron {metachron.__version__}"


def test_usage_error_points_to_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--t-end", "5"])  # --out missing
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "the following arguments are required: --out/-o" in err
    assert "(see 'metachron simulate --help')" in err


def test_unknown_option_points_to_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--out", "x.nc", "--no-such-option"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --no-such-option" in err
    assert "--help')" in err


def test_bad_value_is_one_line_naming_the_parameter(capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["simulate", "--eps", "0.7", "--t-end", "1", "--out", "/nonexistent/x.nc"])
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("metachron simulate: error: eps = 0.7 is not allowed")
