# mypy: disable-error-code="valid-type"
"""The shape of a dexik configuration file, as pydantic v2 models (``dexik schema`` prints their
JSON Schema).

Top-level keys: ``name``, ``description``, ``system`` (hand, object, contacts, initial joint
values), ``trajectory``, ``levels`` (priority levels, highest first, each a list of tasks),
``resolution`` (``method: clik`` or ``method: hqp``), ``simulation``, ``signals``, ``outputs``.
Every number may also be written as arithmetic text with ``pi`` (``pi/2 - 0.10``).

Values are the strict leaves of :mod:`dexik.config.schema`; ``type``/``method``/``law`` choose
the variant of a discriminated union. Adding a key is one line in its model, e.g. in
:class:`HqpResolution`::

    engine: choice("auto", "python", "compiled") = F("auto", "auto: ...; python: ...")

Task types come from :mod:`dexik.tasks.registry` (each task file declares its own fields as plain
data); :data:`TASK`, :data:`LEVEL` and :data:`CONFIG` follow the registry.
"""

import math
import types
from collections.abc import Callable, Iterator
from typing import Annotated, Any, ClassVar, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator
from pydantic.fields import FieldInfo

from dexik.config.schema import (
    AnyOf,
    Flag,
    Invalid,
    Leaf,
    NameMap,
    Number,
    Raw,
    Seq,
    Tagged,
    Text,
    quote_list,
)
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

    model_config = ConfigDict(
        extra="forbid", strict=True, protected_namespaces=(), defer_build=True
    )
    #: (key, tag, variants) when this model is a variant of a tagged union
    union: ClassVar[tuple[str, str, dict[str, Any]] | None] = None

    @classmethod
    def yaml_keys(cls) -> dict[str, FieldInfo]:
        """The YAML keys (aliases) and their fields."""
        return {f.alias or n: f for n, f in cls.model_fields.items()}

    @classmethod
    def expected(cls) -> str:
        names = [k for k in cls.yaml_keys() if not (cls.union and k == cls.union[0])]
        return "a mapping with keys " + ", ".join(names) if names else "a mapping"

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise Invalid(f"expected {cls.expected()}, got {describe_raw(data)}", empty=True)
        keys = cls.yaml_keys()
        for key in data:
            if not isinstance(key, str):
                raise Invalid(f"keys must be strings, got the key {describe_raw(key)}", at=key)
            if key not in keys:
                allowed = sorted(keys)
                hint = cls._misplaced(key) or did_you_mean(key, allowed)
                raise Invalid(
                    f"unknown key {key!r}"
                    + (f"; {hint}" if hint else "")
                    + (f" (allowed keys: {', '.join(allowed)})" if allowed else ""),
                    at=key,
                    expected="one of the keys " + ", ".join(allowed),
                    allowed=allowed,
                )
        required = [k for k, f in keys.items() if f.is_required()]
        for key in required:
            if key not in data:
                raise Invalid(
                    f"missing required key {key!r} (required keys: {', '.join(required)})",
                    expected=f"a mapping with the key {key!r}",
                    allowed=list(keys),
                )
        return data

    @classmethod
    def _misplaced(cls, key: str) -> str | None:
        """A key of another variant (``backend`` under ``method: clik``), or of a mapping one or
        two levels below (``integrator`` at the top level: an indentation slip)."""
        if cls.union is not None:
            name, tag, variants = cls.union
            owners = [t for t, v in variants.items() if key in v.yaml_keys()]
            if owners:
                tags = " or ".join(f"{name}: {t}" for t in owners)
                return f"{key!r} belongs to {tags}, not to {name}: {tag}"
        paths: list[str] = []
        for path, *_ in walk("", cls, depth=3):  # the keys one or two mappings down
            parent, _, name = path.rpartition(".")
            if name == key and parent and parent not in paths:
                paths.append(parent)
        if paths:
            return f"{key!r} is a key of {' or '.join(repr(p) for p in paths[:3])}: is it indented wrongly?"
        return None


def tagged(key: str, variants: dict[str, type[Section]], default: str | None = None) -> Any:
    """The discriminated union of ``variants`` by ``key`` (``default``: the variant when the key
    is absent)."""
    return Tagged(key, variants, default).type


def items(of: Any, min_len: int = 0, *, nullable: bool = False) -> Any:
    """A list of mappings (``of``: a model or a union), at least ``min_len`` of them."""
    return Seq(of, min_len=min_len, nullable=nullable).type


def named(of: Any, min_len: int = 0) -> Any:
    """``{name: mapping}`` (``of``: a model or a union), at least ``min_len`` entries."""
    return NameMap(of, min_len=min_len).type


def annotation(f: FieldInfo) -> Any:
    """The field's annotation with its metadata (pydantic keeps them apart)."""
    params = (f.annotation, *f.metadata)
    return Annotated[params] if f.metadata else f.annotation


