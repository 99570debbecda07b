# mypy: disable-error-code="valid-type"
"""The shape of a dexik configuration file as pydantic v2 models: ``dexik schema`` prints their
JSON Schema, ``docs/yaml_reference.md`` lists their keys, ``docs/configuration.md`` explains them.

A field is annotated with a value of :mod:`dexik.config.schema` or a model; ``type``, ``method``
and ``law`` choose the variant of a :class:`Tagged` union. Adding a key is one line in its model::

    engine: choice("auto", "python", "compiled") = F("auto", "the compiled core or Python")

Task types come from :mod:`dexik.tasks.registry` (each task file declares its own fields as plain
data); :data:`TASK` and :data:`CONFIG` follow the registry.
"""

import math
import types
from collections.abc import Iterator
from typing import Any, ClassVar, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator
from pydantic.fields import FieldInfo

from dexik.config.schema import AnyOf, Flag, Invalid, Leaf, NameMap, Number, Raw, Seq, Tagged, Text
from dexik.config.yamlio import describe_raw, did_you_mean
from dexik.kinematics.contact import CONTACT_TYPES
from dexik.solvers.nullspace import ACTIVATIONS, DAMPING_MODES, INVERSES, PRIORITIES
from dexik.tasks.registry import Field as TaskField
from dexik.tasks.registry import TaskType, task_types, watch
from dexik.trajectory import TIME_LAWS

INF = math.inf


def F(default: Any = ..., description: str | None = None, alias: str | None = None) -> Any:
    """A field: its default (a model class: that model with its own defaults) and description."""
    if isinstance(default, type) and issubclass(default, BaseModel):
        return Field(default_factory=default, description=description, alias=alias)
    return Field(default, description=description, alias=alias)


# -- Building blocks -------------------------------------------------------------------------------


class Section(BaseModel):
    """A mapping with known keys: unknown keys are refused with a did-you-mean (or the place
    where the key belongs), missing ones name the required keys."""

    model_config = ConfigDict(extra="forbid", strict=True, defer_build=True)
    kinds: ClassVar[frozenset[str]] = frozenset({"mapping"})  # as a Leaf says it
    noun: ClassVar[str] = "mappings"
    #: (key, tag, variants) when this model is a variant of a tagged union
    union: ClassVar[tuple[str, str, dict[str, Any]] | None] = None

    @classmethod
    def yaml_keys(cls) -> dict[str, FieldInfo]:
        """The YAML keys (aliases) and their fields."""
        return {f.alias or n: f for n, f in cls.model_fields.items()}

    @classmethod
    def expected(cls) -> str:  # a variant's: never asked (Tagged says it)
        return "a mapping with keys " + ", ".join(cls.yaml_keys())

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise Invalid(f"expected {cls.expected()}, got {describe_raw(data)}")
        keys = cls.yaml_keys()
        for key in data:
            if not isinstance(key, str):
                raise Invalid(f"keys must be strings, got the key {describe_raw(key)}", at=key)
            if key not in keys:
                hint = cls._misplaced(key) or did_you_mean(key, sorted(keys))
                hint = (f"; {hint}" if hint else "") + f" (allowed keys: {', '.join(sorted(keys))})"
                raise Invalid(f"unknown key {key!r}{hint}", at=key)
        required = [k for k, f in keys.items() if f.is_required()]
        if missing := [k for k in required if k not in data]:
            raise Invalid(
                f"missing required key {missing[0]!r} (required keys: {', '.join(required)})"
            )
        return data

    @classmethod
    def _misplaced(cls, key: str) -> str | None:
        """A key of another variant (``backend`` under ``method: clik``), or of a mapping one or
        two levels below (``integrator`` at the top level: an indentation slip)."""
        if cls.union is not None:
            name, tag, variants = cls.union
            if owners := [t for t, v in variants.items() if key in v.yaml_keys()]:
                tags = " or ".join(f"{name}: {t}" for t in owners)
                return f"{key!r} belongs to {tags}, not to {name}: {tag}"
        below = [path.rpartition(".") for path, *_ in walk("", cls, depth=3)]
        if paths := list(dict.fromkeys(parent for parent, _, k in below if parent and k == key)):
            where = " or ".join(map(repr, paths[:3]))
            return f"{key!r} is a key of {where}: is it indented wrongly?"
        return None


