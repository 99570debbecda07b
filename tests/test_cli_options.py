"""The command line's first hour: --version, -v after the subcommand, a help text for every option."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

import dexik
from dexik.cli import build_parser


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"dexik {dexik.__version__}"


@pytest.mark.parametrize(
    ("argv", "verbose"),
    [
        (["-v", "schema"], True),
        (["schema", "-v"], True),
        (["schema"], False),
        (["run", "configs/bar_hqp.yaml", "--verbose"], True),
    ],
)
def test_verbose_before_or_after_the_subcommand(argv: list[str], verbose: bool) -> None:
    assert build_parser().parse_args(argv).verbose is verbose


def test_every_option_has_a_help_text() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parsers = {"dexik": parser, **sub.choices}
    missing = [
        f"{name} {action.dest}"
        for name, p in parsers.items()
        for action in p._actions
        if not isinstance(action, argparse._SubParsersAction) and not action.help
    ]
    assert missing == []


def test_package_uri_without_example_robot_data_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from dexik.kinematics import urdf

    monkeypatch.setattr(urdf, "_example_robot_data_dirs", lambda: ())
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    with pytest.raises(dexik.ModelError) as info:
        urdf.resolve_package_uri("package://allegro_hand_description/urdf/x.urdf")
    message = str(info.value)
    assert "'allegro_hand_description' not found" in message
    assert "pip install example-robot-data" in message


def test_a_closed_pipe_stops_the_output_quietly() -> None:
    """``dexik schema | head -1``: the reader leaves after its first bytes; dexik stops without
    a message (exit 141, 128 + SIGPIPE, as a shell reports it; 0 if the pipe buffered it all)."""
    command = "import sys; from dexik.cli import main; sys.exit(main())"
    proc = subprocess.Popen(
        [sys.executable, "-c", command, "schema"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.read(100).startswith(b"{")  # the schema is ~100 kB: more than a pipe holds
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=60) in (0, 141)
    assert err == b""
