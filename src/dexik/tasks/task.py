"""The task protocol shared by every resolution method, and the evaluation context.

A task evaluated in a :class:`TaskContext` yields :class:`~dexik.tasks.rows.TaskRows`: its Jacobian
over all variables ``x = [q; eta]`` and either a target velocity (equality) or bounds
(inequality). Sign convention: ``e = x_d - x`` and an equality asks ``J xdot = xdot_d + K e``.

Most tasks of the case study are functions ``g(x)`` of the variables with a Jacobian ``J_g``
(:class:`FunctionTask`). Such a task is used in one of two modes:

- ``track`` (CLIK secondary tasks, HQP equalities): ``J_g xdot = k(v) (g_ref - g)``, the gain ``k``
  a law of a task variable ``v`` (the value ``g``, ``|g|`` or the error norm ``||g_ref - g||``),
  optionally gated by a threshold with hysteresis; without a threshold the task is *active* when
  its gain is > 0, with one while the threshold is on (then possibly at zero gain: the task holds
  its variable against the lower tasks); an inactive task takes no part in the projectors (eq. 13);
- ``bound`` (HQP hard inequalities): ``g_min <= g <= g_max`` written at velocity level as a
  damper, ``gamma (g_min - g)/dt <= J_g xdot <= gamma (g_max - g)/dt`` with ``0 < gamma <= 1``, so
  that an explicit Euler step of ``dt`` cannot cross the bound (``docs/case_study.md``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from dexik._types import FloatArray
from dexik.exceptions import TaskError
from dexik.kinematics.grasp import GraspModel, GraspState
from dexik.tasks.activation import Constant, GainLaw, Threshold, ThresholdState
from dexik.tasks.rows import TaskRows

Mode = Literal["track", "bound"]
GainInput = Literal["value", "abs", "error_norm"]


@dataclass
class TaskContext:
    """What a task may read at one step: the model, its evaluation at ``x``, time and step."""

    model: GraspModel
    state: GraspState
    t: float
    dt: float
    #: False for intermediate evaluations (RK4 stages): per-run state (hysteresis) is not advanced
    commit: bool = True

    @property
    def x(self) -> FloatArray:
        return self.state.x


#: Attributes a compiled step reads once, when it is built (gain, weight, mode, bounds, frame,
#: the variables bound, the rows a task fixed when it was bound): assigning (or deleting) one on
#: any task bumps ``BUILD_GENERATION[0]``, and a compiled step that sees another generation
#: compares its watched attributes again
#: (:meth:`dexik.solvers.freehand_compiled.CompiledFreeHandStep.changed`,
#: :meth:`dexik.solvers.fused.FusedStep.changed`). One counter for all tasks: a compiled step
#: checks one integer per step instead of every watched attribute.
BUILD_ATTRIBUTES = frozenset(
    {
        "mode",
        "gain",
        "gain_input",
        "threshold",
        "weight",
        "lower",
        "upper",
        "gamma",
        "frame",
        "absolute",
        "K",
        "_idx",
        "_index",
        "_bounds",
        "_lower",
        "_S",
        "_J",
        "_J_pos",
        "_blocks",
        "_rows",
    }
)
#: The targets a compiled step reads at every step (``set_target``): assigning one bumps
#: ``TARGET_GENERATION[0]``.
TARGET_ATTRIBUTES = frozenset({"reference", "target"})
BUILD_GENERATION = [0]
TARGET_GENERATION = [0]
_COUNTERS = {
    **{name: BUILD_GENERATION for name in BUILD_ATTRIBUTES},
    **{name: TARGET_GENERATION for name in TARGET_ATTRIBUTES},
}


class Task(ABC):
    """Base of every task: a name and ``rows(ctx)``; ``reset()`` clears per-run state.

    Assigning an attribute of :data:`BUILD_ATTRIBUTES` or :data:`TARGET_ATTRIBUTES` bumps its
    generation counter (the compiled steps' change detection; an in-place change of an array
    attribute is not an assignment and is not seen, as with the identity checks before).
    """

    name: str

    def __setattr__(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)
        counter = _COUNTERS.get(name)
        if counter is not None:
            counter[0] += 1

    def __delattr__(self, name: str) -> None:
        object.__delattr__(self, name)
        counter = _COUNTERS.get(name)
        if counter is not None:
            counter[0] += 1

    @abstractmethod
    def rows(self, ctx: TaskContext) -> TaskRows:
        """The task's rows at this context."""

    def reset(self) -> None:  # noqa: B027 - optional hook
        """Forget per-run state (threshold hysteresis)."""

    def bind(self, model: GraspModel) -> None:  # noqa: B027 - optional hook
        """Resolve names (variables, contacts) against the model; raise TaskError if unknown."""

    def signals(self, ctx: TaskContext) -> dict[str, float]:
        """Named scalar values for the time-history log."""
        return {}


