"""Build an :class:`~dexik.experiment.Experiment` from a configuration file.

:func:`load_experiment` loads and validates the file against :data:`dexik.config.spec.CONFIG`
(errors carry file:line:column and the key path), builds the hand, surfaces, contacts,
trajectory and tasks of its sections and hands them to the library, which does the rest as for a
Python user: :func:`~dexik.kinematics.closure.initial_grasp` (``theta: auto``, the closure),
:func:`~dexik.solvers.factory.make_resolver` (``resolution:``) and
:func:`~dexik.experiment.make_experiment` (model limits, signals, checks). Errors of the model
itself (an unknown fingertip, a contact that does not close, a variable no task can find, an
unknown backend) are raised as :class:`~dexik.exceptions.ConfigError` located at the key that
caused them (the library names it in the error's ``at``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from dexik.config import spec
from dexik.config.schema import load_config, read_config
from dexik.config.yamlio import Node
from dexik.exceptions import ConfigError, DexikError
from dexik.experiment import Experiment, make_experiment
from dexik.kinematics import surface as surf
from dexik.kinematics.chain import Frame, Hand, Joint, planar_chain, rpy_transform
from dexik.kinematics.closure import initial_grasp
from dexik.kinematics.contact import Contact
from dexik.kinematics.grasp import GraspModel
from dexik.solvers.factory import make_resolver
from dexik.spatial import axis_angle_matrix, rot_z
from dexik.tasks.registry import BuildContext, build_task
from dexik.tasks.task import Task
from dexik.trajectory import Arc, InterpolatedOrientation, Line, Pause, Segment, Trajectory

T = TypeVar("T")
#: a library error's ``at`` parts renamed to the file's keys: ``{(position, part): parts}``
Alias = Mapping[tuple[int, str | int], tuple[str | int, ...]]
FREE = (-math.inf, math.inf)


def _error_at(node: Node, at: tuple[str | int, ...], message: str, alias: Alias) -> ConfigError:
    """A ConfigError at the key path ``at`` under ``node`` (the ``at`` of a library error, its
    parts renamed to the file's by ``alias``), as deep as the file has it (a default: at its
    section)."""
    parts = [q for k, part in enumerate(at) for q in alias.get((k, part), (part,))]
    for k, part in enumerate(parts):
        if node.is_mapping and (k == len(parts) - 1 or part not in node):
            return node.error(message, key=part)
        if not node.is_mapping and not (isinstance(part, int) and 0 <= part < len(node)):
            break
        node = node[part]
    return node.error(message)


def _quoted(node: Node, message: str) -> Node:
    """The name (a string value or list item of ``node``) that ``message`` quotes first, e.g.
    ``variable: qA33`` for "unknown variable 'qA33'; ..." (else ``node``)."""
    names = [
        item
        for key, child in node.items()
        if key not in ("type", "name")
        for item in (list(child) if child.is_sequence else [child])
        if item.is_scalar and isinstance(item.scalar, str) and repr(item.scalar) in message
    ]
    return min(names, key=lambda item: message.find(repr(item.scalar)), default=node)


def _located(
    node: Node,
    build: Callable[[], T],
    *,
    key: str | None = None,
    alias: Alias | None = None,
    quoted: bool = False,
) -> T:
    """Run ``build``; a model or solver error becomes a ConfigError at ``node``: at the key path
    its ``at`` (an unlocated ConfigError: its ``key``) names (:func:`_error_at`), else at the name
    its message quotes first if ``quoted`` (:func:`_quoted`), else at ``key``."""
    try:
        return build()
    except DexikError as exc:
        if isinstance(exc, ConfigError) and exc.path is not None:  # located already
            raise
        reason, at = getattr(exc, "reason", str(exc)), getattr(exc, "key", None) or key
        where = _quoted(node, reason) if quoted and not exc.at and not at else node
        raise _error_at(where, exc.at or ((at,) if at else ()), reason, alias or {}) from exc


def _planar_angle(spec: Any) -> float:
    """The orientation of a planar pose: an angle (a rotation mapping is refused)."""
    if isinstance(spec, dict):
        message = "a planar pose (position [x, y]) takes its orientation as an angle (rad), got"
        hint = "a rotation mapping; give the position as [x, y, z] for a spatial pose"
        raise ConfigError(f"{message} {hint}", key="orientation")
    return float(spec)


def _pose_rotation(spec: Any, planar: bool) -> np.ndarray:
    """The rotation matrix of a pose's orientation (of a planar pose: of its angle)."""
    return _rotation(_planar_angle(spec) if planar else spec)


def _rotation(spec: Any) -> np.ndarray:
    if isinstance(spec, (int, float)):
        return rot_z(float(spec))
    if "rpy" in spec:
        return rpy_transform((0.0, 0.0, 0.0), spec["rpy"])[:3, :3]
    return axis_angle_matrix(np.asarray(spec["axis"], dtype=float), float(spec["angle"]))


