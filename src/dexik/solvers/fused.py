"""One compiled call per control step (``dexik._core.StepPlan``, ``src/cpp/step_plan.cpp``).

:func:`compile_step` turns a controller's stack (the planar grasp, the priority levels of
built-in tasks, the resolver) into a :class:`FusedStep` whose :meth:`FusedStep.step` does in one
C++ call what :meth:`dexik.simulate.Controller.step` does in Python: the planar model (eqs. 1,
5-9, :mod:`dexik.kinematics.planar_compiled`), the rows of every task with the arithmetic of its
Python class, the resolution and the reports, written into one flat buffer:

- HQP (:class:`~dexik.solvers.hqp.HqpSolver` or :class:`~dexik.solvers.compiled.CompiledHqpSolver`
  with backend ``"default"``, damping 0): the levels assembled as ``hqp._assemble`` stacks them
  (active tasks, rows scaled by ``sqrt(weight)``, inequality rows with a finite bound to the
  cascade), the certified cascade of ``src/cpp/cascade.cpp`` (the one
  :class:`~dexik.solvers.compiled.CompiledHqpSolver` calls), the reports of ``hqp._report`` and
  the status of :func:`~dexik.solvers.result.step_status`;
- CLIK (:class:`~dexik.solvers.nullspace.ClikSolver` ``inverse="pinv"``,
  ``priority="augmented"``, no weights, centralized; ``activation`` binary or continuous): the
  levels as ``ClikReference._prepare`` stacks them, eq. (13) by ``clik_augmented`` (the one
  :class:`~dexik.solvers.compiled.CompiledClikSolver` calls), the reports of
  ``ClikReference._reports``.

Covered tasks (:data:`COVERED`): ``object_pose`` (the trajectory sampled in Python, per step, from
the task's current ``trajectory``), ``rate_bounds``, ``joint_limit`` and ``posture`` (both modes,
every gain law, thresholds with hysteresis), ``contact_distance`` (signed or absolute),
``centering``, ``contact_patch`` (and the model limits built from these) and ``regularization``.
A *mixed* stack (other tasks beside these: a user's Python task, a gain law of the user's) takes
the rows of those tasks from Python every step (their ``rows(ctx)``, called once per step on the
model evaluated in Python, written into the plan's buffer in place) and the rest from the core;
a task whose rows change shape or kind sends that step to the Python path and the plan is built
again. A spatial grasp, a sliding contact on a chart the core does not evaluate, or other
resolver options make :func:`compile_step` return the reason instead, and the controller keeps
the Python path for the whole stack.

Stateful and mutable task data: the threshold states stay in the tasks' own
:class:`~dexik.tasks.activation.ThresholdState` objects (read before every step, written back
after a committed one: ``commit=False`` evaluates without advancing them, as in Python); a new
target (``set_target``), gain law, weight or binding of a task is noticed before the next step
(the attributes are watched by identity) and rebuilds the plan.

A step the core declines (rows the Python path would reject with an error, a level the cascade
cannot certify, a non-finite velocity) returns ``None`` from :meth:`FusedStep.step`: the caller
takes that step on the Python path, which raises the error or solves it. The results are
:class:`FusedStepResult`, a :class:`~dexik.solvers.result.StepResult` whose level reports and
``info`` are built on first access; :meth:`FusedStepResult.level_rows` rebuilds the step's
:class:`~dexik.tasks.rows.LevelRows` from the buffer.
"""

from __future__ import annotations

import logging
import math
from bisect import bisect_right
from collections.abc import Mapping, Sequence
from operator import is_
from typing import Any

import numpy as np

from dexik._types import FloatArray
from dexik.exceptions import NumericalError
from dexik.kinematics.grasp import GraspModel
from dexik.kinematics.planar_compiled import CompiledPlanarGraspEvaluator, compile_evaluator
from dexik.solvers.result import LazyStepResult, LevelReport
from dexik.tasks.activation import Constant, GainLaw, Ramp, Saturating, SmoothStep
from dexik.tasks.centering import CenteringTask
from dexik.tasks.contact_patch import ContactPatchTask
from dexik.tasks.distance import ContactDistanceTask
from dexik.tasks.joint_limit import JointLimitTask
from dexik.tasks.object_pose import ObjectPoseTask
from dexik.tasks.posture import PostureTask
from dexik.tasks.rate_bounds import RateBoundsTask
from dexik.tasks.regularization import RegularizationTask
from dexik.tasks.rows import LevelRows, TaskRows
from dexik.tasks.task import (
    BUILD_ATTRIBUTES,
    BUILD_GENERATION,
    TARGET_ATTRIBUTES,
    TARGET_GENERATION,
    FunctionTask,
    Task,
    TaskContext,
)
from dexik.trajectory import Trajectory