def _markers(ann: Any) -> Iterator[Any]:
    """What an annotation holds: leaves (Tagged too) and Section classes, through Optional."""
    base, *meta = get_args(ann) if get_origin(ann) is Annotated else (ann,)
    leaves = [m for m in (ann, *meta) if isinstance(m, Leaf)]
    if leaves:
        yield leaves[0]
    elif isinstance(base, type) and issubclass(base, Section):
        yield base
    elif get_origin(base) in (Union, types.UnionType):
        for arg in get_args(base):
            if arg is not type(None):
                yield from _markers(arg)


def expected(ann: Any) -> str:
    """What an annotation accepts, in words (messages and the YAML reference)."""
    for m in _markers(ann):
        return str(m.expected())
    return "a value"


def walk(
    path: str, ann: Any, depth: float = math.inf
) -> Iterator[tuple[str, Any, FieldInfo, type[Section]]]:
    """``(key path, annotation, field, model)`` of every field below ``ann`` (at ``path``), at
    most ``depth`` mappings down: ``a[type=x].b`` is the key ``b`` of the variant ``x``, ``[]``
    any item, ``<name>`` any key."""
    for m in _markers(ann):
        if isinstance(m, type) and issubclass(m, Section) and depth > 0:
            for key, f in m.yaml_keys().items():
                if m.union is not None and key == m.union[0]:
                    continue
                sub = f"{path}.{key}" if path else key
                yield sub, annotation(f), f, m
                yield from walk(sub, annotation(f), depth - 1)
        elif isinstance(m, Tagged):
            for tag, variant in m.variants.items():
                yield from walk(f"{path}[{m.key}={tag}]", variant, depth)
        elif isinstance(m, AnyOf):
            for alternative in m.alternatives:
                yield from walk(path, alternative, depth)
        elif isinstance(m, (Seq, NameMap)):
            yield from walk(f"{path}{'[]' if isinstance(m, Seq) else '.<name>'}", m.of, depth)


def _limits_in_order(v: list[float]) -> None:
    if v[0] > v[1]:
        raise Invalid(f"lower bound {v[0]:g} is above upper bound {v[1]:g}")


NAME = Text(min_len=1).type
NUM = Number().type
VEC2, VEC3 = Seq(Number(), 2).type, Seq(Number(), 3).type
POINT = Seq(Number(), min_len=2, max_len=3).type
POSITIVE = Number(exclusive_min=0.0).type
BOUNDS = Seq(Number(finite=False), 2, check=_limits_in_order).type


def choice(*names: str, nullable: bool = False) -> Any:
    return Text(choices=names, nullable=nullable).type


# -- The hand --------------------------------------------------------------------------------------


class Origin(Section):
    xyz: VEC3 = F([0.0, 0.0, 0.0], "translation (m)")
    rpy: VEC3 = F([0.0, 0.0, 0.0], "roll, pitch, yaw (rad), URDF order")


class Joint(Section):
    name: NAME = F(description="the joint's name (a state variable)")
    type: choice("revolute", "prismatic") = F(
        "revolute", "revolute (rotation about 'axis') or prismatic (along it)"
    )
    axis: VEC3 = F([0.0, 0.0, 1.0], "the joint axis in its own frame")
    origin: Origin = F(Origin, "a fixed transform")
    limits: Seq(Number(finite=False), 2, check=_limits_in_order, nullable=True).type = F(
        None, "[lower, upper]"
    )


class PlanarChain(Section):
    type: Literal["planar"] = "planar"
    name: NAME = F(description="the chain's name (a finger or one branch of a gripper)")
    parent: Text(nullable=True).type = F(None, "joint this chain hangs from (shared joints)")
    base: VEC2 = F([0.0, 0.0], "first joint position (m)")
    base_angle: NUM = F(0.0, "orientation of the first joint's frame (rad)")
    joints: Seq(Text(min_len=1), min_len=1).type = F(
        description="joint names of the chain, from the base to the tip"
    )
    lengths: Seq(Number(exclusive_min=0.0), min_len=1).type = F(description="link lengths (m)")
    types: Seq(Text(choices=["revolute", "prismatic"]), nullable=True).type = F(
        None, "revolute or prismatic per joint (null: all revolute)"
    )
    limits: NameMap(Seq(Number(finite=False), 2, check=_limits_in_order)).type = F(
        {}, "{joint: [lower, upper]} joint limits (rad or m)"
    )
    tip: NAME = F(description="name of the fingertip frame at the chain's end")

    @model_validator(mode="after")
    def _lengths_match(self) -> "PlanarChain":
        if len(self.joints) != len(self.lengths):
            raise Invalid(
                f"{len(self.joints)} joints but {len(self.lengths)} lengths; they must match",
                at="lengths",
            )
        for name in self.limits:
            if name not in self.joints:
                joints = quote_list(self.joints)
                raise Invalid(
                    f"limits name {name!r}, not a joint of this chain ({joints})",
                    at=("limits", name),
                )
        return self


