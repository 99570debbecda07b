"""simulate()'s per-run loop for the spatial grasp step (``CompiledGraspStep.advance``: the C++
step plus the explicit Euler update, the trajectory sample as 18 numbers) against the general
loop (``Controller.step`` then ``x + dt * velocity``), which a Controller subclass forces: every
recorded column, the statuses and the run's counters the same to the bit on the full runs of
``configs/sphere_hqp.yaml`` and ``configs/allegro_hqp.yaml``, failures mid-run included.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import dexik
from dexik.exceptions import NumericalError
from dexik.simulate import Controller, TimeHistory, simulate
from dexik.solvers import compiled
from dexik.solvers.compiled import CompiledHqpSolver
from dexik.solvers.grasp_compiled import CompiledGraspStep, spatial_sample
from dexik.spatial import axis_angle_matrix
from dexik.tasks.object_pose import ObjectPoseTask
from dexik.trajectory import Arc, InterpolatedOrientation, Line, Pause, Trajectory
from kin_helpers import has_robot_data
from step_compare import (
    assert_advance_is_step,
    assert_same_history,
    decline_at,
    general_loop,
    history_columns,
)

pytestmark = pytest.mark.skipif(not compiled.available(), reason="dexik._core is not built")
ROOT = Path(__file__).resolve().parents[2]

SPHERE = "sphere_hqp.yaml"
ALLEGRO = pytest.param(
    "allegro_hqp.yaml",
    marks=[
        pytest.mark.peers,
        pytest.mark.skipif(not has_robot_data(), reason="needs example-robot-data"),
    ],
)


def _load(config: str, *overrides: str):  # type: ignore[no-untyped-def]
    exp = dexik.load(ROOT / "configs" / config, list(overrides))
    exp.controller.engine = "auto"
    return exp


def _run(exp, ctrl: Controller, **options) -> TimeHistory:  # type: ignore[no-untyped-def]
    return simulate(ctrl, exp.x0, duration=exp.duration, dt=exp.dt, signals=exp.signals, **options)


def _counting(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    calls = {"n": 0}
    real = CompiledGraspStep.advance

    def counted(self, *args):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        return real(self, *args)

    monkeypatch.setattr(CompiledGraspStep, "advance", counted)
    return calls


@pytest.mark.parametrize("config", [SPHERE, ALLEGRO])
@pytest.mark.parametrize("solver", ["config", "compiled"])
def test_full_runs_per_run_loop_is_the_general_loop_to_the_bit(
    monkeypatch: pytest.MonkeyPatch, config: str, solver: str
) -> None:
    exp = _load(config)
    if solver == "compiled":  # as benchmarks/bench_compiled.py runs them
        exp.controller.solver = CompiledHqpSolver()
    steps = round(exp.duration / exp.dt)
    calls = _counting(monkeypatch)
    fast = _run(exp, exp.controller)
    monkeypatch.undo()
    assert type(exp.controller._fused) is CompiledGraspStep
    assert exp.controller.fused_reason == ""
    exp.controller.reset()
    general = _run(exp, general_loop(exp.controller))
    assert fast.failure is None and fast.steps == steps + 1
    assert calls["n"] == steps  # every committed step by the per-run loop, the final one not
    assert_same_history(fast, general)


def test_a_declined_step_takes_the_python_path_as_in_the_general_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The core declines the step at t = 0.3 (both loops): the Python path takes it, the run
    goes on, the record is the same."""
    decline_at(monkeypatch, CompiledGraspStep, 0.3)
    exp = _load(SPHERE, "simulation.duration=0.6")
    reasons: list[str] = []
    fast = _run(
        exp, exp.controller, on_row=lambda rec, k: reasons.append(exp.controller.fused_reason)
    )
    assert fast.failure is None
    # the reason names the declined step and is cleared once the core steps again
    declined = [k for k, r in enumerate(reasons) if r]
    assert [fast.time[k] for k in declined] == pytest.approx([0.3])
    assert reasons[declined[0]] == "step declined: declined by the test"
    assert exp.controller.fused_reason == ""
    exp.controller.reset()
    general = _run(exp, general_loop(exp.controller))
    assert_same_history(fast, general)