logger = logging.getLogger(__name__)

try:
    from dexik import _core  # type: ignore[attr-defined]
except ImportError:  # pragma: no cover - built by every install
    _core = None

__all__ = ["COVERED", "FusedStep", "FusedStepResult", "compile_step", "is_built_in"]

#: the task classes the fused step evaluates (exact classes: a subclass may change the rows)
COVERED: tuple[type[Task], ...] = (
    ObjectPoseTask,
    RateBoundsTask,
    JointLimitTask,
    PostureTask,
    ContactDistanceTask,
    CenteringTask,
    ContactPatchTask,
    RegularizationTask,
)

# task types of src/cpp/task_rows.hpp
_OBJECT_POSE, _RATE_BOUNDS, _SELECT, _DISTANCE, _CENTERING, _PATCH, _REGULARIZATION = range(7)
_EXTERNAL = 7
_LAWS: dict[type[GainLaw], int] = {Constant: 0, Ramp: 1, SmoothStep: 2, Saturating: 3}
_GAIN_INPUTS = {"value": 0, "abs": 1, "error_norm": 2}
#: the status of a step by its code in the header
STATUS_NAMES = _STATUS = ("ok", "compromise", "relaxed")
_PER_LEVEL = 8
_PER_TASK = 8

#: the column dictionaries of :class:`dexik.simulate.Recorder` a recorded value goes to
RESIDUALS, GAINS, TASKS = 0, 1, 2


class UnsupportedError(Exception):
    """Why a stack cannot take the fused step (a message, not an error of the user's)."""


def _flat(a: Any) -> FloatArray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1))


def _ints(a: Any) -> Any:
    return np.ascontiguousarray(np.asarray(a, dtype=np.int64).reshape(-1))


def _gain(task: FunctionTask, d: dict[str, Any]) -> None:
    law = task.gain
    code = _LAWS.get(type(law))
    if code is None:
        raise UnsupportedError(f"task {task.name!r}: gain law {type(law).__name__} is not built in")
    d["law"] = code
    d["scale"] = float(law.scale)
    if isinstance(law, (Ramp, SmoothStep)):
        d["start"], d["width"] = float(law.start), float(law.width)
        d["below"] = law.direction == "below"
    elif isinstance(law, Saturating):
        d["start"], d["width"] = float(law.start), float(law.width)


def _function(task: FunctionTask, d: dict[str, Any], m: int) -> list[tuple[object, str, object]]:
    """The mode, bounds, gain, threshold and reference of a function task (FunctionTask.rows)."""
    d["equality"] = task.mode == "track"
    d["weight"] = float(task.weight)
    if not 0.0 < task.weight < math.inf:
        raise UnsupportedError(f"task {task.name!r}: weight {task.weight} (the Python path raises)")
    if task.mode == "bound":
        d["bound"] = True
        d["lower"], d["upper"], d["gamma"] = float(task.lower), float(task.upper), task.gamma
    else:
        ref = np.asarray(task.reference, dtype=float).reshape(-1)
        if ref.size not in (1, m):
            raise UnsupportedError(
                f"task {task.name!r}: reference of {ref.size} values (Python raises)"
            )
        d["reference"] = _flat(ref)
        d["gain_input"] = _GAIN_INPUTS[task.gain_input]
        _gain(task, d)
        th = task.threshold
        if th is not None:
            d["threshold"] = True
            d["th_on"], d["th_off"] = float(th.on), float(th.off if th.off is not None else th.on)
            d["th_below"] = th.direction == "below"
    names = ("mode", "reference", "gain", "gain_input", "threshold", "weight", "lower", "upper")
    return [(task, a, getattr(task, a)) for a in (*names, "gamma")]