# -- hand -----------------------------------------------------------------------------------------
def build_urdf_hand(data: dict[str, Any], node: Node) -> Hand:
    """``system.hand: {urdf: FILE | package://PKG/PATH, fingertips: [LINK | {name, link, offset}],
    root, mimic, package_path}`` (relative paths against the configuration file's directory).

    See :func:`dexik.kinematics.urdf.load_urdf`; a model error (missing file, unknown link,
    unsupported joint) is located at ``urdf`` (or where its ``at`` says: the fingertips, root).
    """
    from dexik.kinematics.urdf import load_urdf

    source = Path(node.file)
    options = {k: data[k] for k in ("fingertips", "root", "mimic", "name")}
    options["package_path"] = data["package_path"] or ()
    options["allow_pinned"] = data["mimic_pinned"] == "allow"
    options["base_dir"] = source.parent if source.is_file() else None
    return _located(node, partial(load_urdf, data["urdf"], **options), key="urdf")


def _chain(chain: dict[str, Any]) -> tuple[list[Joint], list[Frame]]:
    if chain["type"] == "planar":
        options = {k: chain[k] for k in ("base", "base_angle", "parent", "tip")}
        options["kinds"] = chain["types"]
        limits = [chain["limits"].get(name, FREE) for name in chain["joints"]]
        return planar_chain(chain["joints"], chain["lengths"], limits=limits, **options)
    joints: list[Joint] = []
    for j in chain["joints"]:
        parent = joints[-1].name if joints else chain["parent"]
        origin, (lower, upper) = rpy_transform(**j["origin"]), j["limits"] or FREE
        joints.append(Joint(j["name"], j["type"], parent, origin, j["axis"], lower, upper))
    tip = chain["tip"]
    return joints, [Frame(tip["name"], joints[-1].name, rpy_transform(**tip["offset"]))]


def build_hand(data: dict[str, Any], node: Node) -> Hand:
    if data.get("urdf") is not None:
        return build_urdf_hand(data, node)
    pairs = zip(data["chains"], node["chains"], strict=True)
    chains = [_located(chain_node, partial(_chain, chain)) for chain, chain_node in pairs]
    joints, frames = [j for js, _ in chains for j in js], [f for _, fs in chains for f in fs]
    return _located(node, lambda: Hand(joints, frames, name=data["name"]))


# -- object and contacts --------------------------------------------------------------------------
#: the library's surface of each ``type:`` (the other keys are its keyword arguments)
_SURFACES: dict[str, Callable[..., surf.Surface]] = {
    "line": surf.PlanarLine,
    "circle": surf.PlanarCircle,
    "plane": surf.Plane,
    "sphere": surf.Sphere,
    "cylinder": surf.Cylinder,
}


def build_surface(name: str, s: dict[str, Any]) -> surf.Surface:
    """The surface ``name`` of ``system.object.surfaces`` (a bar face names itself)."""
    options = {k: v for k, v in s.items() if k != "type"}
    if isinstance(s.get("bounds"), dict):  # a patch of (u, v)
        options["bounds"] = (s["bounds"]["lower"], s["bounds"]["upper"])
    if s["type"] == "bar_face":
        return surf.bar_face(**options)
    return _SURFACES[s["type"]](**options, name=name)


#: where the arguments of :func:`~dexik.kinematics.closure.initial_grasp` are in ``system:``
_GRASP_KEYS: Alias = {(0, "q"): ("initial", "q"), (2, "frame"): ("finger",)}


def build_grasp(data: dict[str, Any], node: Node) -> tuple[GraspModel, np.ndarray]:
    """The grasp model and the initial state (:func:`~dexik.kinematics.closure.initial_grasp`:
    ``theta: auto`` contacts, the closure checked or solved); its errors located."""
    hand = build_hand(data["hand"], node["hand"])
    obj = data["object"]
    surfaces = {
        name: _located(node["object"]["surfaces"], partial(build_surface, name, s), key=name)
        for name, s in obj["surfaces"].items()
    }
    contacts = []
    for c, c_node in zip(data["contacts"], node["contacts"], strict=True):
        if c["surface"] not in surfaces:
            known = f"surfaces of the object: {list(surfaces)}"
            raise c_node.error(f"unknown surface {c['surface']!r}; {known}", key="surface")
        theta = None if c["theta"] == "auto" else c["theta"]
        surface = surfaces[c["surface"]]
        make = partial(Contact, c["name"], c["finger"], surface, c["type"], xi=c["xi"], theta=theta)
        contacts.append(_located(c_node, make))
    mode, pose = data["initial"]["closure"], obj["pose"]
    planar, value = len(pose["position"]) == 2, pose["orientation"]
    turn = partial(_pose_rotation, value, planar)  # a zero axis: located at the orientation
    rotation = _located(node["object"]["pose"], turn, key="orientation")
    options = {"closure": mode, "tol": data["closure_tolerance"], "name": hand.name}
    options.update(object_position=pose["position"], object_orientation=rotation)
    try:
        return initial_grasp(hand, contacts, data["initial"]["q"], **options)
    except DexikError as exc:  # a contact that cannot be closed: say which closure mode tried
        solved = len(exc.at) == 2 and exc.at[0] == "contacts" and mode != "check"
        message = f"{exc} (system.initial.closure: {mode})" if solved else str(exc)
        raise _error_at(node, exc.at or ("contacts",), message, _GRASP_KEYS) from exc


