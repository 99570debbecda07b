"""simulate()'s per-run loop for the fused planar step (``FusedStep.advance``, the C++ step
plus the explicit Euler update) against the general loop (``Controller.step`` then
``x + dt * velocity``), which a Controller subclass forces: every recorded column, the statuses
and the run's counters must be the same to the bit, failures mid-run included.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from case_study import bar_experiment, bar_trajectory
from dexik.exceptions import NumericalError
from dexik.simulate import Controller, TimeHistory, simulate
from dexik.solvers import compiled
from dexik.solvers.fused import FusedStep, planar_sample
from dexik.solvers.nullspace import ClikSolver
from dexik.tasks.activation import Ramp, Threshold
from dexik.tasks.joint_limit import JointLimitTask
from dexik.tasks.object_pose import ObjectPoseTask
from dexik.trajectory import Arc, Line, Pause, Trajectory
from step_compare import assert_advance_is_step, assert_same_history, decline_at, general_loop

pytestmark = pytest.mark.skipif(not compiled.available(), reason="dexik._core is not built")


def _pair(exp, duration: float, dt: float, **kw) -> tuple[TimeHistory, TimeHistory, int]:  # type: ignore[no-untyped-def]
    calls = {"n": 0}
    real = FusedStep.advance

    def counted(self, *args):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        return real(self, *args)

    mp = pytest.MonkeyPatch()
    mp.setattr(FusedStep, "advance", counted)
    try:
        fast = simulate(exp.controller, exp.x0, duration=duration, dt=dt, signals=exp.signals, **kw)
    finally:
        mp.undo()
    general = simulate(
        general_loop(exp.controller), exp.x0, duration=duration, dt=dt, signals=exp.signals, **kw
    )
    return fast, general, calls["n"]


@pytest.mark.parametrize("variant", ["hqp", "clik_secondary"])
def test_case_study_per_run_loop_is_the_general_loop_to_the_bit(variant: str) -> None:
    exp = bar_experiment(variant)
    exp.controller.engine = "auto"
    fast, general, advanced = _pair(exp, 4.0, 0.002)
    assert fast.failure is None and fast.steps == 2001
    assert advanced == 2000  # every committed step by the per-run loop, the final one not
    assert_same_history(fast, general)


def test_rk4_and_the_python_engine_keep_the_general_loop() -> None:
    exp = bar_experiment("hqp")
    exp.controller.engine = "auto"
    _, _, advanced = _pair(exp, 0.2, 0.01, integrator="rk4")
    assert advanced == 0
    exp.controller.engine = "python"
    fast, general, advanced = _pair(exp, 0.2, 0.01)
    assert advanced == 0
    assert_same_history(fast, general)


def test_thresholds_advance_as_in_the_general_loop() -> None:
    exp = bar_experiment("hqp")
    model, x0 = exp.controller.model, exp.x0
    j = model.variable_names.index("qA3")
    # qA3 (the paper's q3) rises from 1.5: the threshold switches the limit task on, then off
    limit = JointLimitTask(
        "qA3",
        name="a",
        reference=1.5,
        gain=Ramp(5.0, start=1.5, width=0.3),
        threshold=Threshold(float(x0[j]) + 0.05, float(x0[j]) + 0.02),
    )
    pose = next(t for t in exp.controller.tasks if isinstance(t, ObjectPoseTask))
    levels = [[pose], [limit]]
    ctrl = Controller(model, levels, ClikSolver("pinv", "augmented"), engine="auto")
    exp.controller = ctrl
    fast, general, advanced = _pair(exp, 6.0, 0.01)
    assert advanced == 600 and ctrl.fused_reason == ""
    gains = fast.gains["gain.a"]
    assert (gains == 0).any() and (gains > 0).any()  # the threshold did switch
    assert_same_history(fast, general)


def test_a_declined_step_takes_the_python_path_as_in_the_general_loop(monkeypatch) -> None:
    """The core declines the step at t = 0.5 (both loops): the Python path takes it, the run
    goes on, the record is the same."""
    decline_at(monkeypatch, FusedStep, 0.5)
    exp = bar_experiment("hqp")
    exp.controller.engine = "auto"
    reasons: list[str] = []
    fast = simulate(
        exp.controller,
        exp.x0,
        duration=1.0,
        dt=0.01,
        signals=exp.signals,
        on_row=lambda rec, k: reasons.append(exp.controller.fused_reason),
    )
    general = simulate(
        general_loop(exp.controller), exp.x0, duration=1.0, dt=0.01, signals=exp.signals
    )
    assert fast.failure is None
    # the reason names the declined step (row 50) and is cleared once the core steps again
    assert [k for k, r in enumerate(reasons) if r] == [50]
    assert reasons[50] == "step declined: declined by the test"
    assert exp.controller.fused_reason == ""
    assert_same_history(fast, general)


@pytest.mark.parametrize("fault", ["interrupt", "defect", "non-finite"])
def test_a_failure_in_the_per_run_loop_keeps_the_series_up_to_it(monkeypatch, fault: str) -> None:
    """A failure at the 31st step: 30 complete rows, the failing row marked, the reason kept."""
    calls = {"n": 0}
    real = FusedStep.advance

    def faulty(self, x, t, dt, commit, x_next):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        code = real(self, x, t, dt, commit, x_next)
        if calls["n"] == 31:
            if fault == "interrupt":
                raise KeyboardInterrupt
            if fault == "defect":
                raise ValueError("a defect")
            x_next[3] = math.inf
            return 2  # what the core returns for a non-finite x + dt v
        return code

    exp = bar_experiment("hqp")
    exp.controller.engine = "auto"
    clean = simulate(exp.controller, exp.x0, duration=1.0, dt=0.01, signals=exp.signals)
    monkeypatch.setattr(FusedStep, "advance", faulty)
    h = simulate(exp.controller, exp.x0, duration=1.0, dt=0.01, signals=exp.signals)
    assert h.steps == 31
    status = "interrupted" if fault == "interrupt" else "failed"
    assert h.statuses[:30] == clean.statuses[:30] and h.statuses[30] == status
    assert h.failures == 1 and h.failure is not None and h.failure.startswith("t = 0.3:")
    if fault == "non-finite":
        assert NumericalError.__name__ in h.failure and "non-finite at t = 0.31" in h.failure
    if fault == "defect":
        assert "traceback" in h.extra
    np.testing.assert_array_equal(h.states, clean.states[:31])
    for name, column in h.residuals.items():
        np.testing.assert_array_equal(column[:30], clean.residuals[name][:30])
        assert math.isnan(column[30])  # the failing step recorded no result


def test_advance_is_step_then_euler_to_the_bit() -> None:
    exp = bar_experiment("hqp")
    ctrl = exp.controller
    ctrl.engine = "auto"
    h = simulate(ctrl, exp.x0, duration=2.0, dt=0.01, signals=exp.signals)
    fused = ctrl._fused
    assert type(fused) is FusedStep
    assert_advance_is_step(fused, h, 0.01)


def test_planar_sample_is_sample_planar_to_the_bit() -> None:
    trajectories = [
        bar_trajectory(),
        Trajectory(
            [
                Line((0.0, 0.0), (1.0, 0.5), 2.0, law="linear", orientation=0.3),
                Arc((1.0, 1.0), 0.5, -math.pi / 2, math.pi, 3.0, law="cubic"),
                Pause(0.5),
                Line((0.5, 1.0), (0.0, 0.0), 1.5),
            ]
        ),
    ]
    for traj in trajectories:
        times = [-1.0, 0.0, *traj.breakpoints, traj.duration + 1.0]
        times += np.random.default_rng(0).uniform(0.0, traj.duration, 500).tolist()
        for t in times:
            p, v = traj.sample_planar(t)
            assert planar_sample(traj, t) == (*p.tolist(), *v.tolist()), t
        with pytest.raises(NumericalError):
            planar_sample(traj, math.nan)


def test_rows_read_during_the_run_are_the_general_loops() -> None:
    """``on_row`` sees each row complete (the recorder's pending rows of advanced steps are
    moved into the columns before any read)."""
    exp = bar_experiment("hqp")
    exp.controller.engine = "auto"
    rows: dict[str, list[dict[str, float | str]]] = {"fast": [], "general": []}
    for name, ctrl in (("fast", exp.controller), ("general", general_loop(exp.controller))):
        seen = rows[name]

        def on_row(rec, k, seen=seen):  # type: ignore[no-untyped-def]
            seen.append(rec.row(k))
            if k % 7 == 0:
                assert len(rec.res["residual.main"]) == k + 1

        simulate(ctrl, exp.x0, duration=0.5, dt=0.01, signals=exp.signals, on_row=on_row)
    assert len(rows["fast"]) == 51
    for a, b in zip(rows["fast"], rows["general"], strict=True):
        assert list(a) == list(b)
        for key in a:
            assert a[key] == b[key] or (a[key] != a[key] and b[key] != b[key]), key