def _describe(task: Task, level: int, model: GraspModel) -> tuple[dict[str, Any], list[Any]]:
    """The descriptor of one task for ``dexik._core.StepPlan`` and the attributes to watch."""
    nv = model.n_variables
    kind = type(task)
    d: dict[str, Any] = {"level": level, "equality": True}
    watch: list[tuple[object, str, object]] = []
    if kind is ObjectPoseTask:
        assert isinstance(task, ObjectPoseTask)
        if task._blocks is None:
            task.bind(model)
        if not task.trajectory.planar:
            raise UnsupportedError(f"task {task.name!r}: a spatial trajectory")
        d.update(type=_OBJECT_POSE, m=3 * model.n_contacts, K=_flat(task.K))
        watch += [(task, "K", task.K), (task, "_blocks", task._blocks)]
    elif kind is RateBoundsTask:
        assert isinstance(task, RateBoundsTask)
        if task._bounds is None:
            task.bind(model)
        d.update(
            type=_RATE_BOUNDS,
            m=nv,
            equality=False,
            J=_flat(task._I),
            lo=_flat(task._lower),
            hi=_flat(task._bounds),
        )
        watch += [(task, "_bounds", task._bounds), (task, "_lower", task._lower)]
    elif kind is RegularizationTask:
        assert isinstance(task, RegularizationTask)
        if task._I is None:
            task.bind(model)
        if not (np.isfinite(task.weight) and task.weight > 0):
            raise UnsupportedError(
                f"task {task.name!r}: weight {task.weight} (the Python path raises)"
            )
        d.update(type=_REGULARIZATION, m=nv, J=_flat(task._I), weight=float(task.weight))
        watch += [(task, "_I", task._I), (task, "weight", task.weight)]
    elif kind is ContactPatchTask:
        assert isinstance(task, ContactPatchTask)
        if task._rows is None:
            task.bind(model)
        rows = task._rows or []
        m = max(1, len(rows))
        J = np.zeros((m, nv))
        for r, (col, _, _) in enumerate(rows):
            J[r, col] = 1.0
        d.update(
            type=_PATCH,
            m=m,
            equality=False,
            J=_flat(J),
            gamma=float(task.gamma),
            cols=_ints([c for c, _, _ in rows]),
            lo=_flat([a for _, a, _ in rows]),
            hi=_flat([b for _, _, b in rows]),
        )
        watch += [(task, "_rows", task._rows), (task, "gamma", task.gamma)]
    elif kind in (JointLimitTask, PostureTask):
        assert isinstance(task, (JointLimitTask, PostureTask))
        if task._S is None:
            task.bind(model)
        S = task._S
        assert S is not None
        idx = task._index if isinstance(task, JointLimitTask) else task._idx
        d.update(type=_SELECT, m=S.shape[0], J=_flat(S), idx=_ints(idx))
        watch += [*_function(task, d, S.shape[0]), (task, "_S", S)]
    elif kind is ContactDistanceTask:
        assert isinstance(task, ContactDistanceTask)
        if task._J_pos is None:
            task.bind(model)
        d.update(
            type=_DISTANCE,
            m=1,
            J=_flat(task._J_pos),
            idx=_ints([task._i_a, task._i_b]),
            absolute=bool(task.absolute),
        )
        watch += [*_function(task, d, 1), (task, "_J_pos", task._J_pos)]
        watch.append((task, "absolute", task.absolute))
    elif kind is CenteringTask:
        assert isinstance(task, CenteringTask)
        if task._J is None:
            task.bind(model)
        Jc = task._J
        assert Jc is not None
        d.update(
            type=_CENTERING,
            m=Jc.shape[0],
            J=_flat(Jc),
            idx=_ints(task._idx),
            about=_ints(task._about_idx),
            about_const=float(task._about_const_sum),
            n_about=int(task._n_about),
        )
        watch += [*_function(task, d, Jc.shape[0]), (task, "_J", Jc)]
    else:
        raise UnsupportedError(f"task {task.name!r} ({kind.__name__}) is not a built-in task type")
    return d, watch


def _resolver_options(solver: object) -> tuple[dict[str, Any], str, str]:
    """The plan's options for ``solver``, its method and backend label; UnsupportedError if the
    fused step does not cover it."""
    from dexik.solvers.fallback import FallbackSolver
    from dexik.solvers.hqp import HqpSolver
    from dexik.solvers.nullspace import ClikSolver

    label: str | None = None
    if isinstance(solver, FallbackSolver):
        label, solver = solver.solvers[0]
    base = {"rank_tol": 1e-9, "band": 1e-11, "tolerance": 1e-8, "min_norm": True}
    base.update(unconstrained_first=True, rcond=1e-10, clik_tol=1e-9, continuous=False)
    if isinstance(solver, HqpSolver):
        preset = solver.preset
        if preset.name != "default" or preset.solver == "daqp-hierarchical":
            raise UnsupportedError(f"HQP backend {solver.backend!r} (the fused step: 'default')")
        if solver.damping != 0.0:
            raise UnsupportedError("HQP damping > 0")
        base.update(
            hqp=True,
            rank_tol=solver.rank_tol,
            band=preset.band,
            tolerance=preset.tolerance,
            min_norm=solver.regularization == "min-norm",
            unconstrained_first=solver.unconstrained_first,
        )
        return base, "hqp", solver.backend if label is None else label
    if type(solver).__name__ in ("ClikSolver", "CompiledClikSolver") and isinstance(
        solver, ClikSolver
    ):
        if solver.inverse != "pinv" or solver.priority != "augmented":
            raise UnsupportedError(
                f"CLIK {solver.inverse}/{solver.priority} (fused: pinv/augmented)"
            )
        if solver._metric is not None or solver.decentralized:
            raise UnsupportedError("CLIK with weights or decentralized")
        base.update(
            hqp=False,
            rcond=solver.rcond,
            clik_tol=solver.tol,
            continuous=solver.activation == "continuous",
        )
        return base, "clik", solver.name if label is None else label
    raise UnsupportedError(f"resolver {type(solver).__name__} is not covered")