def _markers(ann: Any) -> list[Any]:
    """What an annotation names: a leaf, a model class, or each of ``Model | None``."""
    args = get_args(ann) if get_origin(ann) in (Union, types.UnionType) else (ann,)
    return [a for a in args if a is not type(None)]


def expected(ann: Any) -> str:
    """What an annotation accepts, in words (messages and the YAML reference)."""
    (m, *_) = _markers(ann)
    return str(m.expected()) if hasattr(m, "expected") else "a value"


def walk(
    path: str, ann: Any, depth: float = math.inf
) -> Iterator[tuple[str, Any, FieldInfo, type[Section]]]:
    """``(key path, annotation, field, model)`` of every field below ``ann`` (at ``path``), at
    most ``depth`` mappings down: ``a[type=x].b`` is the key ``b`` of the variant ``x``, ``[]``
    any item, ``<name>`` any key."""
    for m in _markers(ann):
        if isinstance(m, Leaf):
            for sub, of in m.parts(path):
                yield from walk(sub, of, depth)
        elif isinstance(m, type) and issubclass(m, Section) and depth > 0:
            for key, f in m.yaml_keys().items():
                if not (m.union and key == m.union[0]):
                    sub = f"{path}.{key}" if path else key
                    yield sub, f.annotation, f, m
                    yield from walk(sub, f.annotation, depth - 1)


def _limits_in_order(v: list[float]) -> list[float]:
    if v[0] > v[1]:
        raise Invalid(f"lower bound {v[0]:g} is above upper bound {v[1]:g}")
    return v


def choice(*names: str, nullable: bool = False) -> Text:
    return Text(choices=names, nullable=nullable)


NAME, NUM, SCALE, POSITIVE = Text(min_len=1), Number(), Number(min=0.0), Number(exclusive_min=0.0)
FRACTION = Number(exclusive_min=0.0, max=1.0)
VEC2, VEC3, POINT = Seq(NUM, 2), Seq(NUM, 3), Seq(NUM, min_len=2, max_len=3)
OPEN, OPT_NAME = Number(finite=False), Text(min_len=1, nullable=True)
PAIR = Seq(OPEN, 2)  # a corner (u, v) of a patch, infinities allowed
BOUNDS, JOINT_TYPE = Seq(OPEN, 2, check=_limits_in_order), choice("revolute", "prismatic")
NAMES, DIRECTION = Seq(NAME), choice("above", "below")

# -- The hand --------------------------------------------------------------------------------------


class Origin(Section):
    xyz: VEC3 = F([0.0, 0.0, 0.0], "translation (m)")
    rpy: VEC3 = F([0.0, 0.0, 0.0], "roll, pitch, yaw (rad), URDF order")


class Joint(Section):
    name: NAME = F(..., "the joint's name (a state variable)")
    type: choice("revolute", "prismatic") = F("revolute", "rotation about 'axis' or slide along it")
    axis: VEC3 = F([0.0, 0.0, 1.0], "the joint axis in its own frame")
    origin: Origin = F(Origin, "a fixed transform")
    limits: Seq(OPEN, 2, check=_limits_in_order, nullable=True) = F(None, "[lower, upper]")


class PlanarChain(Section):
    type: Literal["planar"] = "planar"
    name: NAME = F(..., "the chain's name (a finger or one branch of a gripper)")
    parent: Text(nullable=True) = F(None, "joint this chain hangs from (shared joints)")
    base: VEC2 = F([0.0, 0.0], "first joint position (m)")
    base_angle: NUM = F(0.0, "orientation of the first joint's frame (rad)")
    joints: Seq(NAME, min_len=1) = F(..., "joint names, from the base to the tip")
    lengths: Seq(POSITIVE, min_len=1) = F(..., "link lengths (m)")
    types: Seq(JOINT_TYPE, nullable=True) = F(None, "revolute/prismatic per joint (null: revolute)")
    limits: NameMap(BOUNDS) = F({}, "{joint: [lower, upper]} joint limits (rad or m)")
    tip: NAME = F(..., "name of the fingertip frame at the chain's end")

    @model_validator(mode="after")
    def _lengths_match(self) -> "PlanarChain":
        if len(self.joints) != len(self.lengths):
            message = f"{len(self.joints)} joints but {len(self.lengths)} lengths; they must match"
            raise Invalid(message, at="lengths")
        for name in (n for n in self.limits if n not in self.joints):
            joints = ", ".join(map(repr, self.joints))
            message = f"limits name {name!r}, not a joint of this chain ({joints})"
            raise Invalid(message, at=("limits", name))
        return self


