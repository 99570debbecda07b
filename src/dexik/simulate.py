"""Closed-loop integration of a task stack and the time-history log.

A :class:`Controller` holds the model, the priority levels (lists of tasks, highest first) and a
solver (CLIK or HQP: anything with ``solve(levels) -> StepResult``). ``velocity(x, t, dt)`` evaluates
the grasp once, every task on it, and solves. :func:`simulate` integrates ``xdot`` with a fixed-step
explicit Euler (the paper's discrete CLIK) or classical RK4 scheme and records, at every step, the
state, every named signal, each level's residual, every task's gain/activation, the solver status
and the step times. A failure (a solver error that no fallback absorbed, a non-finite state) ends
the run: the history up to the failing step is kept and the failure recorded, never lost.

Under Euler, while the controller takes the fused planar step or the spatial grasp step of a
stack of built-in tasks (:mod:`dexik.solvers.fused`, :mod:`dexik.solvers.grasp_compiled`),
:func:`simulate` takes each committed step in one compiled call
(:meth:`~dexik.solvers.fused.FusedStep.advance`: the step and ``x + dt xdot``, numpy's arithmetic
to the bit) and records it from the plan's buffer, with no result objects; every recorded value
is the general loop's (``tests/solvers/test_fused_advance.py``,
``tests/solvers/test_grasp_advance.py``). RK4, the Python engine, mixed
stacks, a step the core declines and a :class:`Controller` whose step methods are replaced take
the general loop.
"""

from __future__ import annotations

import logging
import math
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dexik._types import FloatArray
from dexik.exceptions import DexikError, ModelError, NumericalError
from dexik.kinematics.free_hand import FreeHandModel
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.grasp_compiled import unsupported_reason as grasp_unsupported_reason
from dexik.solvers.compiled import CompiledClikSolver, CompiledHqpSolver
from dexik.solvers.factory import Resolver
from dexik.solvers.freehand_compiled import (
    CompiledFreeHandStep,
    FreeHandStepResult,
    unsupported_reason,
)
from dexik.solvers.fused import (
    FusedStep,
    FusedStepResult,
    compile_step,
    is_built_in,
)
from dexik.solvers.grasp_compiled import CompiledGraspStep, compile_grasp_step, is_grasp_built_in
from dexik.solvers.result import StepResult
from dexik.tasks.rows import LevelRows, TaskRows
from dexik.tasks.task import Task, TaskContext

log = logging.getLogger(__name__)
INTEGRATORS = ("euler", "rk4")
#: the engines of :class:`Controller` (``resolution.engine``)
ENGINES = ("auto", "python", "compiled")


#: the resolver protocol (:class:`dexik.solvers.factory.Resolver`), under its former name
Solver = Resolver


@dataclass
class Signal:
    """A named recorded quantity: a linear combination of variables (``{name: coefficient}``)."""

    name: str
    coefficients: Mapping[str, float]

    def bind(self, model: GraspModel) -> tuple[NDArray[np.intp], FloatArray]:
        """The columns and coefficients of the combination; a name taken by a column of the time
        series or an unknown variable is a ModelError (``at``: ``(variable,)`` for the latter)."""
        if self.name in {"time", "status", "pose_error", *model.variable_names} or (
            self.name.startswith(("residual.", "gain.", "value.", "error."))
        ):
            raise ModelError(
                f"signal name {self.name!r} is taken by a column of the time series (a state "
                "variable, time, status, pose_error, residual.*, gain.*, value.*, error.*); "
                "choose another name"
            )
        idx, coef = [], []
        for var, c in self.coefficients.items():
            if var not in model.variable_names:
                raise ModelError(
                    f"signal {self.name!r}: unknown variable {var!r}; variables: {model.variable_names}",
                    at=(var,),
                )
            idx.append(model.variable_names.index(var))
            coef.append(float(c))
        return np.array(idx, dtype=np.intp), np.array(coef)


@dataclass
class StepOutput:
    result: StepResult
    levels: list[LevelRows]
    context: TaskContext


