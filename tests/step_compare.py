"""Comparing a compiled control step with the Python path's: the same controller on the Python
path, and two StepResults equal in velocity, status and level reports (the fused, spatial grasp
and free-hand step tests)."""

from __future__ import annotations

import numpy as np

from dexik.simulate import Controller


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
