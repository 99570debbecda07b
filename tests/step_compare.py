"""Comparing a compiled control step with the Python path's: the same controller on the Python
path, and two StepResults equal in velocity, status and level reports (the fused, spatial grasp
and free-hand step tests); and a run of simulate()'s per-run loop with its general loop's, every
recorded column to the bit (the fused and spatial grasp advance tests)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dexik.simulate import Controller, TimeHistory


def python_twin(controller: Controller) -> Controller:
    """A controller on the same model, tasks and solver, on the Python path."""
    return Controller(
        controller.model,
        controller.levels,
        controller.solver,
        level_names=controller.level_names,
        engine="python",
    )


def assert_same_step(a, b, tol: float = 1e-10, *, scaled_residuals: bool = False) -> None:
    """Two StepResults: velocity (to ``tol`` relative to 1 + |v|), status, method, backend and
    every level report. ``scaled_residuals``: a level's residuals compared relative to the
    velocity's size too (a residual moves with the velocity, ||A dv||: random stacks reach
    |v| ~ 1e5)."""
    scale = 1.0 + float(np.abs(b.velocity).max())
    assert float(np.abs(a.velocity - b.velocity).max()) <= tol * scale
    assert a.status == b.status
    assert a.method == b.method and a.backend == b.backend
    for ra, rb in zip(a.levels, b.levels, strict=True):
        assert ra.name == rb.name and ra.tasks == rb.tasks
        assert ra.relaxed_rows == rb.relaxed_rows
        assert ra.active_rows == rb.active_rows
        for f in ("residual", "equality_residual", "inequality_violation"):
            x, y = getattr(ra, f), getattr(rb, f)
            limit = 1e-9 * (1.0 + abs(y)) * (scale if scaled_residuals else 1.0)
            assert abs(x - y) <= limit, (f, x, y)


class GeneralController(Controller):
    """The same controller; its own ``step`` keeps simulate() on the general loop."""

    def step(self, x, t, dt, *, commit=True):  # type: ignore[no-untyped-def]
        return super().step(x, t, dt, commit=commit)


def general_loop(ctrl: Controller) -> Controller:
    """A twin of ``ctrl`` that simulate() runs on its general loop (no per-run fast loop)."""
    twin = GeneralController.__new__(GeneralController)
    twin.__dict__.update(ctrl.__dict__)
    return twin


def history_columns(h: TimeHistory) -> dict[str, np.ndarray]:
    """Every recorded column of a run, by name."""
    cols = {"time": h.time, "states": h.states}
    for d in (h.signals, h.residuals, h.gains, h.tasks):
        cols.update(d)
    return cols


def assert_same_history(a: TimeHistory, b: TimeHistory) -> None:
    """Two runs recorded the same, to the bit."""
    ca, cb = history_columns(a), history_columns(b)
    assert list(ca) == list(cb)
    for name in ca:
        # to the bit, NaN padding included
        np.testing.assert_array_equal(ca[name], cb[name], err_msg=name, strict=True)
    assert a.statuses == b.statuses
    assert (a.failure, a.failures, a.method, a.backend) == (
        b.failure,
        b.failures,
        b.method,
        b.backend,
    )
    assert a.extra == b.extra
    assert a.step_times.shape == b.step_times.shape == a.build_times.shape == a.solve_times.shape


def decline_at(monkeypatch: Any, cls: type, t_decline: float) -> None:
    """Make the compiled step ``cls`` decline the step at ``t_decline`` in both of simulate()'s
    loops (``advance`` and ``step``), as the core does for a step it cannot certify."""
    real_advance, real_step = cls.advance, cls.step

    def advance(self, x, t, dt, commit, x_next):  # type: ignore[no-untyped-def]
        if math.isclose(t, t_decline):
            self.reason = "declined by the test"
            return 0
        return real_advance(self, x, t, dt, commit, x_next)

    def step(self, x, t, dt, commit):  # type: ignore[no-untyped-def]
        if math.isclose(t, t_decline):
            self.reason = "declined by the test"
            return None
        return real_step(self, x, t, dt, commit)

    monkeypatch.setattr(cls, "advance", advance)
    monkeypatch.setattr(cls, "step", step)


def assert_advance_is_step(fused: Any, h: TimeHistory, dt: float) -> None:
    """At every 7th state of the run ``h`` (taken by ``fused``'s per-run loop): ``advance`` is
    ``step`` then ``x + dt v`` to the bit, its buffer reads as the step's result, and its
    ``x_next`` is the run's next state."""
    for k in range(0, h.steps - 1, 7):
        x, t = h.states[k], float(h.time[k])
        res = fused.step(x, t, dt, False)
        assert res is not None
        x_next = np.empty_like(x)
        assert fused.advance(x, t, dt, False, x_next) == 1
        np.testing.assert_array_equal(x_next, x + dt * res.velocity, strict=True)
        out = fused.last_out.copy()
        head = fused.header(out)
        assert head[:6] == res._head[:6]  # the build and solve seconds aside
        again = fused._result(out, head)
        assert again.levels == res.levels and again.status == res.status
        assert fused.record_values(out) == res.record_values()
        np.testing.assert_array_equal(x_next, h.states[k + 1])