class Tip(Section):
    name: NAME = F(description="the fingertip frame's name (contacts name it as 'finger')")
    offset: Origin = F(Origin, "the fingertip frame relative to the last joint")


class SerialChain(Section):
    type: Literal["serial"] = "serial"
    name: NAME = F(description="the chain's name (one finger)")
    parent: Text(nullable=True).type = F(
        None, "joint this chain hangs from (shared joints), null: the base"
    )
    joints: items(Joint, 1) = F(description="the chain's joints, from the base to the tip")
    tip: Tip = F(description="the fingertip frame at the chain's end")


CHAIN = tagged("type", {"planar": PlanarChain, "serial": SerialChain})


class UrdfFingertip(Section):
    name: Text(min_len=1, nullable=True).type = F(None, "defaults to link")
    link: NAME = F(description="the URDF link the frame is attached to")
    offset: Origin = F(Origin, "the frame relative to the link's origin")


class Hand(Section):
    name: Text().type = F("hand", "the hand's name in reports")
    chains: items(CHAIN, 1, nullable=True) = F(
        None, "the fingers as kinematic chains (shared joints: 'parent')"
    )
    urdf: Text(min_len=1, nullable=True).type = F(
        None,
        "URDF file (relative to this configuration file) or package://PKG/PATH (PKG searched in "
        "package_path, ROS_PACKAGE_PATH, example-robot-data), instead of 'chains'",
    )
    fingertips: items(AnyOf(Text(min_len=1), UrdfFingertip), 1, nullable=True) = F(
        None, "the fingertip (contact) frames of a URDF hand"
    )
    root: Text(min_len=1, nullable=True).type = F(None, "URDF link of the hand base")
    mimic: choice("error", "independent", "linear") = F(
        "linear",
        "URDF mimic joints: refuse them, load them as independent joints, or 'linear': "
        "q_full = M q + c over the independent joints",
    )
    mimic_pinned: choice("refuse", "allow") = F(
        "refuse",
        "mimic: linear narrows a source joint's limits to keep its mimic joints inside theirs (a "
        "warning says so); refuse: a range narrowed to a single point is an error; allow: the "
        "joint is loaded immobilized",
    )
    package_path: Seq(Text(min_len=1), nullable=True).type = F(
        None, "directories searched first for package://PKG (relative to this file)"
    )

    @model_validator(mode="after")
    def _one_source(self) -> "Hand":
        if self.chains is None and self.urdf is None:
            raise Invalid("give the hand's 'chains' or a 'urdf' file")
        if self.chains is not None and self.urdf is not None:
            raise Invalid("give either 'chains' or 'urdf', not both", at="urdf")
        if self.urdf is not None and self.fingertips is None:
            raise Invalid("a 'urdf' hand needs 'fingertips' (link names or {link, offset})")
        if self.urdf is None:
            for key in ("fingertips", "root", "package_path"):
                if getattr(self, key) is not None:
                    raise Invalid(f"'{key}' belongs to a 'urdf' hand", at=key)
        return self


# -- The object, the contacts, the initial state ---------------------------------------------------

PATCH_BOUND = Seq(Number(finite=False), 2).type


class BarFace(Section):
    type: Literal["bar_face"] = "bar_face"
    side: choice("top", "bottom") = F(
        description="which face of the bar: top (normal +y) or bottom (normal -y)"
    )
    half_thickness: POSITIVE = F(
        description="half the bar's thickness: the face's offset from the bar's mid-line (m)"
    )
    half_length: Number(exclusive_min=0.0, finite=False).type = F(
        INF, "half the face's length: xi in [-half_length, half_length] (m)"
    )


class LineSurface(Section):
    type: Literal["line"] = "line"
    point: VEC2 = F(description="the point of the line at xi = 0 (m)")
    direction: VEC2 = F([1.0, 0.0], "the line's direction (xi is the arc length along it)")
    normal: choice("left", "right") = F(
        "left", "the side of the outward normal: left or right of 'direction'"
    )
    bounds: BOUNDS = F(
        [-INF, INF],
        "[lower, upper] of the curve coordinate xi (line: arc length in m; circle: polar angle in "
        "rad)",
    )


class CircleSurface(Section):
    type: Literal["circle"] = "circle"
    radius: POSITIVE = F(description="radius of the disc's rim (m)")
    center: VEC2 = F([0.0, 0.0], "centre of the disc in the object frame (m)")
    bounds: BOUNDS = F([-INF, INF], "[lower, upper] of the polar angle xi along the rim (rad)")


