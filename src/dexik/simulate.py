"""Closed-loop integration of a task stack and the time-history log.

A :class:`Controller` holds the model, the priority levels (lists of tasks, highest first) and a
solver (CLIK or HQP: anything with ``solve(levels) -> StepResult``). ``velocity(x, t, dt)`` evaluates
the grasp once, every task on it, and solves. :func:`simulate` integrates ``xdot`` with a fixed-step
explicit Euler (the paper's discrete CLIK) or classical RK4 scheme and records, at every step, the
state, every named signal, each level's residual, every task's gain/activation, the solver status
and the step times. A failure (a solver error that no fallback absorbed, a non-finite state) ends
the run: the history up to the failing step is kept and the failure recorded, never lost.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dexik.exceptions import DexikError, ModelError, NumericalError
from dexik.kinematics.grasp import GraspModel
from dexik.solvers.result import StepResult
from dexik.tasks.rows import LevelRows
from dexik.tasks.task import Task, TaskContext

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)
INTEGRATORS = ("euler", "rk4")


class Solver(Protocol):
    """Anything with ``solve(levels) -> StepResult`` (CLIK or HQP)."""

    def solve(self, levels: Sequence[LevelRows]) -> StepResult: ...


@dataclass
class Signal:
    """A named recorded quantity: a linear combination of variables (``{name: coefficient}``)."""

    name: str
    coefficients: Mapping[str, float]

    def bind(self, model: GraspModel) -> tuple[NDArray[np.intp], FloatArray]:
        idx, coef = [], []
        for var, c in self.coefficients.items():
            if var not in model.variable_names:
                raise ModelError(
                    f"signal {self.name!r}: unknown variable {var!r}; variables: {model.variable_names}"
                )
            idx.append(model.variable_names.index(var))
            coef.append(float(c))
        return np.array(idx, dtype=np.intp), np.array(coef)


@dataclass
class StepOutput:
    result: StepResult
    levels: list[LevelRows]
    context: TaskContext


class Controller:
    """Model + priority levels + solver; see the module docstring."""

    def __init__(
        self,
        model: GraspModel,
        levels: Sequence[Sequence[Task]],
        solver: Solver,
        *,
        level_names: Sequence[str] | None = None,
    ) -> None:
        if not levels:
            raise ModelError("controller: at least one priority level is needed")
        self.model = model
        self.levels = [list(level) for level in levels]
        self.level_names = (
            list(level_names)
            if level_names is not None
            else [f"level{k}" for k in range(len(levels))]
        )
        self.solver = solver
        for level in self.levels:
            for task in level:
                task.bind(model)

    @property
    def tasks(self) -> list[Task]:
        return [t for level in self.levels for t in level]

    def reset(self) -> None:
        for task in self.tasks:
            task.reset()

    def step(self, x: FloatArray, t: float, dt: float, *, commit: bool = True) -> StepOutput:
        ctx = TaskContext(self.model, self.model.evaluate(x), t, dt, commit=commit)
        rows = [
            LevelRows(tuple(task.rows(ctx) for task in level), name)
            for level, name in zip(self.levels, self.level_names, strict=True)
        ]
        result = self.solver.solve(rows)
        return StepOutput(result, rows, ctx)


@dataclass
class TimeHistory:
    """Everything recorded by :func:`simulate`; arrays have one row per recorded step."""

    variable_names: list[str]
    time: FloatArray
    states: FloatArray
    signals: dict[str, FloatArray]
    residuals: dict[str, FloatArray]
    gains: dict[str, FloatArray]
    statuses: list[str]
    step_times: FloatArray
    build_times: FloatArray
    solve_times: FloatArray
    failure: str | None = None
    failures: int = 0
    method: str = ""
    backend: str = ""
    #: per task: ``value.<task>`` (its variable g, or the norm of g) and ``error.<task>`` (||e||)
    tasks: dict[str, FloatArray] = field(default_factory=dict)
    extra: dict[str, object] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return int(self.time.size)


def simulate(
    controller: Controller,
    x0: FloatArray,
    *,
    duration: float,
    dt: float,
    integrator: str = "euler",
    signals: Sequence[Signal] = (),
    progress: Callable[[int, int], None] | None = None,
    on_record: Callable[[float, FloatArray, dict[str, float]], None] | None = None,
) -> TimeHistory:
    """Integrate the controller's velocities from ``x0`` over ``[0, duration]`` with step ``dt``.

    Recorded at every step k (time ``t_k = k dt``, k = 0..K, ``K = round(duration/dt)``): the
    state, the signals, ``pose_error`` (mean over fingers of the pose-error norms, if an object
    pose task is present), the residual of every level (``residual.<level>``), the gain of every
    task, the step status. The last sample (t = duration) holds the state only (no step after it).
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ModelError(f"simulate: dt = {dt} must be finite and > 0")
    if not (math.isfinite(duration) and duration >= 0):
        raise ModelError(f"simulate: duration = {duration} must be finite and >= 0")
    if integrator not in INTEGRATORS:
        raise ModelError(f"simulate: integrator {integrator!r} is not one of {list(INTEGRATORS)}")
    model = controller.model
    x = model.check_x(np.array(x0, dtype=float))
    steps = round(duration / dt)
    bound = [(s.name, *s.bind(model)) for s in signals]
    controller.reset()
    times: list[float] = []
    states: list[FloatArray] = []
    sig: dict[str, list[float]] = {s.name: [] for s in signals}
    res: dict[str, list[float]] = {}
    gains: dict[str, list[float]] = {}
    task_log: dict[str, list[float]] = {}
    statuses: list[str] = []
    step_t: list[float] = []
    build_t: list[float] = []
    solve_t: list[float] = []
    failure: str | None = None
    method = backend = ""

    def record_signals(xk: FloatArray) -> dict[str, float]:
        values = {}
        for name, idx, coef in bound:
            v = float(coef @ xk[idx])
            sig[name].append(v)
            values[name] = v
        return values

    for k in range(steps + 1):
        t = k * dt
        times.append(t)
        states.append(x.copy())
        values = record_signals(x)
        if k == steps:
            # final sample: evaluate the pose error (no step)
            out_final = None
            try:
                out_final = controller.step(x, t, dt, commit=False)
            except DexikError as exc:  # pragma: no cover - reported below
                failure = f"t = {t:.6g}: {exc}"
            if out_final is not None:
                _record_step(out_final, res, gains, task_log, k)
            statuses.append("final")
            step_t.append(0.0)
            build_t.append(0.0)
            solve_t.append(0.0)
            if on_record is not None:
                on_record(t, x, values)
            break
        t0 = time.perf_counter()
        try:
            out = controller.step(x, t, dt)
            xdot = out.result.velocity
            if integrator == "rk4":
                k2 = controller.step(
                    x + 0.5 * dt * xdot, t + 0.5 * dt, dt, commit=False
                ).result.velocity
                k3 = controller.step(
                    x + 0.5 * dt * k2, t + 0.5 * dt, dt, commit=False
                ).result.velocity
                k4 = controller.step(x + dt * k3, t + dt, dt, commit=False).result.velocity
                x_next = x + dt / 6.0 * (xdot + 2 * k2 + 2 * k3 + k4)
            else:
                x_next = x + dt * xdot
            if not np.all(np.isfinite(x_next)):
                raise NumericalError(f"the state became non-finite at t = {t + dt:.6g}")
        except DexikError as exc:
            failure = f"t = {t:.6g}: {type(exc).__name__}: {exc}"
            log.error("simulation stopped at step %d: %s", k, failure)
            statuses.append("failed")
            step_t.append(time.perf_counter() - t0)
            build_t.append(0.0)
            solve_t.append(0.0)
            _pad(k + 1, res, gains, task_log)
            break
        step_t.append(time.perf_counter() - t0)
        build_t.append(out.result.build_time)
        solve_t.append(out.result.solve_time)
        statuses.append(out.result.status)
        method, backend = out.result.method, out.result.backend
        _record_step(out, res, gains, task_log, k)
        if on_record is not None:
            on_record(t, x, values)
        x = x_next
        if progress is not None:
            progress(k + 1, steps)
    n_rec = len(times)
    _pad(n_rec, res, gains, task_log)
    return TimeHistory(
        variable_names=list(model.variable_names),
        time=np.array(times),
        states=np.array(states).reshape(n_rec, model.n_variables),
        signals={k: np.array(v) for k, v in sig.items()},
        residuals={k: np.array(v[:n_rec]) for k, v in res.items()},
        gains={k: np.array(v[:n_rec]) for k, v in gains.items()},
        tasks={k: np.array(v[:n_rec]) for k, v in task_log.items()},
        statuses=statuses,
        step_times=np.array(step_t),
        build_times=np.array(build_t),
        solve_times=np.array(solve_t),
        failure=failure,
        failures=sum(1 for s in statuses if s == "failed"),
        method=method,
        backend=backend,
    )


def _record_step(
    out: StepOutput,
    res: dict[str, list[float]],
    gains: dict[str, list[float]],
    tasks: dict[str, list[float]],
    k: int,
) -> None:
    for report in out.result.levels:
        res.setdefault(f"residual.{report.name}", [math.nan] * k).append(report.residual)
    pose = None
    for level in out.levels:
        for task in level.tasks:
            gains.setdefault(f"gain.{task.name}", [math.nan] * k).append(
                task.gain if task.active else 0.0
            )
            if "value" in task.info:
                tasks.setdefault(f"value.{task.name}", [math.nan] * k).append(task.info["value"])
            if task.kind == "equality" and task.error is not None:
                tasks.setdefault(f"error.{task.name}", [math.nan] * k).append(
                    float(np.linalg.norm(task.error))
                )
            if "mean_error_norm" in task.info and pose is None:
                pose = task.info["mean_error_norm"]
    if pose is not None:
        res.setdefault("pose_error", [math.nan] * k).append(pose)
    _pad(k + 1, res, gains, tasks)


def _pad(n: int, *dicts: dict[str, list[float]]) -> None:
    for d in dicts:
        for v in d.values():
            while len(v) < n:
                v.append(math.nan)
