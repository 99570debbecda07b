"""The free-hand HQP step in one compiled call (``dexik._core.FreeHandStep``).

A free hand (:class:`~dexik.kinematics.free_hand.FreeHandModel`, ``x = q``) with a stack of the
built-in free-hand tasks is resolved by :class:`CompiledFreeHandStep` in one C++ call
(``src/cpp/freehand_step.cpp``) that

1. evaluates the tree (eq. 1; :mod:`dexik.kinematics.spatial_compiled`: the joint map of mimic
   joints included),
2. writes the rows of every task as the Python tasks do (:meth:`FunctionTask.rows
   <dexik.tasks.task.FunctionTask.rows>`): ``track`` ``J_g xdot = k (g_ref - g)``, ``bound``
   ``gamma (g_min - g)/dt <= J_g xdot <= gamma (g_max - g)/dt``, for
   :class:`~dexik.tasks.frame.FramePositionTask` (``g = p_f``, ``J_v``),
   :class:`~dexik.tasks.frame.FrameOrientationTask` (``g = -log(R_d R_f^T)``, ``J_w``; planar the
   wrapped angle), :class:`~dexik.tasks.posture.PostureTask` and
   :class:`~dexik.tasks.joint_limit.JointLimitTask` (``g = S x``, ``J = S``), and
   :class:`~dexik.tasks.rate_bounds.RateBoundsTask` (``|xdot_k| <= r_k``),
3. stacks the levels as :class:`~dexik.solvers.hqp.HqpSolver` does (active tasks, rows scaled by
   ``sqrt(weight)``) and runs the compiled cascade of
   :class:`~dexik.solvers.compiled.CompiledHqpSolver` (every level QP certified by its KKT
   conditions), and
4. writes the reports of :class:`~dexik.solvers.hqp.HqpSolver` (per level the equality residual,
   the inequality violation, the active and the relaxed rows; the step status).

Covered (:func:`unsupported_reason` says what is not): a :class:`FreeHandModel` on a
:class:`~dexik.kinematics.chain.Hand` or :class:`~dexik.kinematics.urdf.MimicHand`; the task
types above (their exact classes), function tasks with a :class:`~dexik.tasks.activation.Constant`
gain and no threshold; an :class:`HqpSolver` (or :class:`CompiledHqpSolver`) on the ``default``
backend without damping. The gains, weights, modes and bounds are read when the step is built;
the targets (``set_target``) are read at every step; :meth:`CompiledFreeHandStep.changed` says
when another watched attribute (gain, weight, mode, bounds, gamma, frame, the bound selection or
rate limits) was replaced, and :class:`~dexik.simulate.Controller` then builds the step again
(as it does the fused planar step of :mod:`dexik.solvers.fused`). Both checks cost one integer
comparison per step while nothing was assigned: every assignment of a watched attribute (or a
target) on any task bumps a generation counter (:data:`dexik.tasks.task.BUILD_ATTRIBUTES`,
:data:`~dexik.tasks.task.TARGET_ATTRIBUTES`), and only a new generation makes the step compare
its watched attributes by identity. The core writes a step into one buffer (velocity, reports,
its copy of ``x``, its build and solve times); the step's :class:`FreeHandStepResult` reads the
``levels``, ``info`` and times from it on first access. A step that needs no QP takes the
cascade's shortcut pass in the core (``src/cpp/freehand_step.cpp``: the cascade's own answer
without its allocations), the others the full cascade. A step whose rows are not finite or whose
cascade the core cannot certify returns None: the caller runs the Python path, which raises the
error naming the task or solves the step by the Python cascade.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import is_
from typing import Any

import numpy as np

from dexik._types import FloatArray
from dexik.kinematics.chain import Hand
from dexik.kinematics.free_hand import FreeHandModel
from dexik.kinematics.spatial_compiled import available as _tree_available
from dexik.kinematics.spatial_compiled import flat_tree
from dexik.kinematics.urdf import MimicHand
from dexik.solvers.hqp import HqpSolver
from dexik.solvers.result import LazyStepResult, LevelReport, StepResult
from dexik.tasks.activation import Constant
from dexik.tasks.frame import FrameOrientationTask, FramePositionTask
from dexik.tasks.joint_limit import JointLimitTask
from dexik.tasks.posture import PostureTask
from dexik.tasks.rate_bounds import RateBoundsTask
from dexik.tasks.task import (
    BUILD_GENERATION,
    TARGET_GENERATION,
    FunctionTask,
    Task,
)

try:
    from dexik import _core  # type: ignore[attr-defined]
except ImportError:  # pragma: no cover - built by every install
    _core = None

__all__ = ["CompiledFreeHandStep", "FreeHandStepResult", "unsupported_reason"]

_KIND = {FramePositionTask: 0, FrameOrientationTask: 1, PostureTask: 2, JointLimitTask: 2}
_STATUS = ("ok", "compromise", "relaxed")


def _rebuild(
    model: FreeHandModel,
    levels: Sequence[Sequence[Task]],
    solver: HqpSolver,
    level_names: Sequence[str] | None,
    householder: bool,
) -> CompiledFreeHandStep:
    return CompiledFreeHandStep(model, levels, solver, level_names, householder=householder)


def unsupported_reason(model: Any, levels: Sequence[Sequence[Task]], solver: Any) -> str | None:
    """Why the compiled step does not cover this model, stack and solver (None: it does)."""
    if _core is None or not _tree_available() or not hasattr(_core, "FreeHandStep"):
        return "the compiled core is not built (pip install -e .)"
    if type(model) is not FreeHandModel:
        return f"model {type(model).__name__}: the compiled step covers FreeHandModel"
    if type(model.hand) not in (Hand, MimicHand):
        return f"hand {type(model.hand).__name__}: the compiled step covers Hand and MimicHand"
    if not isinstance(solver, HqpSolver):
        return f"solver {getattr(solver, 'name', solver)!r}: the compiled step covers HqpSolver"
    if solver.backend != "default" or solver.damping != 0.0:
        return "the compiled step covers backend 'default' without damping"
    for level in levels:
        for task in level:
            kind = type(task)
            if kind is RateBoundsTask:
                continue
            if kind not in _KIND:
                return f"task {task.name!r}: type {kind.__name__} has no compiled rows"
            assert isinstance(task, FunctionTask)
            if type(task.gain) is not Constant or task.threshold is not None:
                return f"task {task.name!r}: the compiled rows cover constant gains, no threshold"
    return None


def _watched_names(task: Task) -> tuple[str, ...]:
    """The attributes of ``task`` the compiled step reads when it is built (all in
    :data:`~dexik.tasks.task.BUILD_ATTRIBUTES`: assigning one bumps the build generation)."""
    if isinstance(task, RateBoundsTask):
        return ("_bounds", "_lower")
    names = ("mode", "gain", "threshold", "weight", "lower", "upper", "gamma")
    if isinstance(task, (FramePositionTask, FrameOrientationTask)):
        return (*names, "frame")
    return (*names, "_idx" if isinstance(task, PostureTask) else "_index")


def _target_name(task: Task) -> str:
    """The attribute ``set_target`` replaces (in :data:`~dexik.tasks.task.TARGET_ATTRIBUTES`)."""
    return "target" if isinstance(task, FrameOrientationTask) else "reference"


def _reference_of(task: Task) -> Any:
    """The object ``set_target`` replaces: the orientation target, else the reference."""
    return task.target if isinstance(task, FrameOrientationTask) else task.reference  # type: ignore[attr-defined]


def _flat_reference(task: Task) -> FloatArray:
    return np.ascontiguousarray(np.asarray(_reference_of(task), dtype=np.float64).reshape(-1))


class CompiledFreeHandStep:
    """The compiled step of a free-hand stack (see the module docstring).

    ``levels``: the task lists, highest priority first (the tasks bound to ``model``);
    ``level_names``: their names in the reports. Raise ``ValueError`` when
    :func:`unsupported_reason` is not None.
    """

    def __init__(
        self,
        model: FreeHandModel,
        levels: Sequence[Sequence[Task]],
        solver: HqpSolver,
        level_names: Sequence[str] | None = None,
        *,
        householder: bool = True,
    ) -> None:
        reason = unsupported_reason(model, levels, solver)
        if reason is not None:
            raise ValueError(reason)
        self.model = model
        self.solver = solver
        self._args = (
            list(map(list, levels)),
            list(level_names) if level_names else None,
            householder,
        )
        self.n = model.n_variables
        hand = model.hand
        frames = {f.name: i for i, f in enumerate(getattr(hand, "full", hand).frames)}
        tasks: list[dict[str, Any]] = []
        flat_levels: list[list[int]] = []
        # (core index, task, the attribute set_target replaces, the object seen there)
        self._watch: list[tuple[int, Task, str, Any]] = []
        self._level_tasks: list[tuple[str, ...]] = []
        # (task, attribute, the object seen there): a replaced one means build the step again
        self._watched: list[tuple[Task, str, Any]] = []
        self._watched_columns: tuple[tuple[Any, ...], ...] | None = None
        needs_tree = False
        for level in levels:
            indices: list[int] = []
            names: list[str] = []
            for task in level:
                spec = self._spec(task, frames, model)
                needs_tree = needs_tree or spec["kind"] in (0, 1)
                indices.append(len(tasks))
                if spec["kind"] == 3 or spec["bound"] or spec["gain"] > 0.0:
                    names.append(task.name)
                if spec["kind"] != 3 and not spec["bound"]:
                    attr = _target_name(task)
                    self._watch.append((len(tasks), task, attr, getattr(task, attr)))
                tasks.append(spec)
                self._watched += [(task, a, getattr(task, a)) for a in _watched_names(task)]
            flat_levels.append(indices)
            self._level_tasks.append(tuple(names))
        names_given = list(level_names) if level_names is not None else []
        self.level_names = [
            names_given[k] if k < len(names_given) and names_given[k] else f"level {k}"
            for k in range(len(levels))
        ]
        preset = solver.preset
        self._core = _core.FreeHandStep(
            {
                "n": self.n,
                "tree": flat_tree(hand) if needs_tree else None,
                "tasks": tasks,
                "levels": flat_levels,
                "rank_tol": solver.rank_tol,
                "band": preset.band,
                "tolerance": preset.tolerance,
                "min_norm": solver.regularization == "min-norm",
                "unconstrained_first": solver.unconstrained_first,
                "householder_levels": householder,
            }
        )
        self._out_size = int(self._core.out_size)
        self._buffer_size = int(self._core.buffer_size)
        self._n_levels = len(levels)
        self._backend = solver.backend
        self._solver_name = preset.solver
        #: why the last step went to the Python path ("" when it did not)
        self.last_failure = ""
        # the generations seen (after the binds above): equal counters mean nothing was assigned
        self._build_seen = BUILD_GENERATION[0]
        self._targets_seen = TARGET_GENERATION[0]

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle and deepcopy rebuild the core object from the model, the tasks and the solver
        (copied with them: a copied controller's step reads its own tasks)."""
        levels, names, householder = self._args
        return (_rebuild, (self.model, levels, self.solver, names, householder))

    @staticmethod
    def _spec(task: Task, frames: dict[str, int], model: FreeHandModel) -> dict[str, Any]:
        spec: dict[str, Any] = {
            "bound": False,
            "gain": 1.0,
            "sw": 1.0,
            "lower": -math.inf,
            "upper": math.inf,
            "gamma": 0.5,
            "ref": np.zeros(0),
        }
        if isinstance(task, RateBoundsTask):
            if task._bounds is None:
                task.bind(model)
            spec.update(
                kind=3,
                dim=model.n_variables,
                rb_lo=np.ascontiguousarray(task._lower, dtype=np.float64),
                rb_hi=np.ascontiguousarray(task._bounds, dtype=np.float64),
            )
            return spec
        assert isinstance(task, FunctionTask) and isinstance(task.gain, Constant)
        kind = _KIND[type(task)]
        spec.update(
            kind=kind,
            bound=task.mode == "bound",
            gain=float(task.gain.scale),
            sw=float(np.sqrt(task.weight)),
            lower=float(task.lower),
            upper=float(task.upper),
            gamma=float(task.gamma),
            ref=_flat_reference(task),
        )
        if isinstance(task, (FramePositionTask, FrameOrientationTask)):
            task.bind(model)
            spec["frame"] = frames[task.frame]
            spec["planar"] = bool(model.planar)
            if isinstance(task, FramePositionTask):
                spec["dim"] = 2 if model.planar else 3
            else:
                spec["dim"] = 1 if model.planar else 3
        else:
            task.bind(model)
            idx = task._idx if isinstance(task, PostureTask) else task._index  # type: ignore[attr-defined]
            spec["idx"] = np.ascontiguousarray(idx, dtype=np.int64)
            spec["dim"] = len(idx)
        return spec

    def changed(self) -> bool:
        """Whether a watched task attribute (all but the targets) was replaced since the step
        was built (build it again). One integer comparison while no task attribute of
        :data:`~dexik.tasks.task.BUILD_ATTRIBUTES` was assigned anywhere; after an assignment,
        the watched attributes compared by identity (an assignment on another stack's tasks, or
        of the same object, is no change)."""
        generation = BUILD_GENERATION[0]
        if generation == self._build_seen:
            return False
        watched = self._watched_columns
        if watched is None:  # the three columns of _watched, once
            objs, attrs, seen = zip(*self._watched, strict=True) if self._watched else ((), (), ())
            watched = self._watched_columns = (objs, attrs, seen)
        # one pass in C: map(getattr) over the watched objects, compared by identity
        if all(map(is_, map(getattr, watched[0], watched[1]), watched[2])):
            self._build_seen = generation
            return False
        return True

    def _read_targets(self) -> bool:
        """Hand the core every target replaced since the last step (False: one it does not
        take, :attr:`last_failure` says which)."""
        core = self._core
        watch = self._watch
        for j in range(len(watch)):
            i, task, attr, seen = watch[j]
            ref = getattr(task, attr)
            if ref is not seen:
                try:
                    core.set_reference(i, _flat_reference(task))
                except ValueError as exc:  # a target the compiled rows do not take
                    self.last_failure = f"task {task.name!r}: {exc}"
                    return False
                watch[j] = (i, task, attr, ref)
        return True

    def step(self, x: FloatArray, dt: float) -> StepResult | None:
        """The :class:`StepResult` of the stack at ``x`` (None: take the Python path)."""
        generation = TARGET_GENERATION[0]
        if generation != self._targets_seen:  # a target was assigned (on some task)
            if not self._read_targets():
                return None
            self._targets_seen = generation
        # one buffer per step (the result's velocity is a view of it): the velocity, the level
        # values, the integer output and the core's build and solve times
        buf = np.empty(self._buffer_size)
        try:
            code = self._core.step_into(x, dt, buf)
        except (TypeError, ValueError):  # not a float vector of n entries (nanobind's check)
            x = np.ascontiguousarray(x, dtype=np.float64)
            if x.shape != (self.n,):
                self.last_failure = f"x has shape {x.shape}"
                return None
            code = self._core.step_into(x, float(dt), buf)
        if code > 2:
            self.last_failure = "non-finite rows" if code == 3 else str(self._core.reason)
            return None
        if self.last_failure:
            self.last_failure = ""
        return FreeHandStepResult(self, buf, code)

    def _level_reports(self, buf: FloatArray) -> list[LevelReport]:
        """The per-level reports from the core's buffer (``FreeHandStep.step_into``,
        src/cpp/freehand_step.hpp): the velocity, per level (eq_res, viol), then as numbers 4
        counts, the ranks, per level the (active, relaxed) row counts, then the rows."""
        n, L = self.n, self._n_levels
        at = self._out_size
        vals = buf[n:at].tolist()
        head = 4 + 3 * L
        ints = [int(v) for v in buf[at : at + head].tolist()]
        used = sum(ints[4 + L : head])
        ilist = [int(v) for v in buf[at + head : at + head + used].tolist()] if used else []
        reports = []
        pos = 0
        names, tasks = self.level_names, self._level_tasks
        for k in range(L):
            eq_res, viol = vals[2 * k], vals[2 * k + 1]
            na, nr = ints[4 + L + 2 * k], ints[5 + L + 2 * k]
            reports.append(
                LevelReport(
                    names[k],
                    math.hypot(eq_res, viol),
                    eq_res,
                    viol,
                    tuple(ilist[pos : pos + na]) if na else (),
                    tuple(ilist[pos + na : pos + na + nr]) if nr else (),
                    tasks[k],
                )
            )
            pos += na + nr
        return reports

    def _info(self, buf: FloatArray, solve_time: float) -> dict[str, object]:
        L = self._n_levels
        at = self._out_size
        ints = [int(v) for v in buf[at : at + 4 + L].tolist()]
        return {
            "solver": self._solver_name,
            "ranks": ints[4 : 4 + L],
            "qp_count": ints[0],
            "polished": 0,
            "unconstrained_steps": ints[1],
            "backend_time": solve_time,
            "engine": "compiled-step",
        }