class Tip(Section):
    name: NAME = F(..., "the fingertip frame's name (contacts name it as 'finger')")
    offset: Origin = F(Origin, "the fingertip frame relative to the last joint")


class SerialChain(Section):
    type: Literal["serial"] = "serial"
    name: NAME = F(..., "the chain's name (one finger)")
    parent: Text(nullable=True) = F(None, "joint this chain hangs from (null: the base)")
    joints: Seq(Joint, min_len=1) = F(..., "the chain's joints, from the base to the tip")
    tip: Tip = F(..., "the fingertip frame at the chain's end")


CHAIN = Tagged("type", PlanarChain, SerialChain)


class UrdfFingertip(Section):
    name: OPT_NAME = F(None, "defaults to link")
    link: NAME = F(..., "the URDF link the frame is attached to")
    offset: Origin = F(Origin, "the frame relative to the link's origin")


class Hand(Section):
    name: Text() = F("hand", "the hand's name in reports")
    chains: Seq(CHAIN, min_len=1, nullable=True) = F(None, "the fingers as kinematic chains")
    urdf: OPT_NAME = F(None, "URDF file (relative to this file) or package://PKG/PATH")
    fingertips: Seq(AnyOf(NAME, UrdfFingertip), min_len=1, nullable=True) = F(
        None, "the fingertip (contact) frames of a URDF hand: links or {link, offset}"
    )
    root: OPT_NAME = F(None, "URDF link of the hand base")
    mimic: choice("error", "independent", "linear") = F("linear", "URDF mimic joint handling")
    mimic_pinned: choice("refuse", "allow") = F("refuse", "refuse or freeze mimic-pinned joints")
    package_path: Seq(NAME, nullable=True) = F(None, "directories searched first for package://PKG")

    @model_validator(mode="after")
    def _one_source(self) -> "Hand":
        if self.chains is None and self.urdf is None:
            raise Invalid("give the hand's 'chains' or a 'urdf' file")
        if self.chains is not None and self.urdf is not None:
            raise Invalid("give either 'chains' or 'urdf', not both", at="urdf")
        if self.urdf is not None and self.fingertips is None:
            raise Invalid("a 'urdf' hand needs 'fingertips' (link names or {link, offset})")
        for key in ("fingertips", "root", "package_path") if self.urdf is None else ():
            if getattr(self, key) is not None:
                raise Invalid(f"'{key}' belongs to a 'urdf' hand", at=key)
        return self


# -- The object, the contacts, the initial state ---------------------------------------------------


class BarFace(Section):
    type: Literal["bar_face"] = "bar_face"
    side: choice("top", "bottom") = F(..., "top (normal +y) or bottom (normal -y)")
    half_thickness: POSITIVE = F(..., "the face's offset from the bar's mid-line (m)")
    half_length: Number(exclusive_min=0.0, finite=False) = F(INF, "|xi| <= half_length (m)")


class LineSurface(Section):
    type: Literal["line"] = "line"
    point: VEC2 = F(..., "the point of the line at xi = 0 (m)")
    direction: VEC2 = F([1.0, 0.0], "the line's direction (xi is the arc length along it)")
    normal: choice("left", "right") = F("left", "the outward normal: left or right of direction")
    bounds: BOUNDS = F([-INF, INF], "[lower, upper] of the arc length xi (m)")


class CircleSurface(Section):
    type: Literal["circle"] = "circle"
    radius: POSITIVE = F(..., "radius of the disc's rim (m)")
    center: VEC2 = F([0.0, 0.0], "centre of the disc in the object frame (m)")
    bounds: BOUNDS = F([-INF, INF], "[lower, upper] of the polar angle xi along the rim (rad)")


class Patch(Section):
    lower: PAIR = F([-INF, -INF], "lower bounds of the chart coordinates (u, v)")
    upper: PAIR = F([INF, INF], "upper bounds of the chart coordinates (u, v)")


class SpherePatch(Section):
    lower: PAIR = F([-INF, -1.5], "lower bounds of (longitude, latitude) (rad)")
    upper: PAIR = F([INF, 1.5], "upper bounds of (longitude, latitude) (rad)")