@pytest.mark.parametrize("fault", ["interrupt", "defect", "non-finite"])
def test_a_failure_in_the_per_run_loop_keeps_the_series_up_to_it(
    monkeypatch: pytest.MonkeyPatch, fault: str
) -> None:
    """A failure at the 31st step: 30 complete rows, the failing row marked, the reason kept;
    the general loop's record of the same failure."""
    exp = _load(SPHERE, "simulation.duration=0.6")
    dt = exp.dt
    clean = _run(exp, exp.controller)
    histories = []
    real_advance, real_step = CompiledGraspStep.advance, CompiledGraspStep.step
    for ctrl_of in (lambda c: c, general_loop):
        calls = {"n": 0}

        def fail(calls: dict[str, int] = calls) -> bool:
            calls["n"] += 1
            if calls["n"] != 31:
                return False
            if fault == "interrupt":
                raise KeyboardInterrupt
            if fault == "defect":
                raise ValueError("a defect")
            return True

        def faulty_advance(self, x, t, dt, commit, x_next):  # type: ignore[no-untyped-def]
            code = real_advance(self, x, t, dt, commit, x_next)
            if fail():
                x_next[3] = math.inf
                return 2  # what the core returns for a non-finite x + dt v
            return code

        def faulty_step(self, x, t, dt, commit):  # type: ignore[no-untyped-def]
            res = real_step(self, x, t, dt, commit)
            if fail():
                res.velocity[3] = math.inf  # x + dt v non-finite
            return res

        monkeypatch.setattr(CompiledGraspStep, "advance", faulty_advance)
        monkeypatch.setattr(CompiledGraspStep, "step", faulty_step)
        exp.controller.reset()
        histories.append(_run(exp, ctrl_of(exp.controller)))
        monkeypatch.undo()
    h, general = histories
    assert h.steps == 31
    status = "interrupted" if fault == "interrupt" else "failed"
    assert h.statuses[:30] == clean.statuses[:30] and h.statuses[30] == status
    t_fail = f"{30 * dt:.6g}"
    assert h.failures == 1 and h.failure is not None and h.failure.startswith(f"t = {t_fail}:")
    if fault == "non-finite":
        assert NumericalError.__name__ in h.failure
        assert f"non-finite at t = {31 * dt:.6g}" in h.failure
    if fault == "defect":
        assert "traceback" in h.extra
    np.testing.assert_array_equal(h.states, clean.states[:31])
    for name, column in h.residuals.items():
        np.testing.assert_array_equal(column[:30], clean.residuals[name][:30])
        assert math.isnan(column[30])  # the failing step recorded no result
    if fault != "defect":  # (the traceback differs between the loops)
        assert_same_history(h, general)
    else:
        assert h.statuses == general.statuses and h.failure == general.failure
        for name, column in history_columns(h).items():
            np.testing.assert_array_equal(column, history_columns(general)[name], err_msg=name)


def test_advance_is_step_then_euler_to_the_bit() -> None:
    exp = _load(SPHERE, "simulation.duration=1.0")
    ctrl = exp.controller
    h = _run(exp, ctrl)
    fused = ctrl._fused
    assert type(fused) is CompiledGraspStep
    dt = exp.dt
    assert_advance_is_step(fused, h, dt)


def _spatial_trajectories() -> list[Trajectory]:
    """The sphere configuration's trajectory, and one of every spatial segment kind (line and
    arc, held and turning orientations, each time law), continuous at the joins."""
    rng = np.random.default_rng(3)
    R0 = axis_angle_matrix(np.array([0.3, -0.2, 1.0]), 0.7)
    R1 = axis_angle_matrix(np.array([1.0, 0.4, 0.0]), 0.4) @ R0
    R2 = axis_angle_matrix(rng.normal(size=3), 0.5) @ R1
    p0 = (0.01, -0.02, 0.05)
    c, r = (0.0, 0.0, 0.06), 0.03
    end = (r * math.cos(-1.0), r * math.sin(-1.0), 0.06)
    sphere = _load(SPHERE).controller.tasks
    return [
        next(t for t in sphere if isinstance(t, ObjectPoseTask)).trajectory,
        Trajectory(
            [
                Pause(0.2),
                Line(
                    p0,
                    (r, 0.0, 0.06),
                    1.0,
                    law="cubic",
                    orientation=InterpolatedOrientation(R0, R1),
                ),
                Arc(c, r, 0.0, 2.0, 1.5, law="linear"),
                Arc(
                    c,
                    r,
                    2.0,
                    -1.0,
                    0.7,
                    orientation=InterpolatedOrientation(R1, R2),
                ),
                Line(end, (0.0, 0.0, 0.05), 0.9),
            ],
            start=(np.array(p0), R0),
        ),
    ]


def test_spatial_sample_is_sample_spatial_to_the_bit() -> None:
    for traj in _spatial_trajectories():
        times = [-1.0, 0.0, *traj.breakpoints, traj.duration + 1.0]
        times += np.random.default_rng(0).uniform(0.0, traj.duration, 500).tolist()
        for t in times:
            (p, R), v = traj.sample_spatial(t)
            want = (*p.tolist(), *R.reshape(-1).tolist(), *v.tolist())
            got = spatial_sample(traj, t)
            assert len(got) == 18
            assert all(type(g) is float for g in got)
            # to the bit (signed zeros included)
            assert np.array(got).tobytes() == np.array(want).tobytes(), t
        with pytest.raises(NumericalError):
            spatial_sample(traj, math.nan)