class FusedStep:
    """A controller's stack compiled into one ``dexik._core.StepPlan`` (see the module
    docstring); built by :func:`compile_step`."""

    def __init__(
        self,
        model: GraspModel,
        levels: Sequence[Sequence[Task]],
        level_names: Sequence[str],
        solver: object,
        external: Mapping[int, TaskRows] | None = None,
    ) -> None:
        if _core is None:  # pragma: no cover - built by every install
            raise UnsupportedError("dexik._core is not built (`pip install -e .`)")
        ev = model._planar_evaluator
        if ev is None:
            raise UnsupportedError(
                f"grasp {model.name!r} is spatial (the fused step: planar grasps)"
            )
        compiled = ev if isinstance(ev, CompiledPlanarGraspEvaluator) else compile_evaluator(ev)
        if compiled is None:
            raise UnsupportedError(
                f"grasp {model.name!r}: a sliding contact on a chart the core lacks"
            )
        self.model = model
        self.level_names = list(level_names)
        self.tasks: list[Task] = [t for level in levels for t in level]
        options, self.method, self.backend = _resolver_options(solver)
        self.hqp = bool(options["hqp"])
        self.solver = solver
        descs: list[dict[str, Any]] = []
        self._watch: list[tuple[object, str, object]] = []
        self._level_of: list[int] = []
        #: tasks whose rows Python evaluates every step (a mixed stack): (index, task, m, kind)
        self._external: list[tuple[int, Task, int, str]] = []
        for k, level in enumerate(levels):
            for task in level:
                i = len(descs)
                try:
                    d, watch = _describe(task, k, model)
                except UnsupportedError:
                    rows = None if external is None else external.get(id(task))
                    if rows is None:
                        raise
                    m, n = rows.J.shape
                    if n != model.n_variables or m == 0:
                        raise
                    d = {"type": _EXTERNAL, "level": k, "m": m, "equality": rows.kind == "equality"}
                    watch = []
                    self._external.append((i, task, m, rows.kind))
                descs.append(d)
                self._watch += watch
                self._level_of.append(k)
        if not self.hqp and any(not d["equality"] for d in descs):
            raise UnsupportedError("an inequality task under CLIK (the Python path raises)")
        poses = [t for t in self.tasks if type(t) is ObjectPoseTask]
        self._pose_task: ObjectPoseTask | None = poses[0] if poses else None
        if len(poses) > 1:
            raise UnsupportedError("more than one object pose task")
        self._descs = descs
        self._plan = _core.StepPlan(compiled._core, descs, len(self.level_names), options)
        self._zeros3 = np.zeros(3)
        self._init_layout()

    def _init_layout(self) -> None:
        """The buffer's offsets (``self._plan.layout()``) and the per-step bookkeeping."""
        lay = self._plan.layout()
        self._nv = self.model.n_variables
        self._size = int(lay["size"])
        self._header = int(lay["header"])
        self._levels_at = int(lay["levels"])
        self._tasks_at = int(lay["tasks"])
        self._active_at = [int(v) for v in lay["level_active"]]
        self._relaxed_at = [int(v) for v in lay["level_relaxed"]]
        self._rows_at = [int(v) for v in lay["task_rows"]]
        self._states = np.zeros(len(self.tasks), dtype=np.int8)
        outside = {i for i, _, _, _ in self._external}  # their states: their own rows(ctx)
        self._thresholds = [
            (i, t)
            for i, t in enumerate(self.tasks)
            if isinstance(t, FunctionTask)
            and t._threshold_state is not None
            and t.mode == "track"
            and i not in outside
        ]
        self._columns_of_watch()
        self.reason = ""
        #: set when an external task's rows changed shape or kind: the plan is built again
        self.stale = False
        #: the rows and context of the external tasks at the last step (the Python path reuses
        #: them when the core declines, so that no task's rows are evaluated twice in a step)
        self.last_external: dict[int, TaskRows] = {}
        self.last_context: TaskContext | None = None
        layout = self._record_layout()
        self._record_columns: tuple[tuple[int, str], ...] | None = (
            None if self._external else layout[0]
        )
        self._record_slots = layout[1]
        # what the recorder reads of an advanced step, in one gather: build and solve seconds,
        # each level's count of relaxed rows, the recorded values (record_row)
        at = self._levels_at
        levels = [at + _PER_LEVEL * k + 5 for k in range(len(self.level_names))]
        self._row_slots = np.array(
            [self._header + 6, self._header + 7, *levels, *layout[1].tolist()], dtype=np.intp
        )
        #: the buffer of :meth:`advance` (the last advanced step's)
        self.last_out = np.empty(self._size)
        if hasattr(self._plan, "bind"):  # the planar plan (not a subclass's own plan)
            self._plan.bind(self._states, self.last_out)

    def _columns_of_watch(self) -> None:
        """The watched (object, attribute, value) triples as three columns for :meth:`changed`,
        and whether the task counters cover all of them."""
        self._watch_objs = [o for o, _, _ in self._watch]
        self._watch_names = [a for _, a, _ in self._watch]
        self._watch_vals = [v for _, _, v in self._watch]
        counted = BUILD_ATTRIBUTES | TARGET_ATTRIBUTES
        self._counted = all(isinstance(o, Task) and a in counted for o, a, _ in self._watch)
        self._generation = BUILD_GENERATION[0] + TARGET_GENERATION[0]

    # ---------------------------------------------------------------------------------------
    def changed(self) -> bool:
        """Whether a watched task attribute changed since the plan was built (rebuild it).

        While no attribute the task counters cover (:data:`~dexik.tasks.task.BUILD_ATTRIBUTES`,
        :data:`~dexik.tasks.task.TARGET_ATTRIBUTES`) was assigned on any task, one integer
        comparison; otherwise (or when a watched attribute is not covered) the watched
        attributes compared by identity."""
        if self.stale:
            return True
        generation = BUILD_GENERATION[0] + TARGET_GENERATION[0]
        if self._counted and generation == self._generation:
            return False
        # one pass in C: map(getattr) over the watched objects, compared by identity
        if all(map(is_, map(getattr, self._watch_objs, self._watch_names), self._watch_vals)):
            self._generation = generation
            return False
        return True

    def step(self, x: FloatArray, t: float, dt: float, commit: bool) -> FusedStepResult | None:
        """The step at state ``x``, time ``t``; None where the Python path must take it
        (``self.reason`` says why)."""
        x = self.model.check_x(x)
        if x.dtype != np.float64 or not x.flags.c_contiguous:
            x = np.ascontiguousarray(x, dtype=np.float64)
        pose_d, v_d = self._target(t)
        states = self._states
        for i, task in self._thresholds:
            states[i] = task._threshold_state.active  # type: ignore[union-attr]
        out = np.empty(self._size)
        if self._external and not self._external_rows(x, t, dt, commit, out):
            return None
        if not self._plan.step(x, pose_d, v_d, float(dt), bool(commit), states, out):
            self.reason = self._plan.reason
            return None
        if commit:
            for i, task in self._thresholds:
                task._threshold_state.active = bool(states[i])  # type: ignore[union-attr]
        h = self._header
        return self._result(out, out[h : h + 8].tolist())

    def advance(self, x: FloatArray, t: float, dt: float, commit: bool, x_next: FloatArray) -> int:
        """:meth:`step` without the result object, and the explicit Euler update: the step's
        buffer in :attr:`last_out` (one buffer, written again at every call), ``x_next = x + dt
        velocity`` (numpy's arithmetic, to the bit) written into ``x_next``. Returns 0 where the
        Python path must take the step (``self.reason`` says why; no state advanced), 1 when
        done, 2 when done and ``x_next`` has a non-finite entry. For :func:`dexik.simulate`'s
        per-run loop: ``x`` a C-contiguous float64 state of the model's size, a stack without
        Python tasks (:attr:`record_columns` not None)."""
        states = self._states
        for i, task in self._thresholds:
            states[i] = task._threshold_state.active  # type: ignore[union-attr]
        code = self._plan_advance(x, t, dt, commit, x_next)
        if code == 0:
            self.reason = self._plan.reason
        elif commit:
            for i, task in self._thresholds:
                task._threshold_state.active = bool(states[i])  # type: ignore[union-attr]
        return code

    def _plan_advance(
        self, x: FloatArray, t: float, dt: float, commit: bool, x_next: FloatArray
    ) -> int:
        """The core's ``advance`` with the trajectory sample at ``t`` (planar: six numbers)."""
        code: int = self._plan.advance(x, *self._target_values(t), dt, commit, x_next)
        return code

    @property
    def record_columns(self) -> tuple[tuple[int, str], ...] | None:
        """``(dictionary, key)`` of every recorded value (RESIDUALS, GAINS or TASKS); None for
        a mixed stack (its Python tasks' columns follow their rows: the recorder's usual path)."""
        return self._record_columns

    def record_values(self, out: FloatArray) -> list[float]:
        """The recorded values of the step in buffer ``out``, in :attr:`record_columns`' order."""
        return out[self._record_slots].tolist()

    def record_row(self, out: FloatArray) -> list[float]:
        """What the recorder reads of the step in buffer ``out``, in one list: build and solve
        seconds, then each level's count of relaxed rows, then :meth:`record_values`."""
        return out[self._row_slots].tolist()

    def unmet_levels(self, out: FloatArray, status: str) -> list[str]:
        """Names of the levels with relaxed rows in the step of buffer ``out`` (what the
        recorder counts), ``status`` that step's."""
        if status == "ok":
            return []  # no level has relaxed rows
        at = self._levels_at
        counts = out[at + 5 : at + _PER_LEVEL * len(self.level_names) : _PER_LEVEL].tolist()
        return [name for name, count in zip(self.level_names, counts, strict=True) if count]

    def status(self, out: FloatArray) -> str:
        """The status of the step in buffer ``out`` (:data:`STATUS_NAMES`)."""
        return _STATUS[int(out[self._header + 1])]

    def header(self, out: FloatArray) -> list[float]:
        """The header of the step in buffer ``out`` (ok, status code, QP count, shortcuts, QP
        iterations, levels solved, build and solve seconds)."""
        h = self._header
        return out[h : h + 8].tolist()

    def _result(self, out: FloatArray, head: list[float]) -> FusedStepResult:
        """The result object of a step (its buffer ``out``, the header values ``head``)."""
        return FusedStepResult(self, out, head)

    def _target_values(self, t: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`_target` as six numbers (pose, then twist), the same to the bit: for a
        :class:`~dexik.trajectory.Trajectory` (not a subclass) its planar sample without the
        arrays (:func:`planar_sample`)."""
        pose = self._pose_task
        if pose is None:
            return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        traj = pose.trajectory
        if type(traj) is Trajectory and traj.planar:
            return planar_sample(traj, t)
        p, v = traj.sample(t)
        a, b, c = np.asarray(p, dtype=float).tolist()
        d, e, f = np.asarray(v, dtype=float).tolist()
        return (a, b, c, d, e, f)

    def _target(self, t: float) -> tuple[FloatArray, FloatArray]:
        """The object's desired pose and twist at ``t`` as the plan takes them (zeros without
        an object pose task)."""
        pose = self._pose_task
        if pose is None:
            return self._zeros3, self._zeros3
        return pose.trajectory.sample(t)  # type: ignore[return-value]

    def _external_rows(
        self, x: FloatArray, t: float, dt: float, commit: bool, out: FloatArray
    ) -> bool:
        """Evaluate the Python tasks of a mixed stack (once per step) and write their rows into
        ``out``; False when one changed shape or kind (the plan is then built again)."""
        ctx = TaskContext(self.model, self.model.evaluate(x), t, dt, commit=commit)
        rows_of: dict[int, TaskRows] = {}
        self.last_external, self.last_context = rows_of, ctx
        nv = self._nv
        for i, task, m, kind in self._external:
            rows = task.rows(ctx)
            rows_of[id(task)] = rows
            if rows.J.shape != (m, nv) or rows.kind != kind:
                self.reason = f"task {task.name!r} changed its rows' shape or kind"
                self.stale = True
                return False
            base = self._rows_at[i]
            out[base : base + m * nv] = rows.J.reshape(-1)
            if kind == "equality":
                out[base + m * nv : base + m * nv + m] = rows.target
            else:
                out[base + m * nv : base + m * nv + m] = rows.lower_or_inf()
                out[base + m * nv + m : base + m * nv + 2 * m] = rows.upper_or_inf()
            slot = self._tasks_at + _PER_TASK * i
            out[slot : slot + 4] = (
                float(rows.gain),
                1.0 if rows.active else 0.0,
                float(rows.activation),
                float(rows.weight),
            )
        return True

    # ---------------------------------------------------------------------------------------
    def _record_layout(self) -> tuple[tuple[tuple[int, str], ...], Any]:
        """The recorded columns in the order :func:`dexik.simulate._record_step` creates them
        (``(dictionary, key)``) and where each value sits in the buffer."""
        cols: list[tuple[int, str]] = []
        slots: list[int] = []
        for k, name in enumerate(self.level_names):
            cols.append((RESIDUALS, f"residual.{name}"))
            slots.append(self._levels_at + _PER_LEVEL * k)
        if self._pose_task is not None:
            i = self.tasks.index(self._pose_task)
            cols.append((RESIDUALS, "pose_error"))
            slots.append(self._tasks_at + _PER_TASK * i + 5)
        for i, task in enumerate(self.tasks):
            cols.append((GAINS, f"gain.{task.name}"))
            slots.append(self._tasks_at + _PER_TASK * i)
        for i, (task, d) in enumerate(zip(self.tasks, self._descs, strict=True)):
            base = self._tasks_at + _PER_TASK * i
            if d["type"] in (_SELECT, _DISTANCE, _CENTERING):
                cols.append((TASKS, f"value.{task.name}"))
                slots.append(base + 3)
            if d["equality"] and d["type"] not in (_REGULARIZATION,):
                cols.append((TASKS, f"error.{task.name}"))
                slots.append(base + 4)
        return tuple(cols), np.array(slots, dtype=np.intp)


class FusedStepResult(LazyStepResult):
    """A :class:`StepResult` of the fused step: ``levels`` and ``info`` are built from the
    step's buffer on first access (both may be assigned, as on a plain result)."""

    def __init__(self, plan: FusedStep, out: FloatArray, head: list[float]) -> None:
        nv = plan._nv
        d = self.__dict__
        d["velocity"] = out[:nv]
        d["status"] = _STATUS[int(head[1])]
        d["method"] = plan.method
        d["backend"] = plan.backend
        d["build_time"] = head[6]
        d["solve_time"] = head[7]
        d["fallbacks"] = []
        self._plan = plan
        self._out = out
        self._head = head
        if plan._external:  # the Python tasks' rows of this step (the plan keeps the last)
            d["_external_rows"] = plan.last_external

    @property
    def record_columns(self) -> tuple[tuple[int, str], ...] | None:
        """``(dictionary, key)`` of every recorded value (RESIDUALS, GAINS or TASKS); None for
        a mixed stack (its Python tasks' columns follow their rows: the recorder's usual path)."""
        return self._plan._record_columns

    def record_values(self) -> list[float]:
        """The recorded values, in the order of :attr:`FusedStep._record_columns`."""
        return self._plan.record_values(self._out)

    def unmet_levels(self) -> list[str]:
        """Names of the levels with relaxed rows (what the recorder counts)."""
        return self._plan.unmet_levels(self._out, self.__dict__["status"])

    def _task_slots(self) -> list[list[float]]:
        p = self._plan
        at = p._tasks_at
        flat = self._out[at : at + _PER_TASK * len(p.tasks)].reshape(-1, _PER_TASK)
        return flat.tolist()

    def _level_reports(self) -> list[LevelReport]:
        p = self._plan
        out = self._out
        slots = self._task_slots()
        reports = []
        for k, name in enumerate(p.level_names):
            lv = out[p._levels_at + _PER_LEVEL * k : p._levels_at + _PER_LEVEL * (k + 1)].tolist()
            names = tuple(
                t.name for i, t in enumerate(p.tasks) if p._level_of[i] == k and slots[i][1] != 0.0
            )
            n_act, n_rel = int(lv[4]), int(lv[5])
            active = tuple(int(v) for v in out[p._active_at[k] : p._active_at[k] + n_act].tolist())
            relaxed = tuple(
                int(v) for v in out[p._relaxed_at[k] : p._relaxed_at[k] + n_rel].tolist()
            )
            if not p.hqp and lv[6] == 0.0:
                reports.append(LevelReport(name=name, residual=0.0, tasks=()))
                continue
            reports.append(LevelReport(name, lv[0], lv[1], lv[2], active, relaxed, names))
        return reports

    def _info(self) -> dict[str, object]:
        p = self._plan
        out = self._out
        head = self._head
        at = p._levels_at
        lv = out[at : at + _PER_LEVEL * len(p.level_names)].reshape(-1, _PER_LEVEL)
        if p.hqp:
            solver = getattr(p.solver, "preset", None)
            return {
                "solver": getattr(solver, "solver", "daqp-native"),
                "ranks": [int(r) for r in lv[:, 3].tolist()],
                "qp_count": int(head[2]),
                "polished": 0,
                "unconstrained_steps": int(head[3]),
                "backend_time": head[7],
                "engine": "fused",
            }
        solved = [k for k in range(lv.shape[0]) if lv[k, 6] != 0.0]
        slots = self._task_slots()
        return {
            "inverse": "pinv",
            "priority": "augmented",
            "decentralized": False,
            "ranks": [int(lv[k, 3]) for k in solved],
            "damping": [0.0] * len(solved),
            "solved_levels": solved,
            "inactive_tasks": [t.name for i, t in enumerate(p.tasks) if slots[i][1] == 0.0],
            "engine": "fused",
        }

    def level_rows(self) -> list[LevelRows]:
        """The step's rows, rebuilt from the buffer as the tasks' ``rows(ctx)`` gave them."""
        p = self._plan
        out = self._out
        nv = p._nv
        slots = self._task_slots()
        per_level: list[list[TaskRows]] = [[] for _ in p.level_names]
        external: dict[int, TaskRows] = self.__dict__.get("_external_rows", {})
        for i, (task, d) in enumerate(zip(p.tasks, p._descs, strict=True)):
            if d["type"] == _EXTERNAL:
                per_level[p._level_of[i]].append(external[id(task)])
                continue
            m = int(d["m"])
            base = p._rows_at[i]
            J = out[base : base + m * nv].reshape(m, nv)
            v1 = out[base + m * nv : base + m * nv + m]
            v2 = out[base + m * nv + m : base + m * nv + 2 * m]
            err = out[base + m * nv + 2 * m : base + m * nv + 3 * m]
            gain, active, activation, value, _, mean_e, max_e, gvar = slots[i]
            weight = float(d.get("weight", 1.0))
            if not d["equality"]:
                info = {"value": value} if d["type"] in (_SELECT, _DISTANCE, _CENTERING) else {}
                rows = TaskRows.trusted(
                    task.name,
                    J,
                    "inequality",
                    lower=v1,
                    upper=v2,
                    weight=weight,
                    active=bool(active),
                    error=err if info else None,
                    info=info,
                )
            elif d["type"] == _OBJECT_POSE:
                rows = TaskRows.trusted(
                    task.name,
                    J,
                    "equality",
                    feedforward=v1 - v2,
                    feedback=v2,
                    error=err,
                    info={"mean_error_norm": mean_e, "max_error_norm": max_e},
                    blocks=task._blocks,  # type: ignore[attr-defined]
                    target=v1,
                )
            elif d["type"] == _REGULARIZATION:
                rows = TaskRows.trusted(
                    task.name, J, "equality", feedforward=np.zeros(m), weight=weight, target=v1
                )
            else:
                rows = TaskRows.trusted(
                    task.name,
                    J,
                    "equality",
                    feedforward=np.zeros(m),
                    feedback=v1,
                    weight=weight,
                    gain=gain if active else float(gain),
                    active=bool(active),
                    error=err,
                    info={"value": value, "gain_variable": gvar},
                    target=v1,
                    activation=activation,
                )
            per_level[p._level_of[i]].append(rows)
        return [
            LevelRows(tuple(rows), name)
            for rows, name in zip(per_level, p.level_names, strict=True)
        ]


