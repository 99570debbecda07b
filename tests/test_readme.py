"""The README's two commands stay true: CI runs the test command verbatim, and the main job's
dexik command parses and runs (on a shortened horizon here)."""

from __future__ import annotations

import shlex
from pathlib import Path

from dexik.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


def test_readme_starts_with_the_two_commands() -> None:
    text = (ROOT / "README.md").read_text()
    assert text.splitlines()[2] == "```bash"
    main_job, tests = _readme_commands()[:2]
    assert "pip install" in main_job and ".venv/bin/dexik " in main_job
    assert "pip install" in tests and "pytest" in tests


def test_ci_runs_the_readme_test_command_verbatim() -> None:
    tests = _readme_commands()[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert tests in ci


def test_main_job_command_parses_and_runs_shortened(tmp_path: Path) -> None:
    main_job = _readme_commands()[0]
    argv = shlex.split(main_job.split(".venv/bin/dexik ", 1)[1])
    args = build_parser().parse_args(argv)
    assert args.command == "compare"
    for config in args.configs:
        assert (ROOT / config).exists(), config
    out = tmp_path / "case_study"
    argv = [*argv[: argv.index("--out")], "--out", str(out)]
    argv = [a if not a.startswith("configs/") else str(ROOT / a) for a in argv]
    code = main(
        [*argv, "--no-figures", "--set", "simulation.dt=0.01", "--set", "simulation.duration=0.3"]
    )
    assert code == 0
    table = (out / "comparison.md").read_text()
    assert "bar_clik_primary" in table and "bar_hqp" in table and "pose error max" in table