class Patch(Section):
    lower: PATCH_BOUND = F([-INF, -INF], "lower bounds of the chart coordinates (u, v)")
    upper: PATCH_BOUND = F([INF, INF], "upper bounds of the chart coordinates (u, v)")


class SpherePatch(Section):
    lower: PATCH_BOUND = F([-INF, -1.5], "lower bounds of (longitude, latitude) (rad)")
    upper: PATCH_BOUND = F([INF, 1.5], "upper bounds of (longitude, latitude) (rad)")


PATCH = F(Patch, "the patch of the surface a contact may use (xi = (u, v))")


class PlaneSurface(Section):
    type: Literal["plane"] = "plane"
    origin: VEC3 = F([0.0, 0.0, 0.0], "the plane's point at (u, v) = (0, 0) (m)")
    u_axis: VEC3 = F([1.0, 0.0, 0.0], "direction of the chart coordinate u (xi = (u, v), m)")
    v_axis: VEC3 = F([0.0, 1.0, 0.0], "direction of the chart coordinate v")
    bounds: Patch = PATCH


class SphereSurface(Section):
    type: Literal["sphere"] = "sphere"
    radius: POSITIVE = F(description="radius of the sphere (m)")
    center: VEC3 = F([0.0, 0.0, 0.0], "centre of the sphere in the object frame (m)")
    bounds: SpherePatch = F(SpherePatch, "the patch of the sphere a contact may use")


class CylinderSurface(Section):
    type: Literal["cylinder"] = "cylinder"
    radius: POSITIVE = F(description="radius of the cylinder (m)")
    center: VEC3 = F([0.0, 0.0, 0.0], "a point of the cylinder's axis, in the object frame (m)")
    axis: VEC3 = F([0.0, 0.0, 1.0], "direction of the cylinder's axis")
    bounds: Patch = PATCH


SURFACE = tagged(
    "type",
    {
        "bar_face": BarFace,
        "line": LineSurface,
        "circle": CircleSurface,
        "plane": PlaneSurface,
        "sphere": SphereSurface,
        "cylinder": CylinderSurface,
    },
)


class BarShape(Section):
    type: Literal["bar"] = "bar"
    length: POSITIVE = F(description="length of the bar (m)")
    thickness: POSITIVE = F(description="thickness of the bar (m)")


class SphereShape(Section):
    type: Literal["sphere"] = "sphere"
    radius: POSITIVE = F(description="radius of the sphere drawn (m)")


class BoxShape(Section):
    type: Literal["box"] = "box"
    size: Seq(Number(exclusive_min=0.0), 3).type = F(
        description="edge lengths of the box drawn (m)"
    )


class NoShape(Section):
    type: Literal["none"] = "none"


SHAPE = tagged("type", {"bar": BarShape, "sphere": SphereShape, "box": BoxShape, "none": NoShape})


class AxisAngle(Section):
    type: Literal["axis_angle"] = "axis_angle"
    axis: VEC3 = F(description="the rotation's axis (normalized)")
    angle: NUM = F(description="the rotation's angle about 'axis' (rad)")


class Rpy(Section):
    type: Literal["rpy"] = "rpy"
    rpy: VEC3 = F(description="the rotation as roll, pitch, yaw (rad): R = Rz(y) Ry(p) Rx(r)")


ROTATION = tagged("type", {"axis_angle": AxisAngle, "rpy": Rpy}, default="axis_angle")
ORIENTATION = AnyOf(Number(), ROTATION).type


class Pose(Section):
    position: POINT = F(
        description="the object frame's initial position: [x, y] planar, [x, y, z] spatial (m)"
    )
    orientation: ORIENTATION = F(
        0.0, "the object frame's initial orientation: an angle phi (planar) or a rotation (spatial)"
    )


class Object(Section):
    pose: Pose = F(
        description="planar: position [x, y], orientation phi; spatial: position [x, y, z], "
        "orientation a rotation"
    )
    shape: SHAPE = F(NoShape, "the object's shape, for the figures only (kinematics use surfaces)")
    surfaces: named(SURFACE, 1) = F(
        description=(
            "{name: surface}: the charts c(xi) of the object's surfaces (eqs. 2-4), in the"
            " object frame"
        )
    )


class Contact(Section):
    name: NAME = F(description="the contact's name: its variables are theta_<name>, xi_<name>")
    finger: NAME = F(description="fingertip frame")
    surface: NAME = F(description="the object surface touched (a key of system.object.surfaces)")
    type: choice(*sorted(CONTACT_TYPES)) = F(
        description=(
            "point (without friction: xi varies, a passive joint), hard (hard finger: xi "
            "fixed) or soft (soft finger: also no spin)"
        )
    )
    xi: AnyOf(Number(), Seq(Number(), min_len=1, max_len=2)).type = F(
        description=(
            "the initial surface coordinates of the contact point (1 planar, 2 spatial); "
            "constant for hard and soft contacts"
        )
    )
    theta: AnyOf(Text(choices=["auto"]), Number(), Seq(Number(), min_len=1, max_len=3)).type = F(
        "auto", "'auto' computes the angles that close the contact at the initial state"
    )