def planar_sample(traj: Trajectory, t: float) -> tuple[float, float, float, float, float, float]:
    """``traj.sample_planar(t)`` as six floats ``(x, y, phi, xdot, ydot, omega)``: the same
    segment evaluation, without the two arrays (per control step of :meth:`FusedStep.advance`;
    ``tests/solvers/test_fused_advance.py`` holds it equal to ``sample_planar``)."""
    if not t == t:  # NaN
        raise NumericalError("Trajectory.sample: t is NaN")
    if t < 0.0:
        a, b, c = traj._p_first
        return (a, b, c, 0.0, 0.0, 0.0)
    if t >= traj.duration:
        a, b, c = traj._p_last
        return (a, b, c, 0.0, 0.0, 0.0)
    starts = traj._starts
    i = bisect_right(starts, t) - 1
    return traj._planar[i].evaluate(t - starts[i])


def is_built_in(task: Task, model: GraspModel) -> bool:
    """Whether the core evaluates ``task``'s rows (else a mixed stack takes them from Python)."""
    try:
        _describe(task, 0, model)
    except UnsupportedError:
        return False
    return True


def compile_step(
    model: GraspModel,
    levels: Sequence[Sequence[Task]],
    level_names: Sequence[str],
    solver: object,
    external: Mapping[int, TaskRows] | None = None,
) -> FusedStep | str:
    """The fused step of a stack, or the reason it cannot have one. ``external``: the rows
    (by ``id`` of the task) of the tasks that are not built in, at some state: with them the
    stack is *mixed* (those tasks' rows come from Python every step, the rest from the core)."""
    try:
        return FusedStep(model, levels, level_names, solver, external)
    except UnsupportedError as exc:
        logger.debug("fused step unavailable: %s", exc)
        return str(exc)
