"""Every file in configs/ loads and runs; the bar configs read their case study from one file; the
command line reports counts, writes results and rejects malformed files with a located error."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from config_text import inline_includes
from dexik.cli import main
from dexik.config.build import load_experiment
from dexik.exceptions import ConfigError, SolverOptionError
from dexik.experiment import read_timeseries, run_experiment

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


def test_configs_exist() -> None:
    names = {p.name for p in CONFIGS}
    assert {
        "bar_clik_primary.yaml",
        "bar_clik_secondary.yaml",
        "bar_clik_transpose.yaml",
        "bar_hqp.yaml",
    } <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_config_runs_a_shortened_horizon(path: Path, tmp_path: Path) -> None:
    if "package://allegro_hand_description" in path.read_text():
        pytest.importorskip("example_robot_data", reason="the [peers] extra ships the Allegro URDF")
    exp = load_experiment(path, overrides=[f"simulation.duration={20 * _dt(path)}"], figures=False)
    history, metrics = run_experiment(exp, tmp_path)
    assert history.failure is None and metrics["failures"] == 0
    assert metrics["steps"] == 21
    assert np.all(np.isfinite(history.states))
    assert (tmp_path / "timeseries.csv").exists() and (tmp_path / "metrics.json").exists()
    assert not list(tmp_path.glob("*.partial"))


def _dt(path: Path) -> float:
    return float(load_experiment(path, figures=False).dt)


def test_the_bar_configs_read_one_case_study() -> None:
    """configs/parts/bar.yaml is the one place of the case study (the bar's system, trajectory,
    time grid, signals and figures): each bar_*.yaml adds only its levels and resolution."""
    shared = ("system", "trajectory", "simulation", "signals", "outputs")
    part = load_experiment(ROOT / "configs" / "bar_hqp.yaml").resolved
    paths = sorted((ROOT / "configs").glob("bar_*.yaml"))
    assert len(paths) == 4
    for path in paths:
        text = path.read_text()
        assert "\ninclude: parts/bar.yaml" in text
        assert not [key for key in shared if f"\n{key}:" in text], path
        resolved = load_experiment(path).resolved
        for key in shared:
            assert resolved[key] == part[key], (path, key)


def test_secondary_config_has_the_case_study_laws() -> None:
    exp = load_experiment(ROOT / "configs" / "bar_clik_secondary.yaml")
    laws = exp.gain_laws
    q_on = math.pi / 2 - 0.10
    assert laws["a_joint_limit"](q_on + 0.04) == pytest.approx(10 * 0.5)
    assert laws["b_collision"](0.35) == pytest.approx(20 * 0.5)
    assert laws["c_centering"](0.1) == pytest.approx(5.0)


def test_inspect_json_reports_the_case_study_counts(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(ROOT / "configs" / "bar_clik_primary.yaml"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {
        k: data[k]
        for k in (
            "joints",
            "contact_variables",
            "variables",
            "closure_constraints",
            "dof",
            "redundant",
            "indeterminate",
        )
    } == {
        "joints": 14,
        "contact_variables": 6,
        "variables": 20,
        "closure_constraints": 9,
        "dof": 11,
        "redundant": True,
        "indeterminate": False,
    }


def test_run_writes_results_and_plot_rereads_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = str(ROOT / "configs" / "bar_clik_secondary.yaml")
    out = tmp_path / "run"
    code = main(
        [
            "run",
            cfg,
            "--out",
            str(out),
            "--no-figures",
            "--set",
            "simulation.dt=0.01",
            "--set",
            "simulation.duration=2",
        ]
    )
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("signals", "pose_error", "steps", "failures", "method", "backend"):
        assert key in metrics
    assert "timing" not in metrics  # outputs.timing: separate (the default)
    timing = json.loads((out / "timing.json").read_text())
    assert set(timing) == {"step_median_us", "step_p95_us", "total_s", "steps_s", "write_s"}
    assert timing["step_median_us"] > 0 and timing["total_s"] > 0
    assert 0 < timing["steps_s"] < timing["total_s"] and timing["write_s"] > 0
    assert set(metrics["signals"]) == {"q3", "d13", "xi1", "xi3"}
    assert set(metrics["signals"]["q3"]) == {"min", "max", "final", "t_at_min", "t_at_max"}
    assert metrics["steps"] == 201 and metrics["method"] == "clik"
    resolved = (out / "config.resolved.yaml").read_text()
    assert "dt: 0.01" in resolved
    exp = load_experiment(out / "config.resolved.yaml")
    h = read_timeseries(out / "timeseries.csv", exp.model.variable_names)
    assert h.steps == 201
    assert h.signals["q3"][0] == pytest.approx(1.5)
    np.testing.assert_allclose(h.signals["d13"], h.states[:, 18] - h.states[:, 15], atol=1e-12)


BAD = {
    "unknown key": (
        "simulation:\n",
        "simulation:\n  dtt: 0.1\n",
        "simulation.dtt",
        "did you mean 'dt'",
    ),
    "off as a number": ("  dt: 0.001\n", "  dt: off\n", "simulation.dt", "expected"),
    "unknown finger": (
        "finger: tip3,",
        "finger: tip9,",
        "finger",
        "unknown fingertip frame 'tip9'",
    ),
    "unknown joint in a task": (
        "variable: qA3\n",
        "variable: qA33\n",
        "variable",
        "unknown variable 'qA33'",
    ),
    "negative gain": ("scale: 20.0", "scale: -20.0", "scale", ">= 0"),
    "unknown contact type": (
        "type: hard, xi: 0.6,",
        "type: sticky, xi: 0.6,",
        "type",
        "expected one of 'hard'",
    ),
    "duplicate key": ("  dt: 0.001\n", "  dt: 0.001\n  dt: 0.002\n", "dt", "duplicate key"),
    "joints/lengths mismatch": (
        "joints: [qA1, qA2, qA3], lengths: [1.0, 1.0, 1.0]",
        "joints: [qA1, qA2, qA3], lengths: [1.0, 1.0]",
        "lengths",
        "must match",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD), ids=str)
def test_malformed_configs_are_rejected_with_file_line_and_key(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old, new, key, reason = BAD[case]
    text = inline_includes(ROOT / "configs" / "bar_clik_secondary.yaml")
    assert old in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_experiment(bad)
    msg = str(info.value)
    assert msg.startswith(f"{bad}:") and info.value.line is not None
    assert key in msg and reason in msg
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"dexik: {bad}:")


def test_signal_named_like_a_variable_is_rejected(tmp_path: Path) -> None:
    text = inline_includes(ROOT / "configs" / "bar_clik_primary.yaml")
    bad = tmp_path / "sig.yaml"
    bad.write_text(text.replace("  q3: {qA3: 1.0}", "  qA3: {qA3: 1.0}"))
    with pytest.raises(ConfigError, match=r"signals\.qA3: signal name 'qA3' is taken"):
        load_experiment(bad)


def test_contact_that_does_not_close_is_rejected(tmp_path: Path) -> None:
    text = inline_includes(ROOT / "configs" / "bar_clik_primary.yaml")
    bad = tmp_path / "open.yaml"
    bad.write_text(text.replace("qA1: -0.7729573036", "qA1: -0.70"))
    with pytest.raises(ConfigError, match=r"contact '1' does not close"):
        load_experiment(bad, overrides=["system.initial.closure=check"])
    # the default (auto) solves it from the given values as a guess
    exp = load_experiment(bad)
    assert exp.x0[exp.model.index("qA1")] != -0.70
    assert np.max(np.abs(exp.model.closure_residuals(exp.x0))) < 1e-10


def test_schema_command_prints_json_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["type"] == "object"
    assert {"system", "levels", "resolution", "simulation"} <= set(schema["properties"])


def test_a_failure_mid_run_keeps_the_time_series_up_to_it(tmp_path: Path, monkeypatch) -> None:
    """Nothing lost: an error (here an interrupt) at step k leaves k valid rows, a failure
    record in metrics.json and a non-zero exit."""
    from dexik import simulate as sim

    calls = {"n": 0}
    real_step = sim.Controller.step

    def flaky(self, x, t, dt, *, commit=True):
        calls["n"] += 1
        if calls["n"] == 51:
            raise KeyboardInterrupt
        return real_step(self, x, t, dt, commit=commit)

    monkeypatch.setattr(sim.Controller, "step", flaky)
    out = tmp_path / "run"
    cfg = str(ROOT / "configs" / "bar_clik_primary.yaml")
    code = main(["run", cfg, "--out", str(out), "--no-figures", "--set", "simulation.dt=0.01"])
    assert code == 130
    lines = (out / "timeseries.csv").read_text().splitlines()
    assert len(lines) == 1 + 51  # header, 50 completed steps and the interrupted one
    assert lines[-1].endswith(",interrupted") and lines[-2].endswith(",ok")
    metrics = json.loads((out / "metrics.json").read_text())
    assert "interrupted" in metrics["failure"] and metrics["failures"] == 1
    assert not list(out.glob("*.partial"))


def test_a_defect_mid_run_is_one_line_and_its_traceback_is_kept(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    """An exception that is not a dexik error (a bug) at step k: the run stops with k valid rows,
    stderr carries one line per message and no traceback, failure.txt keeps the traceback."""
    from dexik import simulate as sim

    calls = {"n": 0}
    real_step = sim.Controller.step

    def buggy(self, x, t, dt, *, commit=True):
        calls["n"] += 1
        if calls["n"] == 31:
            raise ValueError("operands could not be broadcast together")
        return real_step(self, x, t, dt, commit=commit)

    monkeypatch.setattr(sim.Controller, "step", buggy)
    out = tmp_path / "run"
    cfg = str(ROOT / "configs" / "bar_clik_primary.yaml")
    code = main(["run", cfg, "--out", str(out), "--no-figures", "--set", "simulation.dt=0.01"])
    assert code == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "ValueError: operands could not be broadcast" in err
    assert len((out / "timeseries.csv").read_text().splitlines()) == 1 + 31
    failure = (out / "failure.txt").read_text()
    assert failure.startswith("t = 0.3: ValueError: operands could not be broadcast")
    assert "Traceback (most recent call last)" in failure and "in buggy" in failure
    metrics = json.loads((out / "metrics.json").read_text())
    assert "ValueError" in metrics["failure"] and "traceback" not in metrics


@pytest.mark.parametrize("config", ["bar_clik_secondary.yaml", "bar_hqp.yaml"])
def test_two_runs_write_byte_identical_results(tmp_path: Path, config: str) -> None:
    """Nothing but the wall-clock figures depends on the run: timeseries.csv, metrics.json and
    config.resolved.yaml are byte-identical between two runs; timing.json holds the timings.
    With outputs.timing: inline the timings are in metrics.json too."""
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        args = ["run", str(ROOT / "configs" / config), "--out", str(out), "--no-figures"]
        args += ["--set", "simulation.dt=0.01", "--set", "simulation.duration=1.5"]
        assert main(args) == 0
        outs.append(out)
    for name in ("timeseries.csv", "metrics.json", "config.resolved.yaml"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    assert (outs[0] / "timing.json").exists()
    out = tmp_path / "inline"
    args = ["run", str(ROOT / "configs" / config), "--out", str(out), "--no-figures"]
    args += ["--set", "simulation.duration=0.2", "--set", "outputs.timing=inline"]
    assert main(args) == 0
    inline = json.loads((out / "metrics.json").read_text())
    assert set(inline["timing"]) == {
        "step_median_us",
        "step_p95_us",
        "total_s",
        "steps_s",
        "write_s",
    }


def test_an_internal_error_outside_the_run_is_one_line(monkeypatch, capsys) -> None:
    import dexik.config.build as build

    def broken(*args, **kwargs):
        raise RuntimeError("unexpected state")

    monkeypatch.setattr(build, "load_experiment", broken)
    code = main(["run", str(ROOT / "configs" / "bar_clik_primary.yaml"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert err.strip() == (
        "dexik: internal error: RuntimeError: unexpected state (a bug: please report it; "
        "-v shows the traceback)"
    )
    with pytest.raises(RuntimeError, match="unexpected state"):
        main(["-v", "run", str(ROOT / "configs" / "bar_clik_primary.yaml"), "--no-figures"])


@pytest.mark.parametrize(
    ("config", "new", "key", "fragment"),
    [
        ("bar_clik_transpose", "priority: recursive", "priority", "needs an inverse"),
        ("bar_clik_secondary", "priority: successive", "activation", "needs priority 'augmented'"),
    ],
)
def test_a_solver_option_error_is_located_at_its_key(
    config: str, new: str, key: str, fragment: str, tmp_path: Path
) -> None:
    """The solver raises its own SolverOptionError (naming the option); the configuration layer
    locates it at that option's key."""
    text = inline_includes(ROOT / "configs" / f"{config}.yaml")
    assert text.count("  priority: augmented\n") == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("priority: augmented", new))
    with pytest.raises(ConfigError) as info:
        load_experiment(bad, figures=False)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith(f"  {key}: "))
    assert (info.value.path, info.value.line, info.value.column) == (str(bad), line, 3)
    assert info.value.key == f"resolution.{key}" and fragment in str(info.value)
    assert isinstance(info.value.__cause__, SolverOptionError)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        (
            "orientation: {axis: [0.0, 0.0, 1.0], angle: 0.0}}",
            "orientation: {axis: [0.0, 0.0, 0.0], angle: 0.0}}",
            "system.object.pose.orientation",
        ),
        (
            "  segments:\n",
            "  start: {position: [0.0, 0.0, 0.0575], orientation: {axis: [0, 0, 0], angle: 0.3}}\n"
            "  segments:\n",
            "trajectory.start.orientation",
        ),
    ],
)
def test_a_zero_rotation_axis_is_located_at_its_pose(
    old: str, new: str, key: str, tmp_path: Path
) -> None:
    """The schema accepts any 3-vector as an axis; the library refuses a zero one, and the error
    points at the pose that holds it (the object's initial pose, the trajectory's start)."""
    text = inline_includes(ROOT / "configs" / "sphere_hqp.yaml")
    assert text.count(old) == 1
    bad = tmp_path / "zero_axis.yaml"
    bad.write_text(text.replace(old, new))
    with pytest.raises(ConfigError, match="the axis is the zero vector") as info:
        load_experiment(bad, figures=False)
    first = new.splitlines()[0]
    line = next(i for i, t in enumerate(bad.read_text().splitlines(), 1) if first in t)
    assert (info.value.path, info.value.line, info.value.key) == (str(bad), line, key)