class Initial(Section):
    q: NameMap(Number()).type = F(
        {},
        "initial joint values (a guess unless closure: check); an omitted joint starts at the "
        "middle of its limits (0 without limits)",
    )
    closure: choice("auto", "solve", "check") = F(
        "auto",
        "auto: a state that closes within closure_tolerance is used as given, one that does not "
        "is solved from it as a guess (a warning says how far each variable moved); solve: "
        "always solved to a residual of 1e-10 (joints and contact angles; object pose and "
        "contact coordinates held); check: refused unless it closes",
    )


class System(Section):
    hand: Hand = F(description="the hand: kinematic chains written here, or a URDF file")
    object: Object = F(
        description="the grasped object: its initial pose, its shape (drawing) and its surfaces"
    )
    contacts: items(Contact, 1) = F(
        description="one entry per contact between a fingertip frame and a surface"
    )
    initial: Initial = F(Initial, "the initial state")
    closure_tolerance: POSITIVE = F(
        1e-6,
        "the largest gap allowed between the declared object pose and the pose seen through each "
        "finger at the initial state (m and rad)",
    )


# -- The trajectory --------------------------------------------------------------------------------

LAW = choice(*sorted(TIME_LAWS))
SEGMENT_LAW = F(
    "quintic",
    "the time law s(t) along the segment (quintic: zero velocity and acceleration at both ends)",
)
END_ORIENTATION = F(None, "the orientation reached at the segment's end (held if absent)")


class Pause(Section):
    type: Literal["pause"] = "pause"
    duration: POSITIVE = F(description="how long the pose is held (s)")


class LineSegment(Section):
    type: Literal["line"] = "line"
    to: POINT = F(description="the end point of the straight line (m)")
    duration: POSITIVE = F(description="time taken by the line (s)")
    law: LAW = SEGMENT_LAW
    orientation: ORIENTATION | None = END_ORIENTATION


class ArcSegment(Section):
    type: Literal["arc"] = "arc"
    center: POINT = F(description="centre of the circular arc (m)")
    radius: POSITIVE = F(description="radius of the arc (m)")
    from_: NUM = F(alias="from", description="the polar angle where the arc starts (rad)")
    to: NUM = F(description="the polar angle where the arc ends (rad; below 'from': clockwise)")
    duration: POSITIVE = F(description="time taken by the arc (s)")
    law: LAW = SEGMENT_LAW
    normal: Seq(Number(), 3, nullable=True).type = F(
        None, "the arc's plane normal (spatial arcs; null: z)"
    )
    orientation: ORIENTATION | None = END_ORIENTATION


SEGMENT = tagged("type", {"pause": Pause, "line": LineSegment, "arc": ArcSegment})


class Start(Section):
    position: POINT = F(description="the desired position at t = 0 (m)")
    orientation: ORIENTATION = F(0.0, "the desired orientation at t = 0: an angle or a rotation")


class Trajectory(Section):
    start: Start | None = F(None, "defaults to the object's initial pose")
    segments: items(SEGMENT, 1) = F(
        description="the segments in order; each starts where the previous one ends"
    )


# -- Tasks -----------------------------------------------------------------------------------------

SCALE = Number(min=0.0).type
DIRECTION = choice("above", "below")


class ConstantGain(Section):
    law: Literal["constant"] = "constant"
    scale: SCALE = F(description="the constant gain k")


def _rising_gain(name: str, law: str, shape: str) -> type[Section]:
    """A gain law that rises from 0 to ``scale`` over ``width`` past ``start`` (ramp,
    smooth_step); ``shape``: its formula."""
    model: type[Section] = create_model(
        name,
        __base__=Section,
        law=(Literal[law], law),  # type: ignore[arg-type]  # a Literal of the argument
        scale=(SCALE, F(description=f"the gain's largest value k_max (k = {shape})")),
        start=(NUM, F(description=f"the task variable where the {law} law starts")),
        width=(
            POSITIVE,
            F(
                description=f"the task-variable range over which the {law} law rises from 0 to scale"
            ),
        ),
        direction=(
            DIRECTION,
            F(
                "above",
                f"above: the {law} law rises as the variable grows past 'start'; below: as it "
                "falls past 'start'",
            ),
        ),
    )
    return model


RampGain = _rising_gain("RampGain", "ramp", "scale clip(u, 0, 1)")
SmoothStepGain = _rising_gain(
    "SmoothStepGain", "smooth_step", "scale (1 - cos(pi clip(u, 0, 1)))/2"
)