class PlaneSurface(Section):
    type: Literal["plane"] = "plane"
    origin: VEC3 = F([0.0, 0.0, 0.0], "the plane's point at (u, v) = (0, 0) (m)")
    u_axis: VEC3 = F([1.0, 0.0, 0.0], "direction of the chart coordinate u (xi = (u, v), m)")
    v_axis: VEC3 = F([0.0, 1.0, 0.0], "direction of the chart coordinate v")
    bounds: Patch = F(Patch, "the patch of the surface a contact may use (xi = (u, v))")


class SphereSurface(Section):
    type: Literal["sphere"] = "sphere"
    radius: POSITIVE = F(..., "radius of the sphere (m)")
    center: VEC3 = F([0.0, 0.0, 0.0], "centre of the sphere in the object frame (m)")
    bounds: SpherePatch = F(SpherePatch, "the patch of the sphere a contact may use")


class CylinderSurface(Section):
    type: Literal["cylinder"] = "cylinder"
    radius: POSITIVE = F(..., "radius of the cylinder (m)")
    center: VEC3 = F([0.0, 0.0, 0.0], "a point of the cylinder's axis, in the object frame (m)")
    axis: VEC3 = F([0.0, 0.0, 1.0], "direction of the cylinder's axis")
    bounds: Patch = F(Patch, "the patch of the surface a contact may use (xi = (u, v))")


class BarShape(Section):
    type: Literal["bar"] = "bar"
    length: POSITIVE = F(..., "length of the bar (m)")
    thickness: POSITIVE = F(..., "thickness of the bar (m)")


class SphereShape(Section):
    type: Literal["sphere"] = "sphere"
    radius: POSITIVE = F(..., "radius of the sphere drawn (m)")


class BoxShape(Section):
    type: Literal["box"] = "box"
    size: Seq(POSITIVE, 3) = F(..., "edge lengths of the box drawn (m)")


class NoShape(Section):
    type: Literal["none"] = "none"


class AxisAngle(Section):
    type: Literal["axis_angle"] = "axis_angle"
    axis: VEC3 = F(..., "the rotation's axis (normalized)")
    angle: NUM = F(..., "the rotation's angle about 'axis' (rad)")


class Rpy(Section):
    type: Literal["rpy"] = "rpy"
    rpy: VEC3 = F(..., "the rotation as roll, pitch, yaw (rad): R = Rz(y) Ry(p) Rx(r)")


ROTATION = Tagged("type", AxisAngle, Rpy, default="axis_angle")
ORIENTATION = AnyOf(NUM, ROTATION)


class Pose(Section):
    position: POINT = F(..., "the position: [x, y] or [x, y, z] (m)")
    orientation: ORIENTATION = F(0.0, "the orientation: an angle (planar) or a rotation")


SURFACE = Tagged(
    "type", BarFace, LineSurface, CircleSurface, PlaneSurface, SphereSurface, CylinderSurface
)
SHAPE = Tagged("type", BarShape, SphereShape, BoxShape, NoShape)


class Object(Section):
    pose: Pose = F(..., "the object's initial pose (planar or spatial)")
    shape: SHAPE = F(NoShape, "the object's shape, for the figures only (kinematics use surfaces)")
    surfaces: NameMap(SURFACE, min_len=1) = F(..., "{name: surface}: the charts c(xi) (eqs. 2-4)")


class Contact(Section):
    name: NAME = F(..., "the contact's name: its variables are theta_<name>, xi_<name>")
    finger: NAME = F(..., "fingertip frame")
    surface: NAME = F(..., "the object surface touched (a key of system.object.surfaces)")
    type: choice(*sorted(CONTACT_TYPES)) = F(..., "point (frictionless), hard or soft finger")
    xi: AnyOf(NUM, Seq(NUM, min_len=1, max_len=2)) = F(..., "the initial xi (1 planar, 2 spatial)")
    theta: AnyOf(choice("auto"), NUM, Seq(NUM, min_len=1, max_len=3)) = F(
        "auto", "'auto' computes the angles that close the contact at the initial state"
    )


class Initial(Section):
    q: NameMap(NUM) = F({}, "initial joint values; an omitted joint starts mid-limits (or at 0)")
    closure: choice("auto", "solve", "check") = F(
        "auto", "auto: solved from q if it does not close; solve: always; check: refused if not"
    )