@pytest.mark.parametrize(
    ("config", "override", "key"),
    [
        (
            "bar_hqp.yaml",
            "system.object.pose.orientation={axis: [1.0, 0.0, 0.0], angle: 0.1}",
            "system.object.pose.orientation",
        ),
        (
            "bar_hqp.yaml",
            "trajectory.start={position: [0.0, 0.0], orientation: {rpy: [0.0, 0.0, 0.1], "
            "type: rpy}}",
            "trajectory.start.orientation",
        ),
        (
            "bar_hqp.yaml",
            "trajectory.segments[1].orientation={axis: [0.0, 0.0, 1.0], angle: 0.1}",
            "trajectory.segments[1].orientation",
        ),
        (  # a spatial grasp's trajectory started at [x, y]: its first rotation is refused
            "sphere_hqp.yaml",
            "trajectory.start={position: [0.0, 0.0]}",
            "trajectory.segments[1].orientation",
        ),
    ],
)
def test_a_rotation_in_a_planar_pose_is_refused_at_its_key(
    config: str, override: str, key: str
) -> None:
    """A planar pose (position [x, y]) takes an angle: a rotation mapping there (which the schema
    accepts for spatial poses) is refused at its key, not dropped or failed on inside."""
    with pytest.raises(ConfigError, match=r"a planar pose \(position \[x, y\]\) takes") as info:
        load_experiment(ROOT / "configs" / config, overrides=[override], figures=False)
    assert info.value.key == key and "give the position as [x, y, z]" in str(info.value)