class SaturatingGain(Section):
    law: Literal["saturating"] = "saturating"
    scale: SCALE = F(
        description="the gain's largest value k_max (k = scale min(1, |v - start|/width))"
    )
    width: POSITIVE = F(
        description="the task-variable range over which the saturating law rises from 0 to scale"
    )
    start: NUM = F(0.0, "the value of the task variable where the gain is 0")


GAIN = tagged(
    "law",
    {
        "constant": ConstantGain,
        "ramp": RampGain,
        "smooth_step": SmoothStepGain,
        "saturating": SaturatingGain,
    },
)


class Threshold(Section):
    on: NUM = F(description="the task variable's value where the task switches on")
    off: Number(nullable=True).type = F(
        None, "where it switches off again (hysteresis; null: the same as 'on')"
    )
    direction: DIRECTION = F(
        "above", "above: on when the variable is above 'on'; below: when below"
    )

    @model_validator(mode="after")
    def _hysteresis(self) -> "Threshold":
        """'above' switches on above 'on' and off below 'off' (off <= on); 'below' mirrors."""
        above = self.direction == "above"
        if self.off is not None and (self.off > self.on if above else self.off < self.on):
            relation = "<=" if above else ">="
            raise Invalid(
                f"off {self.off:g} must be {relation} on {self.on:g} with direction "
                f"{self.direction!r}",
                at="off",
            )
        return self


class FunctionTask(Section):
    """The fields every function task takes (see :mod:`dexik.tasks.registry`)."""

    dim_of: ClassVar[str | None] = None
    type: str = ""
    name: Text(min_len=1, nullable=True).type = F(
        None, "the task's name in reports and time series (default from its type)"
    )
    mode: choice("track", "bound") = F(
        "track",
        "track: J_g xdot = k (reference - g), a soft equality; bound: lower <= g <= upper as a "
        "velocity damper, a hard inequality (HQP)",
    )
    reference: AnyOf(Number(), Seq(Number(), min_len=1)).type = F(
        0.0, "g_ref tracked in mode 'track': one number, or one per row"
    )
    gain: AnyOf(Number(min=0.0), GAIN).type = F(
        1.0, "k of the tracking law: a number, or a law of the task variable"
    )
    threshold: Threshold | None = F(
        None,
        "activation with hysteresis: the task is on past 'on' and off again past 'off' (null: "
        "active whenever its gain is > 0)",
    )
    lower: Number(nullable=True).type = F(None, "g_min of mode 'bound' (null: unbounded below)")
    upper: Number(nullable=True).type = F(None, "g_max of mode 'bound' (null: unbounded above)")
    gamma: Number(exclusive_min=0.0, max=1.0).type = F(
        0.5,
        "damper fraction in (0, 1]: gamma (g_min - g)/dt <= J_g xdot <= gamma (g_max - g)/dt, "
        "so one Euler step cannot cross a bound",
    )
    weight: POSITIVE = F(1.0, "w of the task's rows relative to the other tasks of its level")

    @model_validator(mode="after")
    def _rows_and_bounds(self) -> "FunctionTask":
        ref, dim_of = self.reference, self.dim_of
        dim = 1 if dim_of is None else len(getattr(self, dim_of))
        if isinstance(ref, list) and len(ref) not in (1, dim):
            rows = f"'{dim_of}' has {dim} entries" if dim_of else "the task has 1 row"
            raise Invalid(
                f"reference has {len(ref)} values but {rows}; give one number or {dim}",
                at="reference",
            )
        if self.mode == "bound" and self.lower is None and self.upper is None:
            raise Invalid("mode 'bound' needs 'lower' or 'upper' (or both)", at="mode")
        if self.lower is not None and self.upper is not None and self.lower > self.upper:
            raise Invalid(f"lower {self.lower:g} is above upper {self.upper:g}", at="lower")
        return self


def task_leaf(field: TaskField | Leaf) -> Leaf:
    """The leaf of a task parameter declared as plain data (a :class:`Leaf` is used as is)."""
    if isinstance(field, Leaf):
        return field
    bounds = {k: v for k in ("min", "max", "exclusive_min") if (v := getattr(field, k)) is not None}
    number, null = Number(**bounds), dict[str, Any](nullable=field.nullable)
    lengths: dict[str, Any] = {"min_len": field.min_len or 0, "max_len": field.max_len}
    kinds: dict[str, Callable[[], Leaf]] = {
        "string": lambda: Text(**null),
        "name": lambda: Text(min_len=1, **null),
        "names": lambda: Seq(Text(min_len=1), **lengths, **null),
        "number": lambda: Number(**bounds, **null),
        "numbers": lambda: Seq(number, **lengths, **null),
        "number-or-numbers": lambda: AnyOf(number, Seq(number, **lengths), **null),
        "number-map": lambda: NameMap(number, **null),
        "bool": lambda: Flag(**null),
    }
    return kinds[field.kind]()