class System(Section):
    hand: Hand = F(..., "the hand: kinematic chains written here, or a URDF file")
    object: Object = F(..., "the grasped object: its initial pose, shape and surfaces")
    contacts: Seq(Contact, min_len=1) = F(..., "one entry per fingertip-surface contact")
    initial: Initial = F(Initial, "the initial state")
    closure_tolerance: POSITIVE = F(1e-6, "the largest initial closure gap allowed (m and rad)")


# -- The trajectory --------------------------------------------------------------------------------

LAW = choice(*sorted(TIME_LAWS))
SEGMENT_LAW = F("quintic", "the time law s(t) along the segment")
END_ORIENTATION = F(None, "the orientation reached at the segment's end (held if absent)")


class Pause(Section):
    type: Literal["pause"] = "pause"
    duration: POSITIVE = F(..., "how long the pose is held (s)")


class LineSegment(Section):
    type: Literal["line"] = "line"
    to: POINT = F(..., "the end point of the straight line (m)")
    duration: POSITIVE = F(..., "time taken by the line (s)")
    law: LAW = SEGMENT_LAW
    orientation: AnyOf(NUM, ROTATION, nullable=True) = END_ORIENTATION


class ArcSegment(Section):
    type: Literal["arc"] = "arc"
    center: POINT = F(..., "centre of the circular arc (m)")
    radius: POSITIVE = F(..., "radius of the arc (m)")
    from_: NUM = F(..., "the polar angle where the arc starts (rad)", alias="from")
    to: NUM = F(..., "the polar angle where the arc ends (rad; below 'from': clockwise)")
    duration: POSITIVE = F(..., "time taken by the arc (s)")
    law: LAW = SEGMENT_LAW
    normal: Seq(NUM, 3, nullable=True) = F(None, "the arc's plane normal (spatial arcs; null: z)")
    orientation: AnyOf(NUM, ROTATION, nullable=True) = END_ORIENTATION


SEGMENT = Tagged("type", Pause, LineSegment, ArcSegment)


class Trajectory(Section):
    start: Pose | None = F(None, "the desired pose at t = 0 (null: the object's initial pose)")
    segments: Seq(SEGMENT, min_len=1) = F(..., "in order; each starts where the previous one ends")


# -- Tasks -----------------------------------------------------------------------------------------


class ConstantGain(Section):
    law: Literal["constant"] = "constant"
    scale: SCALE = F(..., "the constant gain k")


class SaturatingGain(Section):
    law: Literal["saturating"] = "saturating"
    scale: SCALE = F(..., "the gain's largest value k_max")
    width: POSITIVE = F(..., "the task-variable range over which the gain rises to scale")
    start: NUM = F(0.0, "the value of the task variable where the gain is 0")


class RampGain(SaturatingGain):
    law: Literal["ramp"] = "ramp"  # type: ignore[assignment]
    start: NUM = F(..., "the value of the task variable where the gain is 0")
    direction: DIRECTION = F("above", "the gain rises as the variable grows past start, or falls")


class SmoothStepGain(RampGain):
    law: Literal["smooth_step"] = "smooth_step"  # type: ignore[assignment]


GAIN = Tagged("law", ConstantGain, RampGain, SmoothStepGain, SaturatingGain)


class Threshold(Section):
    on: NUM = F(..., "the task variable's value where the task switches on")
    off: Number(nullable=True) = F(None, "where it switches off again (null: 'on')")
    direction: DIRECTION = F("above", "above: on when the variable is above 'on'; below: below")

    @model_validator(mode="after")
    def _hysteresis(self) -> "Threshold":
        """'above' switches on above 'on' and off below 'off' (off <= on); 'below' mirrors."""
        above = self.direction == "above"
        if self.off is not None and (self.off > self.on if above else self.off < self.on):
            relation = "<=" if above else ">="
            message = f"off {self.off:g} must be {relation} on {self.on:g}"
            message += f" with direction {self.direction!r}"
            raise Invalid(message, at="off")
        return self