class FunctionTask(Task):
    """A task on a function ``g(x)`` (dimension ``dim``), in ``track`` or ``bound`` mode."""

    def __init__(
        self,
        name: str,
        *,
        mode: Mode = "track",
        reference: float | FloatArray = 0.0,
        gain: GainLaw | float | None = None,
        gain_input: GainInput = "value",
        threshold: Threshold | None = None,
        lower: float | None = None,
        upper: float | None = None,
        gamma: float = 0.5,
        weight: float = 1.0,
    ) -> None:
        self.name = name
        if mode not in ("track", "bound"):
            raise TaskError(f"task {name!r}: mode {mode!r} is not one of ['track', 'bound']")
        if gain_input not in ("value", "abs", "error_norm"):
            raise TaskError(
                f"task {name!r}: gain_input {gain_input!r} is not one of ['value', 'abs', 'error_norm']"
            )
        self.mode: Mode = mode
        self.reference = np.atleast_1d(np.asarray(reference, dtype=float))
        if gain is None or isinstance(gain, (int, float)):
            gain = Constant(1.0 if gain is None else float(gain))
        self.gain: GainLaw = gain
        self.gain_input: GainInput = gain_input
        self.threshold = threshold
        self._threshold_state: ThresholdState | None = (
            None if threshold is None else threshold.new_state()
        )
        if mode == "bound":
            if lower is None and upper is None:
                raise TaskError(f"task {name!r}: a bound needs 'lower' or 'upper' (or both)")
            if lower is not None and upper is not None and lower > upper:
                raise TaskError(f"task {name!r}: lower {lower} is above upper {upper}")
            if not 0.0 < gamma <= 1.0 or not math.isfinite(gamma):
                raise TaskError(f"task {name!r}: gamma {gamma} must be in (0, 1]")
        self.lower = -math.inf if lower is None else float(lower)
        self.upper = math.inf if upper is None else float(upper)
        self.gamma = float(gamma)
        self.weight = float(weight)
        self._last_value: FloatArray | None = None
        self._zeros: FloatArray | None = None  # the constant feed-forward of track mode

    @abstractmethod
    def function(self, ctx: TaskContext) -> tuple[FloatArray, FloatArray]:
        """``(g, J_g)``: the value (dim,) and its Jacobian (dim x n) over all variables."""

    def set_target(self, reference: float | FloatArray) -> None:
        """Track ``reference`` from the next step on (``g_ref``: one number or one per row)."""
        ref = np.atleast_1d(np.asarray(reference, dtype=float))
        if ref.ndim != 1 or not np.all(np.isfinite(ref)):
            raise TaskError(
                f"task {self.name!r}: target {reference!r} must be a finite number or vector"
            )
        self.reference = ref

    def reset(self) -> None:
        if self.threshold is not None:
            self._threshold_state = self.threshold.new_state()

    def gain_variable_label(self) -> str:
        """What the gain law's input is, for a figure's axis: ``‖e‖`` for ``gain_input:
        error_norm``, else the task's variable (subclasses that know its name say it)."""
        if self.gain_input == "error_norm":
            return "task error norm ‖e‖"
        return "task variable v"

    def _gain_variable(self, g: FloatArray, e: FloatArray) -> float:
        if self.gain_input == "error_norm":
            return _norm(e)
        if self.gain_input == "abs":
            return _norm(g)
        return float(g[0]) if g.size == 1 else _norm(g)

    def rows(self, ctx: TaskContext) -> TaskRows:
        g, J = self.function(ctx)
        if self.mode == "bound":
            dt = ctx.dt
            lo = (
                np.full(g.shape, -np.inf)
                if math.isinf(self.lower)
                else self.gamma * (self.lower - g) / dt
            )
            hi = (
                np.full(g.shape, np.inf)
                if math.isinf(self.upper)
                else self.gamma * (self.upper - g) / dt
            )
            return TaskRows(
                self.name,
                J,
                "inequality",
                lower=lo,
                upper=hi,
                weight=self.weight,
                error=g.copy(),
                info={"value": _scalar(g)},
            )
        ref = self.reference
        if ref.shape != g.shape and ref.size != 1:
            raise TaskError(
                f"task {self.name!r}: reference has {ref.size} values but the task has "
                f"{g.size} rows; give one number or {g.size}"
            )
        e = ref - g
        v = self._gain_variable(g, e)
        k = float(self.gain(v))
        if self.threshold is not None and self._threshold_state is not None:
            if ctx.commit:
                on = self.threshold.update(self._threshold_state, v)
            else:
                on = self.threshold.next_active(self._threshold_state.active, v)
            k = k if on else 0.0
            active = on
            activation = 1.0 if on else 0.0
        else:
            active = k > 0.0
            activation = self.gain.activation(v) if active else 0.0
        feedback = k * e
        weight = self.weight
        if not 0.0 < weight < math.inf:  # what TaskRows(...) would check
            raise TaskError(f"task {self.name!r}: weight {weight} must be finite and > 0")
        zeros = self._zeros
        if zeros is None or zeros.shape != g.shape:
            zeros = self._zeros = read_only(np.zeros(g.shape))
        # library rows: the shapes hold by construction (no __post_init__ validation); the
        # feed-forward is a constant zero vector and the target 0 + k e is the feedback itself
        # (both read-only)
        return TaskRows.trusted(
            self.name,
            J,
            "equality",
            feedforward=zeros,
            feedback=feedback,
            weight=weight,
            gain=k,
            active=active,
            error=e,
            info={"value": _scalar(g), "gain_variable": v},
            target=feedback,
            activation=activation,
        )

    def signals(self, ctx: TaskContext) -> dict[str, float]:
        g, _ = self.function(ctx)
        return {f"{self.name}.value": float(g[0]) if g.size == 1 else float(np.linalg.norm(g))}