def _task_model(entry: TaskType) -> type[Section]:
    """The model of one registered task type (function tasks also get the common fields)."""
    fields: dict[str, Any] = {"type": (Literal[entry.name], entry.name)}
    for name, f in entry.fields.items():
        default = getattr(f, "default", ...)
        fields[name] = (task_leaf(f).type, Field(default, description=f.description))
    base = FunctionTask if entry.function else Section
    model: Any = create_model(f"Task_{entry.name}", __base__=base, **fields)
    if entry.function:
        model.dim_of = entry.dim_of
    return model


class Level(Section):
    name: NAME = F(description="the level's name (residual.<name> in the time series)")
    tasks: Any  # the task union, set by _follow_registry


# -- Resolution, simulation, outputs ---------------------------------------------------------------

_FALLBACK = (
    "resolutions tried in turn when the main one fails: HQP backend names or clik-pinv / "
    "clik-damped (equality tasks only; dropped inequalities are reported)"
)
_MODEL_LIMITS = (
    "on: the joint limits (chains, URDF) and the surfaces' extents for sliding contact "
    "coordinates are hard velocity-damper bounds of every HQP run (a joint_limit or "
    "contact_patch task on the same variable replaces them); CLIK warns when one is left; "
    "with-velocity: also the URDF velocity limits as rate bounds; off: neither"
)
_GAMMA = "gamma of the model limits' velocity dampers, in (0, 1]"
_ENGINE = (
    "auto: the compiled core (dexik._core) resolves hqp with backend default and damping 0, "
    "the Python solvers the rest, and evaluates planar models in the core; on a planar grasp "
    "whose tasks are all built-in (object_pose, rate_bounds, joint_limit, posture, "
    "contact_distance, centering, contact_patch, regularization) the whole step (model, task "
    "rows, hqp or clik pinv/augmented without weights, centralized, reports) is one compiled "
    "call (dexik.solvers.fused; a spatial grasp's, with contacts on planes, spheres and "
    "cylinders: dexik.solvers.grasp_compiled), otherwise the task rows come from Python; "
    "compiled: the core "
    "wherever it covers the options (also clik pinv/augmented without weights, centralized), "
    "an error elsewhere; python: always the Python solvers, task rows and model evaluation "
    "(the reference)"
)
FRACTION = Number(exclusive_min=0.0, max=1.0).type
NAMES = Seq(Text(min_len=1)).type


class ClikResolution(Section):
    method: Literal["clik"] = "clik"
    inverse: choice(*INVERSES) = F(
        "pinv",
        "pinv: pseudo-inverse (eq. 10); damped: damped least squares; transpose: Jacobian "
        "transpose (eq. 12); weighted variants use 'weights'",
    )
    priority: choice(*PRIORITIES) = F(
        "augmented",
        "augmented: projection onto the null space (eq. 11) of all the tasks above (eq. 13); "
        "successive: of the level above only; recursive: strict recursion",
    )
    damping: SCALE = F(1e-2, "lambda of the damped inverse with damping_mode fixed")
    damping_mode: choice(*DAMPING_MODES) = F(
        "fixed",
        "fixed: lambda = damping; adaptive: lambda grows from 0 to lambda_max as the smallest "
        "singular value falls below epsilon",
    )
    epsilon: POSITIVE = F(1e-2, "the singular value below which adaptive damping starts")
    lambda_max: POSITIVE = F(1e-1, "the largest damping of the adaptive law")
    decentralized: Flag().type = F(
        False,
        "solve the main task finger by finger (the paper's per-finger loops) when the fingers "
        "share no joint",
    )
    activation: choice(*ACTIVATIONS) = F(
        "binary",
        "binary: a task enters the projectors of the tasks below it when its gain leaves 0 "
        "(eq. 13); continuous: its projector is blended by its gain law's shape k/scale "
        "(priority augmented only)",
    )
    weights: NameMap(Number(exclusive_min=0.0)).type = F(
        {}, "{variable: w}: the diagonal of W of the weighted inverses (default 1)"
    )
    fallback: NAMES = F([], _FALLBACK)
    model_limits: choice("on", "off", "with-velocity") = F("on", _MODEL_LIMITS)
    model_limits_gamma: FRACTION = F(0.5, _GAMMA)
    engine: choice("auto", "python", "compiled") = F("auto", _ENGINE)