class FunctionTask(Section):
    """The fields every function task takes (see :mod:`dexik.tasks.registry`)."""

    dim_of: ClassVar[str | None] = None
    type: str = ""
    name: OPT_NAME = F(None, "the task's name (default from its type)")
    mode: choice("track", "bound") = F("track", "track g_ref (soft) or bound lower <= g <= upper")
    reference: AnyOf(NUM, Seq(NUM, min_len=1)) = F(0.0, "g_ref of mode track: one or one per row")
    gain: AnyOf(Number(min=0.0), GAIN) = F(1.0, "k of mode track: a number or a gain law")
    threshold: Threshold | None = F(None, "on/off with hysteresis (null: on while the gain > 0)")
    lower: Number(nullable=True) = F(None, "g_min of mode 'bound' (null: unbounded below)")
    upper: Number(nullable=True) = F(None, "g_max of mode 'bound' (null: unbounded above)")
    gamma: FRACTION = F(0.5, "the bounds' velocity-damper fraction in (0, 1]")
    weight: POSITIVE = F(1.0, "w of the task's rows relative to the other tasks of its level")

    @model_validator(mode="after")
    def _rows_and_bounds(self) -> "FunctionTask":
        ref, dim_of = self.reference, self.dim_of
        dim = 1 if dim_of is None else len(getattr(self, dim_of))
        if isinstance(ref, list) and len(ref) not in (1, dim):
            rows = f"'{dim_of}' has {dim} entries" if dim_of else "the task has 1 row"
            message = f"reference has {len(ref)} values but {rows}; give one number or {dim}"
            raise Invalid(message, at="reference")
        if self.mode == "bound" and self.lower is None and self.upper is None:
            raise Invalid("mode 'bound' needs 'lower' or 'upper' (or both)", at="mode")
        if self.lower is not None and self.upper is not None and self.lower > self.upper:
            raise Invalid(f"lower {self.lower:g} is above upper {self.upper:g}", at="lower")
        return self


def task_leaf(field: TaskField) -> Leaf:
    """The leaf of a task parameter declared as plain data."""
    bounds = {k: v for k in ("min", "max", "exclusive_min") if (v := getattr(field, k)) is not None}
    lengths: dict[str, Any] = {"min_len": field.min_len or 0, "max_len": field.max_len}
    number = Number(**bounds)
    leaf = {
        "string": Text(),
        "name": Text(min_len=1),
        "names": Seq(NAME, **lengths),
        "number": Number(**bounds),
        "numbers": Seq(number, **lengths),
        "number-or-numbers": AnyOf(number, Seq(number, **lengths)),
        "number-map": NameMap(number),
        "bool": Flag(),
    }[field.kind]
    leaf.nullable = field.nullable
    return leaf


def _task_model(entry: TaskType) -> type[Section]:
    """The model of one registered task type (function tasks also get the common fields)."""
    fields: dict[str, Any] = {"type": (Literal[entry.name], entry.name)}
    for name, f in entry.fields.items():
        fields[name] = (task_leaf(f), Field(f.default, description=f.description))
    base = FunctionTask if entry.function else Section
    model: Any = create_model(f"Task_{entry.name}", __base__=base, **fields)
    model.dim_of = entry.dim_of
    return model


class Level(Section):
    name: NAME = F(..., "the level's name (residual.<name> in the time series)")
    tasks: Any  # the task union, set by _follow_registry


# -- Resolution, simulation, outputs ---------------------------------------------------------------


LIMITS, ENGINES = choice("on", "off", "with-velocity"), choice("auto", "python", "compiled")


class Resolution(Section):
    """The keys of both methods."""

    method: str
    fallback: NAMES = F([], "resolutions tried in turn when the main one fails")
    model_limits: LIMITS = F("on", "the model's limits as hard bounds (with-velocity: rates too)")
    model_limits_gamma: FRACTION = F(0.5, "the model limits' velocity-damper fraction in (0, 1]")
    engine: ENGINES = F("auto", "auto: compiled core where it covers the stack; compiled; python")