# -- trajectory -----------------------------------------------------------------------------------
def _segment(seg: dict[str, Any], start: tuple[Any, Any], planar: bool) -> tuple[Segment, Any]:
    """One segment starting at the pose ``start`` (position, orientation), and where it ends."""
    position, orientation = start
    if seg["type"] == "pause":
        return Pause(seg["duration"]), start
    o = None
    if seg["orientation"] is not None:
        end = _planar_angle(seg["orientation"]) if planar else _rotation(seg["orientation"])
        o, orientation = InterpolatedOrientation(orientation, end), end
    options = {k: v for k, v in seg.items() if k not in ("type", "from", "to", "orientation")}
    if seg["type"] == "arc":
        arc = Arc(angle_start=seg["from"], angle_end=seg["to"], orientation=o, **options)
        return arc, (arc.point(seg["to"]), orientation)
    if len(seg["to"]) != len(position):
        message = f"'to' has {len(seg['to'])} coordinates, the trajectory {len(position)}"
        raise ConfigError(message, key="to")
    return Line(position, seg["to"], orientation=o, **options), (seg["to"], orientation)


def build_trajectory(data: dict[str, Any], node: Node, object_pose: dict[str, Any]) -> Trajectory:
    start = data["start"] or object_pose
    position = np.asarray(start["position"], dtype=float)
    planar = position.size == 2
    read = _planar_angle if planar else _rotation  # an angle, or a rotation (a zero axis)
    at = (node["start"], "orientation") if data["start"] else (node, "start")
    orientation: Any = _located(at[0], partial(read, start["orientation"]), key=at[1])
    start_pose: Any = np.array([*position, orientation]) if planar else (position, orientation)
    segments: list[Segment] = []
    pose = (position, orientation)
    for seg, seg_node in zip(data["segments"], node["segments"], strict=True):
        segment, pose = _located(seg_node, partial(_segment, seg, pose, planar))
        segments.append(segment)
    return _located(node, lambda: Trajectory(segments, start=start_pose), key="segments")


# -- the whole file -------------------------------------------------------------------------------
def load_experiment(
    source: str | Path, *, overrides: Iterable[str] = (), figures: bool | None = None
) -> Experiment:
    """Load, validate and build a configuration file (``overrides``: ``KEY=VALUE`` strings)."""
    node = read_config(source, overrides)
    data = load_config(node, spec.CONFIG)
    return build_experiment(data, node, source=str(source), figures=figures)


#: where the arguments of :func:`~dexik.experiment.make_experiment` are in the file
_EXPERIMENT_KEYS: Alias = {(0, k): ("simulation", k) for k in ("duration", "dt")}


def build_experiment(
    data: dict[str, Any], node: Node, *, source: str | None = None, figures: bool | None = None
) -> Experiment:
    """The experiment of a validated configuration: the grasp, the trajectory and the tasks
    built here, the rest by :func:`~dexik.experiment.make_experiment`; errors located."""
    model, x0 = build_grasp(data["system"], node["system"])
    trajectory = build_trajectory(
        data["trajectory"], node["trajectory"], data["system"]["object"]["pose"]
    )
    ctx = BuildContext(trajectory=trajectory)
    levels: list[list[Task]] = []
    seen: dict[str, Node] = {}
    for lv, lv_node in zip(data["levels"], node["levels"], strict=True):
        levels.append([])
        for t, t_node in zip(lv["tasks"], lv_node["tasks"], strict=True):
            task = _located(t_node, partial(build_task, t, ctx))
            if task.name in seen:
                where = seen[task.name].location()
                message = f"task name {task.name!r} is used twice (also at {where})"
                raise t_node.error(f"{message}; give each task a unique 'name'")
            seen[task.name] = t_node
            _located(t_node, partial(task.bind, model), quoted=True)
            levels[-1].append(task)
    r = data["resolution"]
    options = {k: v for k, v in r.items() if not k.startswith("model_limits")}
    make = partial(make_resolver, **options, variables=model.variable_names)
    solver = _located(node["resolution"], make, key="backend")
    settings = {k: r[k] for k in ("engine", "model_limits", "model_limits_gamma")}
    settings.update(data["simulation"], signals=data["signals"], name=data["name"], source=source)
    settings["level_names"] = [lv["name"] for lv in data["levels"]]
    build = partial(make_experiment, model, x0, levels, solver, trajectory=trajectory, **settings)
    experiment = _located(node, build, key="levels", alias=_EXPERIMENT_KEYS)
    outputs = {k: data["outputs"][k] for k in ("figures", "gif", "timing")}
    outputs["figures"] = outputs["figures"] if figures is None else figures
    return replace(experiment, resolved=data, **outputs)