class HqpResolution(Section):
    method: Literal["hqp"] = "hqp"
    backend: NAME = F(
        "default",
        "default (DAQP native), daqp-hierarchical, or any installed qpsolvers backend (osqp, "
        "proxqp, clarabel, quadprog, piqp, highs, ...)",
    )
    regularization: choice("min-norm", "none") = F(
        "min-norm",
        "min-norm: the smallest ||xdot|| among the lexicographic optima; none: whatever optimum "
        "the backend returns",
    )
    damping: SCALE = F(
        0.0, "lambda >= 0 of damped least squares inside every level (0: strict priorities)"
    )
    options: NameMap(Raw()).type = F({}, "backend settings overriding its preset (e.g. eps_abs)")
    fallback: NAMES = F([], _FALLBACK)
    model_limits: choice("on", "off", "with-velocity") = F("on", _MODEL_LIMITS)
    model_limits_gamma: FRACTION = F(0.5, _GAMMA)
    engine: choice("auto", "python", "compiled") = F("auto", _ENGINE)


RESOLUTION = tagged("method", {"clik": ClikResolution, "hqp": HqpResolution})


class Simulation(Section):
    dt: FRACTION = F(description="the step (s): the discrete CLIK of the paper integrates with it")
    duration: SCALE = F(description="the simulated time (s); round(duration/dt) steps")
    integrator: choice("euler", "rk4") = F(
        "euler", "euler: explicit Euler (the paper's discrete CLIK); rk4: classical Runge-Kutta"
    )


class Reference(Section):
    value: NUM = F(..., "the value of the horizontal line")
    label: Text().type = F("", "the line's legend entry")


class SignalFigure(Section):
    file: NAME = F(..., "the figure's file name in the run folder (e.g. fig7_q3.png)")
    signal: NAME = F(..., "the recorded signal drawn (a name under 'signals')")
    title: Text().type = F("", "the figure's title (default: the signal's name)")
    ylabel: Text().type = F("", "the y axis label (default: the signal's name)")
    references: items(Reference) = F([], "horizontal reference lines: limits, thresholds")


class Outputs(Section):
    signal_figures: items(SignalFigure) = F(
        [],
        "figures of one recorded signal each, with reference lines (the case study's Figs. 7 "
        "and 8); also drawn overlaid by dexik compare",
    )
    figures: Flag().type = F(True, "draw the figures of the run (PNG)")
    gif: Flag().type = F(True, "also write the animation motion.gif")
    timing: choice("separate", "inline") = F(
        "separate",
        "separate: wall-clock timings go to timing.json only, so that two runs of one config "
        "write byte-identical metrics.json; inline: also under 'timing' in metrics.json",
    )


def _required_without_include(schema: dict[str, Any]) -> None:
    """A file with ``include`` gets keys from the file it includes: the required keys apply to a
    file without one (JSON Schema ``anyOf``)."""
    schema["anyOf"] = [{"required": ["include"]}, {"required": schema.pop("required")}]


class Config(Section):
    model_config = ConfigDict(json_schema_extra=_required_without_include)
    include: NAME = Field(
        None,
        exclude=True,
        description="a file (relative to this one) whose top-level keys are read in at this place "
        "(it may include another in turn); a key given in both files is an error",
    )
    name: NAME = F(
        description="the experiment's name: the run folder runs/<name> and the figures' titles"
    )
    description: Text().type = F("", "free text about the experiment")
    system: System = F(
        description="the hand, the object, the contacts between them and the initial joint values"
    )
    trajectory: Trajectory = F(
        description="the desired object pose over time (the main task's reference)"
    )
    levels: Any = F(
        description="the priority levels, highest first; each level's tasks are solved together"
    )
    resolution: RESOLUTION = F(
        description=(
            "how the stack is resolved: method clik (null-space projections, eqs. 10-13) "
            "or hqp (hierarchical QP)"
        )
    )
    simulation: Simulation = F(description="the closed-loop integration")
    signals: NameMap(NameMap(Number(), min_len=1)).type = F(
        {},
        "{name: {variable: coefficient}}: linear combinations of variables recorded as time-series"
        " columns and metrics (e.g. d13: {xi_3: 1, xi_1: -1})",
    )
    outputs: Outputs = F(Outputs, "what a run writes besides the time series and metrics")


# -- Following the task registry -------------------------------------------------------------------


TASK: Any = None
LEVEL: type[Section] = Level
CONFIG: type[Section] = Config


def _follow_registry() -> None:
    """(Re)build the task union, :data:`LEVEL` and :data:`CONFIG` from the registry."""
    global TASK, LEVEL, CONFIG
    TASK = tagged("type", {n: _task_model(t) for n, t in task_types().items()})
    tasks = F(description="the tasks of this level")
    LEVEL = create_model("Level", __base__=Level, tasks=(items(TASK, 1), tasks))
    levels = F(description=Config.model_fields["levels"].description)
    CONFIG = create_model("Config", __base__=Config, levels=(items(LEVEL, 1), levels))


_follow_registry()
watch(_follow_registry)
SYSTEM = System