class ClikResolution(Resolution):
    method: Literal["clik"] = "clik"
    inverse: choice(*INVERSES) = F("pinv", "pseudo-inverse (eq. 10), damped, transpose (eq. 12)")
    priority: choice(*PRIORITIES) = F(
        "augmented", "null space of all the tasks above (eq. 13), of the level above, or recursive"
    )
    damping: SCALE = F(1e-2, "lambda of the damped inverse with damping_mode fixed")
    damping_mode: choice(*DAMPING_MODES) = F("fixed", "fixed: damping; adaptive: up to lambda_max")
    epsilon: POSITIVE = F(1e-2, "the singular value below which adaptive damping starts")
    lambda_max: POSITIVE = F(1e-1, "the largest damping of the adaptive law")
    decentralized: Flag() = F(False, "the main task finger by finger (no shared joints)")
    activation: choice(*ACTIVATIONS) = F("binary", "projectors switched, or blended by the gain")
    weights: NameMap(POSITIVE) = F({}, "{variable: w}: W of the weighted inverses (default 1)")


class HqpResolution(Resolution):
    method: Literal["hqp"] = "hqp"
    backend: NAME = F("default", "default (DAQP native), daqp-hierarchical or a qpsolvers name")
    regularization: choice("min-norm", "none") = F("min-norm", "smallest-||xdot|| optimum, or any")
    damping: SCALE = F(0.0, "lambda of damped least squares in every level (0: strict)")
    options: NameMap(Raw()) = F({}, "backend settings overriding its preset (e.g. eps_abs)")


RESOLUTION = Tagged("method", ClikResolution, HqpResolution)


class Simulation(Section):
    dt: FRACTION = F(..., "the step (s): the discrete CLIK of the paper integrates with it")
    duration: SCALE = F(..., "the simulated time (s); round(duration/dt) steps")
    integrator: choice("euler", "rk4") = F("euler", "explicit Euler or classical Runge-Kutta")


class Reference(Section):
    value: NUM = F(..., "the value of the horizontal line")
    label: Text() = F("", "the line's legend entry")


class SignalFigure(Section):
    file: NAME = F(..., "the figure's file name in the run folder (e.g. fig7_q3.png)")
    signal: NAME = F(..., "the recorded signal drawn (a name under 'signals')")
    title: Text() = F("", "the figure's title (default: the signal's name)")
    ylabel: Text() = F("", "the y axis label (default: the signal's name)")
    references: Seq(Reference) = F([], "horizontal reference lines: limits, thresholds")


class Outputs(Section):
    signal_figures: Seq(SignalFigure) = F([], "figures of one recorded signal each")
    figures: Flag() = F(True, "draw the figures of the run (PNG)")
    gif: Flag() = F(True, "also write the animation motion.gif")
    timing: choice("separate", "inline") = F("separate", "timing.json only, or also metrics.json")


def _required_without_include(schema: dict[str, Any]) -> None:
    """A file with ``include`` gets keys from the file it includes: the required keys apply to a
    file without one (JSON Schema ``anyOf``)."""
    schema["anyOf"] = [{"required": ["include"]}, {"required": schema.pop("required")}]


class Config(Section):
    model_config = ConfigDict(json_schema_extra=_required_without_include)
    include: NAME = Field(None, exclude=True, description="a file (relative to this) read in here")
    name: NAME = F(..., "the experiment's name: the run folder runs/<name>, the titles")
    description: Text() = F("", "free text about the experiment")
    system: System = F(..., "the hand, the object, the contacts, the initial state")
    trajectory: Trajectory = F(..., "the desired object pose over time (the main task)")
    levels: Any = F(..., "the priority levels, highest first; a level's tasks are solved together")
    resolution: RESOLUTION = F(..., "method clik (eqs. 10-13) or hqp (hierarchical QP)")
    simulation: Simulation = F(..., "the closed-loop integration")
    signals: NameMap(NameMap(NUM, min_len=1)) = F({}, "recorded linear combinations of variables")
    outputs: Outputs = F(Outputs, "what a run writes besides the time series and metrics")


# -- Following the task registry -------------------------------------------------------------------


TASK: Any = None
CONFIG: type[Section] = Config


def _follow_registry() -> None:
    """(Re)build the task union :data:`TASK` and :data:`CONFIG` from the registry."""
    global TASK, CONFIG
    TASK = Tagged("type", *(_task_model(t) for t in task_types().values()))
    tasks: Any = (Seq(TASK, min_len=1), F(..., "the tasks of this level"))
    level = create_model("Level", __base__=Level, tasks=tasks)
    levels: Any = (Seq(level, min_len=1), Config.model_fields["levels"])
    CONFIG = create_model("Config", __base__=Config, levels=levels)


_follow_registry()
watch(_follow_registry)
SYSTEM = System