class _FusedOutput(StepOutput):
    """The output of a fused step (:mod:`dexik.solvers.fused`): ``levels`` and ``context`` are
    built on first access (the rows from the step's buffer, the context by evaluating the model
    at ``x``)."""

    def __init__(
        self,
        result: FusedStepResult,
        model: GraspModel,
        x: FloatArray,
        t: float,
        dt: float,
        commit: bool,
    ) -> None:
        self.__dict__.update(result=result, _args=(model, x, t, dt, commit))

    @property
    def levels(self) -> list[LevelRows]:
        rows = self.__dict__.get("_levels")
        if rows is None:
            rows = self.__dict__["_levels"] = self.result.level_rows()  # type: ignore[attr-defined]
        return rows

    @levels.setter
    def levels(self, value: list[LevelRows]) -> None:
        self.__dict__["_levels"] = value

    @property
    def context(self) -> TaskContext:
        ctx = self.__dict__.get("_context")
        if ctx is None:
            model, x, t, dt, commit = self.__dict__["_args"]
            ctx = self.__dict__["_context"] = TaskContext(model, model.evaluate(x), t, dt, commit)
        return ctx

    @context.setter
    def context(self, value: TaskContext) -> None:
        self.__dict__["_context"] = value


class _FreeHandOutput(StepOutput):
    """The output of a compiled free-hand step (:mod:`dexik.solvers.freehand_compiled`):
    ``levels`` (the tasks' rows, from the tasks as they are then) and ``context`` (the model
    evaluated at ``x``) are built on first access."""

    def __init__(
        self,
        result: StepResult,
        controller: Controller,
        x: FloatArray,
        t: float,
        dt: float,
        commit: bool,
    ) -> None:
        # the state: a view of the compiled step's own copy of x (FreeHandStepResult.state)
        x = result.state() if isinstance(result, FreeHandStepResult) else x.copy()
        self.__dict__.update(result=result, _args=(controller, x, t, dt, commit))

    @property
    def context(self) -> TaskContext:
        ctx = self.__dict__.get("_context")
        if ctx is None:
            controller, x, t, dt, _ = self.__dict__["_args"]
            model = controller.model
            # commit=False: reading the output advances no task state (the step advanced none)
            ctx = self.__dict__["_context"] = TaskContext(model, model.evaluate(x), t, dt, False)
        return ctx

    @context.setter
    def context(self, value: TaskContext) -> None:
        self.__dict__["_context"] = value

    @property
    def levels(self) -> list[LevelRows]:
        rows = self.__dict__.get("_levels")
        if rows is None:
            ctx = self.context
            c = self.__dict__["_args"][0]
            rows = self.__dict__["_levels"] = [
                LevelRows(tuple(task.rows(ctx) for task in level), name)
                for level, name in zip(c.levels, c.level_names, strict=True)
            ]
        return rows

    @levels.setter
    def levels(self, value: list[LevelRows]) -> None:
        self.__dict__["_levels"] = value