class FreeHandStepResult(LazyStepResult):
    """The :class:`StepResult` of a compiled free-hand step: ``velocity``, ``status`` and the
    times at once (``build_time``: the core's kinematics and task rows, ``solve_time``: its
    cascade and reports), ``levels`` and ``info`` built from the core's buffer on first access
    (both may be assigned, as on a plain result). Pickled and copied as a plain
    :class:`StepResult`."""

    def __init__(self, step: CompiledFreeHandStep, buf: FloatArray, status: int) -> None:
        d = self.__dict__
        d["velocity"] = buf[: step.n]
        d["status"] = _STATUS[status]
        d["method"] = "hqp"
        d["backend"] = step._backend
        d["fallbacks"] = []
        d["_source"] = (step, buf)

    def state(self) -> FloatArray:
        """The state ``x`` of the step (the core's copy)."""
        step, buf = self.__dict__["_source"]
        at = step._buffer_size - 2 - step.n
        return buf[at : at + step.n]

    def _times(self) -> None:
        times = self.__dict__["_source"][1][-2:].tolist()
        self.__dict__.setdefault("_build_time", times[0])
        self.__dict__.setdefault("_solve_time", times[1])

    @property
    def build_time(self) -> float:
        if "_build_time" not in self.__dict__:
            self._times()
        return float(self.__dict__["_build_time"])

    @build_time.setter
    def build_time(self, value: float) -> None:
        self.__dict__["_build_time"] = value

    @property
    def solve_time(self) -> float:
        if "_solve_time" not in self.__dict__:
            self._times()
        return float(self.__dict__["_solve_time"])

    @solve_time.setter
    def solve_time(self, value: float) -> None:
        self.__dict__["_solve_time"] = value

    def _level_reports(self) -> list[LevelReport]:
        step, buf = self.__dict__["_source"]
        return step._level_reports(buf)

    def _info(self) -> dict[str, object]:
        step, buf = self.__dict__["_source"]
        return step._info(buf, self.solve_time)

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            StepResult,
            (
                self.velocity,
                self.levels,
                self.status,
                self.method,
                self.backend,
                self.build_time,
                self.solve_time,
                self.fallbacks,
                self.info,
            ),
        )