def _scalar(g: FloatArray) -> float:
    return float(g[0]) if g.size == 1 else _norm(g)


def _norm(v: FloatArray) -> float:
    """Euclidean norm of a vector (``np.linalg.norm`` without its dispatch overhead)."""
    if v.size == 1:
        return abs(float(v[0]))
    return math.sqrt(float(np.dot(v, v)))


ArrayT = TypeVar("ArrayT", bound=np.ndarray)


def read_only(a: ArrayT) -> ArrayT:
    """``a`` marked read-only: a task's constant array, built once and returned every step."""
    a.flags.writeable = False
    return a


def selection_rows(
    model: GraspModel, names: list[str], owner: str
) -> tuple[NDArray[np.intp], FloatArray]:
    """Indices of named variables and the matrix selecting them (len(names) x n), both read-only
    (tasks return the matrix as their constant Jacobian at every step)."""
    idx = []
    for name in names:
        if name not in model.variable_names:
            raise TaskError(
                f"task {owner!r}: unknown variable {name!r}; variables of {model.name!r}: "
                f"{model.variable_names}"
            )
        idx.append(model.variable_names.index(name))
    S = np.zeros((len(idx), model.n_variables))
    S[np.arange(len(idx)), idx] = 1.0
    return read_only(np.array(idx, dtype=np.intp)), read_only(S)