class Controller:
    """Model + priority levels + solver; see the module docstring.

    ``engine`` (``resolution.engine``, :func:`dexik.make_experiment`'s ``engine``):

    - ``"python"`` (the default here) evaluates the model and every task in Python and hands the
      rows to ``solver``;
    - ``"auto"`` takes one compiled call per step where a compiled step covers the stack: the
      fused planar step (:mod:`dexik.solvers.fused`: a planar grasp; the rows of tasks that are
      not built in come from Python, the rest from the core), else the compiled free-hand step
      (:mod:`dexik.solvers.freehand_compiled`: a :class:`~dexik.FreeHandModel` with the built-in
      free-hand tasks on the HQP), else, for a spatial grasp, the compiled spatial grasp step
      (:mod:`dexik.solvers.grasp_compiled`: contacts on planes, spheres and cylinders; the rows
      of tasks that are not built in from Python), else the Python path, whole;
    - ``"compiled"`` the same, raising :class:`~dexik.exceptions.ModelError` when neither
      compiled step covers the stack and the solver is not itself on the core (a
      :class:`~dexik.solvers.compiled.CompiledHqpSolver` or ``CompiledClikSolver`` of covered
      options; for a planar grasp with tasks that are not built in, the check needs their rows:
      at the first step).

    Why the Python path ran: :attr:`fused_reason` ("" while a compiled step is used; for a
    :class:`~dexik.FreeHandModel` the free-hand step's reason, for a spatial grasp the spatial
    grasp step's, else the planar step's; ``"step
    declined: ..."`` for a step the core declined, taken by the Python path) and, on the Python
    path's results with engine ``auto``/``compiled``, ``info["fused_failure"]``. Which engine
    ran: ``info["engine"]``, ``"fused"`` (the planar step), ``"compiled-step"`` (the free-hand
    step), ``"fused-spatial"`` (the spatial grasp step), ``"compiled"`` (only the resolver on
    the core: :class:`~dexik.solvers.compiled.CompiledHqpSolver`) or ``"python"``. A compiled step's
    output builds its ``levels`` and ``context`` on first access. The stack is compiled again
    when the solver, the model, the levels or a watched task attribute (gain, weight, mode,
    bounds, binding; the planar step also the target) change; the free-hand step reads new
    targets (``set_target``) at every step without a rebuild.
    """

    def __init__(
        self,
        model: GraspModel,
        levels: Sequence[Sequence[Task]],
        solver: Solver,
        *,
        level_names: Sequence[str] | None = None,
        engine: str = "python",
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
        dup = [n for n in self.level_names if self.level_names.count(n) > 1]
        if dup:
            raise ModelError(
                f"level name {dup[0]!r} is used twice; level names must be unique", at=("levels",)
            )
        self.solver = solver
        if engine not in ENGINES:
            raise ModelError(f"controller: engine {engine!r} is not one of {list(ENGINES)}")
        #: ``"auto"``/``"compiled"``: one compiled call per step where the stack is covered
        #: (:mod:`dexik.solvers.fused`); ``"python"``: the Python path always
        self.engine = engine
        #: why no compiled step is used ("" when one is, or with engine "python")
        self.fused_reason = ""
        self._fused: FusedStep | CompiledFreeHandStep | None = None
        self._fused_key: tuple[object, ...] | None = None
        for level in self.levels:
            for task in level:
                task.bind(model)
        if engine == "compiled":
            # the check that needs no state now (a mixed planar stack: at the first step)
            self._compiled_or_raise(self._fused_step(None, 0.0, 0.0))

    @property
    def tasks(self) -> list[Task]:
        return [t for level in self.levels for t in level]

    def __getstate__(self) -> dict[str, object]:
        # the compiled plan does not pickle: copies and pickles compile the stack again
        state = self.__dict__.copy()
        state["_fused"] = state["_fused_key"] = None
        return state

    def reset(self) -> None:
        for task in self.tasks:
            task.reset()

    def step(self, x: FloatArray, t: float, dt: float, *, commit: bool = True) -> StepOutput:
        reuse: dict[int, TaskRows] = {}
        ctx: TaskContext | None = None
        if self.engine != "python":
            fused = self._fused_step(x, t, dt)
            if fused is None:
                if self.engine == "compiled":
                    self._compiled_or_raise(fused)
            elif isinstance(fused, CompiledFreeHandStep):
                out = fused.step(x, dt)
                if out is not None:
                    self.fused_reason = ""
                    return _FreeHandOutput(out, self, x, t, dt, commit)
                self.fused_reason = f"step declined: {fused.last_failure}"
            else:
                res = fused.step(x, t, dt, commit)
                if res is not None:
                    self.fused_reason = ""
                    return _FusedOutput(res, self.model, x, t, dt, commit)
                self.fused_reason = f"step declined: {fused.reason}"
                if fused.last_context is not None and fused.last_context.commit == commit:
                    # a mixed stack: its Python tasks' rows of this step, evaluated once
                    reuse, ctx = fused.last_external, fused.last_context
                    fused.last_external, fused.last_context = {}, None
        return self._python_step(x, t, dt, commit, reuse, ctx)

    def _python_step(
        self,
        x: FloatArray,
        t: float,
        dt: float,
        commit: bool,
        reuse: dict[int, TaskRows],
        ctx: TaskContext | None,
    ) -> StepOutput:
        """The Python path of :meth:`step`: the model and the rows in Python (``reuse``: rows
        already evaluated this step, by ``id`` of the task, on ``ctx``), then the solver."""
        if ctx is None:
            ctx = TaskContext(self.model, self.model.evaluate(x), t, dt, commit=commit)
        rows = [
            LevelRows(
                tuple(reuse[id(task)] if id(task) in reuse else task.rows(ctx) for task in level),
                name,
            )
            for level, name in zip(self.levels, self.level_names, strict=True)
        ]
        result = self.solver.solve(rows)
        if self.engine != "python":
            result.info.setdefault("engine", "python")
            result.info["fused_failure"] = self.fused_reason
        return StepOutput(result, rows, ctx)

    def step_result(self, x: FloatArray, t: float, dt: float, *, commit: bool = True) -> StepResult:
        """``step(x, t, dt, commit=commit).result`` (what :func:`dexik.solve_ik` returns): with
        the compiled free-hand step in use, its result without the :class:`StepOutput` around
        it (the rest as :meth:`step`)."""
        fused = self._fused
        if type(fused) is CompiledFreeHandStep and self._fused_step(x, t, dt) is fused:
            result = fused.step(x, dt)
            if result is not None:
                self.fused_reason = ""
                return result
        return self.step(x, t, dt, commit=commit).result

    def _compiled_or_raise(self, step: FusedStep | CompiledFreeHandStep | None) -> None:
        """Engine ``compiled``: raise when neither compiled step covers the stack and the
        resolver itself does not run on the core (a :class:`CompiledHqpSolver` or a
        :class:`CompiledClikSolver` of covered options, as ``resolution.engine: compiled``
        builds for a stack no compiled step covers, e.g. a spatial grasp)."""
        if step is None and self._fused_key is not None and not _resolver_on_core(self.solver):
            raise ModelError(
                f"controller: engine 'compiled': {self.fused_reason}; use engine 'auto' or "
                "'python' for this stack"
            )

    def _fused_step(
        self, x: FloatArray | None, t: float, dt: float
    ) -> FusedStep | CompiledFreeHandStep | None:
        """The compiled step of the current stack (rebuilt when the solver, the model, the
        levels or a watched task attribute changed), or None with :attr:`fused_reason` set.
        ``x`` None: a mixed planar stack (its Python rows needed at a state) is left for later."""
        key = self._fused_key
        if (
            key is None
            or key[0] is not self.solver
            or key[1] is not self.model
            or key[2] is not self.model._planar_evaluator
            or key[3] != self.levels
            or key[4] != self.level_names
            or (self._fused is not None and self._fused.changed())
        ):
            built: FusedStep | CompiledFreeHandStep | str
            if self.model._planar_evaluator is not None:
                external = None
                others = [task for task in self.tasks if not is_built_in(task, self.model)]
                if others:
                    if x is None:
                        return None
                    # a mixed stack: the other tasks' rows from Python (their shapes at x)
                    probe = TaskContext(self.model, self.model.evaluate(x), t, dt, commit=False)
                    external = {id(task): task.rows(probe) for task in others}
                built = compile_step(
                    self.model, self.levels, self.level_names, self.solver, external
                )
            elif isinstance(self.model, FreeHandModel):
                built = f"grasp {self.model.name!r} is spatial (the fused step: planar grasps)"
            else:
                spatial = self._spatial_grasp_step(x, t, dt)
                if spatial is None:
                    return None
                built = spatial
            if isinstance(built, str):
                reason = unsupported_reason(self.model, self.levels, self.solver)
                if reason is None:
                    built = CompiledFreeHandStep(
                        self.model,  # type: ignore[arg-type]
                        self.levels,
                        self.solver,  # type: ignore[arg-type]
                        self.level_names,
                    )
                elif isinstance(self.model, FreeHandModel):
                    built = reason
            self._fused_key = (
                self.solver,
                self.model,
                self.model._planar_evaluator,
                [list(level) for level in self.levels],
                list(self.level_names),
            )
            if isinstance(built, str):
                self._fused, self.fused_reason = None, built
            else:
                self._fused, self.fused_reason = built, ""
        return self._fused

    def _spatial_grasp_step(
        self, x: FloatArray | None, t: float, dt: float
    ) -> CompiledGraspStep | str | None:
        """The compiled step of a spatial grasp's stack (:mod:`dexik.solvers.grasp_compiled`)
        or why there is none; None for a mixed stack without a state (as the planar step)."""
        reason = grasp_unsupported_reason(self.model)
        if reason is not None:
            return reason
        others = [task for task in self.tasks if not is_grasp_built_in(task, self.model)]
        external = None
        if others:
            if x is None:
                return None
            probe = TaskContext(self.model, self.model.evaluate(x), t, dt, commit=False)
            external = {id(task): task.rows(probe) for task in others}
        return compile_grasp_step(self.model, self.levels, self.level_names, self.solver, external)


#: the methods of :class:`Controller` that :func:`_advance` stands for (as defined above)
_OWN_STEP = {name: getattr(Controller, name) for name in ("step", "_fused_step", "_python_step")}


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


class Recorder:
    """The growing time history of one run; ``row(k)`` gives step k as ``{column: value}``."""

    def __init__(self, model: GraspModel, signals: Sequence[Signal]) -> None:
        self.variable_names = list(model.variable_names)
        self.bound = [(s.name, *s.bind(model)) for s in signals]
        self.times: list[float] = []
        self.states: list[FloatArray] = []
        self.sig: dict[str, list[float]] = {s.name: [] for s in signals}
        self._res: dict[str, list[float]] = {}
        self._gains: dict[str, list[float]] = {}
        self._tasks: dict[str, list[float]] = {}
        #: the recorded values of the latest advanced steps (one list per step, in the order of
        #: ``_fused_columns``), moved into the columns by :meth:`_flush` before any reads them
        self._pending: list[list[float]] = []
        self._fused_extends: list[Callable[[Sequence[float]], None]] = []
        self.statuses: list[str] = []
        self.step_t: list[float] = []
        self.build_t: list[float] = []
        self.solve_t: list[float] = []
        self.fallback_steps = 0
        self.fallback_examples: list[str] = []
        #: per level, the steps at which it had unmet rows (``LevelReport.relaxed_rows``)
        self.level_unmet: dict[str, int] = {}
        self._fused_columns: object = None  # the columns of the last fused step
        self._fused_appends: list[Callable[[float], None]] = []
        #: signals of one or two variables with coefficients +-1 (the products are exact, so
        #: ``(0.0 + c0 x0) + c1 x1`` in Python floats is the value ``coef @ x[idx]`` gives, to
        #: the bit, signed zeros and non-finite values included): (append, i0, c0, i1, c1),
        #: i1 = -1 for one variable; the others by ``coef @ x[idx]``
        self._exact_signals: list[tuple[Callable[[float], None], int, float, int, float]] = []
        self._dot_signals: list[tuple[Callable[[float], None], NDArray[np.intp], FloatArray]] = []
        for name, idx, coef in self.bound:
            append = self.sig[name].append
            ci, cc = idx.tolist(), coef.tolist()
            if 1 <= len(ci) <= 2 and all(c in (1.0, -1.0) for c in cc):
                two = len(ci) == 2
                self._exact_signals.append(
                    (append, ci[0], cc[0], ci[1] if two else -1, cc[1] if two else 0.0)
                )
            else:
                self._dot_signals.append((append, idx, coef))

    @property
    def res(self) -> dict[str, list[float]]:
        """The ``residual.*`` and ``pose_error`` columns, by name."""
        if self._pending:
            self._flush()
        return self._res

    @property
    def gains(self) -> dict[str, list[float]]:
        """The ``gain.*`` columns, by name."""
        if self._pending:
            self._flush()
        return self._gains

    @property
    def tasks(self) -> dict[str, list[float]]:
        """The ``value.*`` and ``error.*`` columns, by name."""
        if self._pending:
            self._flush()
        return self._tasks

    def _flush(self) -> None:
        """Move the pending rows of advanced steps into their columns (one extend a column)."""
        pending = self._pending
        self._pending = []
        for extend, column in zip(self._fused_extends, zip(*pending, strict=True), strict=True):
            extend(column)

    def sample(self, t: float, x: FloatArray) -> None:
        self.times.append(t)
        self.states.append(x.copy())
        if self._exact_signals:
            xs = x.tolist()
            for append, i0, c0, i1, c1 in self._exact_signals:
                v = 0.0 + c0 * xs[i0]
                append(v if i1 < 0 else v + c1 * xs[i1])
        for append, idx, coef in self._dot_signals:
            append(float(coef @ x[idx]))

    def step(self, status: str, out: StepOutput | None, wall: float) -> None:
        k = len(self.statuses)
        self.statuses.append(status)
        self.step_t.append(wall)
        self.build_t.append(0.0 if out is None else out.result.build_time)
        self.solve_t.append(0.0 if out is None else out.result.solve_time)
        result = None if out is None else out.result
        if isinstance(result, FusedStepResult) and result.record_columns is not None:
            self._record_fused(result, status, k)
            return
        if out is not None:
            _record_step(out, self.res, self.gains, self.tasks, k)
            if status != "final":
                for report in out.result.levels:
                    if report.relaxed_rows:
                        self.level_unmet[report.name] = self.level_unmet.get(report.name, 0) + 1
            if out.result.fallbacks:
                self.fallback_steps += 1
                if len(self.fallback_examples) < 5:
                    self.fallback_examples.append(
                        f"t = {self.times[k]:.6g}: {out.result.fallbacks}"
                    )
        _pad(k + 1, self.res, self.gains, self.tasks)

    def _record_fused(self, result: FusedStepResult, status: str, k: int) -> None:
        """:func:`_record_step` for a fused step (:meth:`_record_values` of its values)."""
        columns = result.record_columns
        assert columns is not None  # a stack of built-in tasks only (Recorder.step checks)
        unmet = result.unmet_levels() if status != "final" else []
        self._record_values(columns, result.record_values(), k, unmet)

    def step_advanced(self, status: str, wall: float, fused: FusedStep) -> None:
        """:meth:`step` for a committed step of :meth:`FusedStep.advance` (its buffer
        ``fused.last_out``, its status ``status``): what :meth:`step` records for the same
        step's result."""
        row = fused.record_row(fused.last_out)
        n_levels = len(fused.level_names)
        k = len(self.statuses)
        self.statuses.append(status)
        self.step_t.append(wall)
        self.build_t.append(row[0])
        self.solve_t.append(row[1])
        columns = fused._record_columns
        assert columns is not None  # a stack of built-in tasks only (simulate checks)
        if status != "ok":  # (FusedStep.unmet_levels, from the gathered counts)
            for name, count in zip(fused.level_names, row[2 : 2 + n_levels], strict=True):
                if count:
                    self.level_unmet[name] = self.level_unmet.get(name, 0) + 1
        values = row[2 + n_levels :]
        if columns is self._fused_columns and self._n_columns == len(columns):
            # the same columns as the last fused step's, and no other: the row waits
            self._pending.append(values)
        else:
            self._record_values(columns, values, k, [])

    def _record_values(
        self, columns: tuple[tuple[int, str], ...], values: list[float], k: int, unmet: list[str]
    ) -> None:
        """A fused step's recorded ``values`` appended to ``columns`` in one pass (the columns
        are created, NaN-padded, in the Python path's order the first time); ``unmet``: the
        levels with relaxed rows (counted)."""
        dicts = (self.res, self.gains, self.tasks)  # (the pending rows flushed first)
        if columns is not self._fused_columns:
            for (which, key), value in zip(columns, values, strict=True):
                _append(dicts[which], key, value, k)
            self._fused_columns = columns
            self._fused_appends = [dicts[which][key].append for which, key in columns]
            self._fused_extends = [dicts[which][key].extend for which, key in columns]
        else:
            for append, value in zip(self._fused_appends, values, strict=True):
                append(value)
        if self._n_columns != len(columns):
            _pad(k + 1, *dicts)
        for name in unmet:
            self.level_unmet[name] = self.level_unmet.get(name, 0) + 1

    @property
    def _n_columns(self) -> int:
        """How many residual, gain and task columns there are."""
        return len(self._res) + len(self._gains) + len(self._tasks)

    def columns(self) -> list[str]:
        return [
            "time",
            *self.variable_names,
            *self.sig,
            *self.res,
            *self.gains,
            *self.tasks,
            "status",
        ]

    def row(self, k: int) -> dict[str, float | str]:
        out: dict[str, float | str] = {"time": self.times[k]}
        out.update(zip(self.variable_names, self.states[k].tolist(), strict=True))
        for d in (self.sig, self.res, self.gains, self.tasks):
            for name, values in d.items():
                out[name] = values[k] if k < len(values) else math.nan
        out["status"] = self.statuses[k]
        return out

    def history(self, failure: str | None, method: str, backend: str) -> TimeHistory:
        n = len(self.times)
        _pad(n, self.res, self.gains, self.tasks)
        return TimeHistory(
            variable_names=self.variable_names,
            time=np.array(self.times),
            states=np.array(self.states).reshape(n, len(self.variable_names)),
            signals={k: np.array(v) for k, v in self.sig.items()},
            residuals={k: np.array(v[:n]) for k, v in self.res.items()},
            gains={k: np.array(v[:n]) for k, v in self.gains.items()},
            tasks={k: np.array(v[:n]) for k, v in self.tasks.items()},
            statuses=list(self.statuses),
            step_times=np.array(self.step_t),
            build_times=np.array(self.build_t),
            solve_times=np.array(self.solve_t),
            failure=failure,
            failures=sum(1 for s in self.statuses if s in ("failed", "interrupted")),
            method=method,
            backend=backend,
            extra={
                "fallback_steps": self.fallback_steps,
                "fallback_examples": self.fallback_examples,
                "level_unmet": dict(self.level_unmet),
            },
        )


def simulate(
    controller: Controller,
    x0: FloatArray,
    *,
    duration: float,
    dt: float,
    integrator: str = "euler",
    signals: Sequence[Signal] = (),
    progress: Callable[[int, int], None] | None = None,
    on_row: Callable[[Recorder, int], None] | None = None,
) -> TimeHistory:
    """Integrate the controller's velocities from ``x0`` over ``[0, duration]`` with step ``dt``.

    Recorded at every step k (time ``t_k = k dt``, k = 0..K, ``K = round(duration/dt)``): the
    state, the signals, ``pose_error`` (mean over fingers of the pose-error norms, if an object
    pose task is present), the residual of every level (``residual.<level>``), the gain, value
    and error of every task, the step status. The last sample (t = duration) is evaluated but not
    integrated (status ``final``). ``on_row(recorder, k)`` is called as soon as row k is complete
    (for incremental writing).

    Nothing is lost on failure: an error in a step (any exception, a non-finite state) or an
    interrupt (Ctrl-C) ends the run with status ``failed`` / ``interrupted`` on that row, the
    reason in ``history.failure``, and every row before it kept. An exception that is not a
    :class:`~dexik.exceptions.DexikError` (a defect) is logged in one line, its traceback kept in
    ``history.extra["traceback"]``.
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
    rec = Recorder(model, signals)
    controller.reset()
    failure: str | None = None
    trace: str | None = None
    method = backend = ""
    # explicit Euler on the controller's own step: the fused steps' per-run loop
    fast = integrator == "euler" and _may_advance(controller)
    advanced: FusedStep | None = None
    for k in range(steps + 1):
        t = k * dt
        rec.sample(t, x)
        t0 = time.perf_counter()
        final = k == steps
        try:
            if fast and not final:
                advanced, out, x_next = _advance(controller, x, t, dt)
            else:
                out = controller.step(x, t, dt, commit=not final)
                if not final:
                    x_next = _integrate(controller, out, x, t, dt, integrator)
        except KeyboardInterrupt:
            failure = f"t = {t:.6g}: interrupted"
            rec.step("interrupted", None, time.perf_counter() - t0)
            log.warning("simulation interrupted at step %d (t = %g)", k, t)
        except Exception as exc:  # every failure is recorded, never lost
            failure = f"t = {t:.6g}: {type(exc).__name__}: {exc}"
            if not isinstance(exc, DexikError):
                # a defect, not an input error: one line here, the traceback kept with the run
                trace = traceback.format_exc()
                log.error("unexpected error at step %d: %s (traceback kept)", k, failure)
                log.debug("%s", trace)
            else:
                log.error("simulation stopped at step %d: %s", k, failure)
            rec.step("failed", None, time.perf_counter() - t0)
        else:
            if advanced is not None:
                status = advanced.status(advanced.last_out)
                rec.step_advanced(status, time.perf_counter() - t0, advanced)
                method, backend = advanced.method, advanced.backend
                advanced = None
            else:
                assert out is not None
                rec.step(
                    "final" if final else out.result.status,
                    out,
                    0.0 if final else time.perf_counter() - t0,
                )
                if not final:
                    method, backend = out.result.method, out.result.backend
        if on_row is not None:
            on_row(rec, k)
        if failure is not None or final:
            break
        x = x_next
        if progress is not None:
            progress(k + 1, steps)
    history = rec.history(failure, method, backend)
    if trace is not None:
        history.extra["traceback"] = trace
    return history


#: the compiled steps :func:`_advance` takes by their ``advance`` (the planar and the spatial
#: grasp step; not subclasses, whose ``advance`` may not be their ``step``'s)
_ADVANCING = (FusedStep, CompiledGraspStep)


def _may_advance(controller: Controller) -> bool:
    """Whether :func:`simulate` may take the controller's steps by :func:`_advance`: its step
    methods are :class:`Controller`'s own as defined here (not a subclass's, nor ones replaced
    on the class, e.g. by a test injecting a fault)."""
    cls = type(controller)
    return all(getattr(cls, name) is own for name, own in _OWN_STEP.items())


def _advance(
    controller: Controller, x: FloatArray, t: float, dt: float
) -> tuple[FusedStep | None, StepOutput | None, FloatArray]:
    """One committed explicit-Euler step at ``(x, t)``: ``controller.step`` then
    :func:`_integrate`, to the bit, taken by :meth:`FusedStep.advance` while the fused planar
    step or the spatial grasp step (:data:`_ADVANCING`) of a stack of built-in tasks is in use
    (no result object: the step is in the plan's buffer; returned as ``(plan, None, x_next)``),
    else as :func:`simulate` takes any step (``(None, output, x_next)``)."""
    if controller.engine != "python":
        fused = controller._fused_step(x, t, dt)
        if (
            isinstance(fused, FusedStep)
            and type(fused) in _ADVANCING
            and fused.record_columns is not None
        ):
            x_next = np.empty(x.shape[0])
            code = fused.advance(x, t, dt, True, x_next)
            if code == 1:
                controller.fused_reason = ""
                return fused, None, x_next
            if code == 2:
                raise NumericalError(f"the state became non-finite at t = {t + dt:.6g}")
            # declined: the Python path takes the step (as Controller.step does)
            controller.fused_reason = f"step declined: {fused.reason}"
            out = controller._python_step(x, t, dt, True, {}, None)
            return None, out, _integrate(controller, out, x, t, dt, "euler")
    out = controller.step(x, t, dt, commit=True)
    return None, out, _integrate(controller, out, x, t, dt, "euler")


def _integrate(
    controller: Controller, out: StepOutput, x: FloatArray, t: float, dt: float, integrator: str
) -> FloatArray:
    xdot = out.result.velocity
    if integrator == "rk4":
        k2 = controller.step(x + 0.5 * dt * xdot, t + 0.5 * dt, dt, commit=False).result.velocity
        k3 = controller.step(x + 0.5 * dt * k2, t + 0.5 * dt, dt, commit=False).result.velocity
        k4 = controller.step(x + dt * k3, t + dt, dt, commit=False).result.velocity
        x_next = x + dt / 6.0 * (xdot + 2 * k2 + 2 * k3 + k4)
    else:
        x_next = x + dt * xdot
    # x . x is finite iff every entry is (barring overflow, which the entry-wise test sorts out)
    if not math.isfinite(float(x_next @ x_next)) and not np.all(np.isfinite(x_next)):
        raise NumericalError(f"the state became non-finite at t = {t + dt:.6g}")
    return x_next


def _append(d: dict[str, list[float]], key: str, value: float, k: int) -> None:
    """Append row k's value under ``key`` (a column first seen at row k starts NaN-padded)."""
    column = d.get(key)
    if column is None:
        column = d[key] = [math.nan] * k
    column.append(value)


def _record_step(
    out: StepOutput,
    res: dict[str, list[float]],
    gains: dict[str, list[float]],
    tasks: dict[str, list[float]],
    k: int,
) -> None:
    for report in out.result.levels:
        _append(res, f"residual.{report.name}", report.residual, k)
    pose = None
    for level in out.levels:
        for task in level.tasks:
            _append(gains, f"gain.{task.name}", task.gain if task.active else 0.0, k)
            info = task.info
            if "value" in info:
                _append(tasks, f"value.{task.name}", info["value"], k)
            if task.kind == "equality" and task.error is not None:
                e = task.error
                _append(tasks, f"error.{task.name}", math.sqrt(float(e @ e)), k)
            if pose is None and "mean_error_norm" in info:
                pose = info["mean_error_norm"]
    if pose is not None:
        _append(res, "pose_error", pose, k)
    _pad(k + 1, res, gains, tasks)


def _pad(n: int, *dicts: dict[str, list[float]]) -> None:
    for d in dicts:
        for v in d.values():
            while len(v) < n:
                v.append(math.nan)


def _resolver_on_core(solver: object) -> bool:
    """Whether ``solver`` resolves on the compiled core itself (engine ``compiled`` is then met
    without a compiled step)."""
    if isinstance(solver, CompiledClikSolver):
        return bool(solver._compiled)
    return isinstance(solver, CompiledHqpSolver) and solver.on_core
