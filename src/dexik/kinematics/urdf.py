"""Load a hand (or an arm) from a URDF file into a :class:`~dexik.kinematics.chain.Hand`.

The file is read with the standard library's expat parser (``xml.parsers.expat``): a URDF's
kinematics are a handful of ``<link>`` and ``<joint>`` elements, and the PyPI parsers
(``yourdfpy``, ``urchin``) pull in ``trimesh``/``lxml`` and load meshes we never use. Expat also
gives the line of every element, so errors can say ``file:line``. Xacro files must be expanded
first (``xacro model.urdf.xacro > model.urdf``).

Conventions (URDF, https://wiki.ros.org/urdf/XML/joint): joint ``j`` connects its ``parent`` link
to its ``child`` link; the child link's frame is ``T_parent · origin_j · M_j(q_j)`` with
``origin_j = Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll)`` and ``M_j`` a rotation of ``q_j`` about
``axis`` (revolute, continuous) or a translation of ``q_j`` along it (prismatic); the axis
defaults to ``(1, 0, 0)``. In the :class:`Hand` every moving URDF joint becomes a
:class:`~dexik.kinematics.chain.Joint` whose frame is its child link's frame, so a link ``L`` is
located by the nearest moving joint ``k`` above it and a fixed offset ``T_kL``:

- a moving joint whose parent link is ``L`` has ``parent = k`` and origin ``T_kL · origin_j``;
- a fixed joint is folded: its child link gets ``(k, T_kL · origin_j)``;
- a fingertip / contact frame on link ``L`` with offset ``O`` is ``Frame(name, k, T_kL · O)``.

``continuous`` joints are revolute joints without position limits. ``floating`` and ``planar``
joints are refused. Mimic joints (``q_m = multiplier · q_src + offset``) need a linear joint map
that :class:`Hand` does not have: by default they are refused with a :class:`ModelError`
naming the joint; ``mimic="independent"`` loads them as ordinary independent joints (as
Pinocchio's ``buildModelFromUrdf(..., mimic=False)`` does), so a task (e.g. a posture task) has
to keep them consistent if that matters.

The hand base is the frame of the ``root`` link (by default the tree's root link): with
``root`` set to an inner link, only the subtree below it is loaded, seen from that link.
"""

from __future__ import annotations

import logging
import math
import xml.parsers.expat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from dexik.exceptions import ModelError
from dexik.kinematics.chain import Frame, Hand, Joint, JointKind, rpy_transform

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
MimicPolicy = Literal["error", "independent"]
SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
URDF_JOINT_TYPES = (*SUPPORTED_JOINT_TYPES, "floating", "planar")

__all__ = ["SUPPORTED_JOINT_TYPES", "UrdfJoint", "UrdfModel", "load_urdf", "parse_urdf"]


@dataclass
class _Element:
    """A parsed XML element with the line it starts on."""

    tag: str
    attrib: dict[str, str]
    line: int
    children: list[_Element] = field(default_factory=list)

    def find(self, tag: str) -> _Element | None:
        for child in self.children:
            if child.tag == tag:
                return child
        return None


def _read_xml(path: Path) -> _Element:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ModelError(f"URDF file {str(path)!r} does not exist") from None
    except OSError as exc:
        raise ModelError(f"URDF file {str(path)!r} cannot be read: {exc}") from exc
    parser = xml.parsers.expat.ParserCreate()
    stack: list[_Element] = []
    roots: list[_Element] = []

    def start(tag: str, attrib: dict[str, str]) -> None:
        element = _Element(tag, dict(attrib), parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(element)
        stack.append(element)

    def end(tag: str) -> None:
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as exc:
        raise ModelError(f"{path}:{exc.lineno}: not well-formed XML: {exc}") from exc
    if not roots or roots[0].tag != "robot":
        tag = roots[0].tag if roots else None
        raise ModelError(f"{path}: the root element is <{tag}>, a URDF file needs <robot>")
    return roots[0]


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of the file, as written (``mimic``: ``(source, multiplier, offset)``)."""

    name: str
    type: str
    parent: str
    child: str
    origin: FloatArray
    axis: FloatArray
    lower: float
    upper: float
    velocity: float
    mimic: tuple[str, float, float] | None
    line: int


@dataclass(frozen=True)
class UrdfModel:
    """The kinematic tree of a URDF file: link names and joints (document order)."""

    path: Path
    name: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    link_lines: dict[str, int]

    @property
    def root_link(self) -> str:
        """The one link that is no joint's child."""
        children = {j.child for j in self.joints}
        roots = [link for link in self.links if link not in children]
        if len(roots) != 1:
            raise ModelError(
                f"{self.path}: the links form {len(roots)} trees (roots {roots}); "
                "a URDF model must be one tree"
            )
        return roots[0]

    def where(self, line: int) -> str:
        return f"{self.path}:{line}"


def _floats(text: str | None, n: int, default: Sequence[float], where: str) -> FloatArray:
    if text is None:
        return np.array(default, dtype=float)
    parts = text.split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ModelError(f"{where}: {text!r} is not a list of {n} numbers") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ModelError(f"{where}: {text!r} must be {n} finite numbers")
    return np.array(values, dtype=float)


def _float(text: str | None, default: float, where: str) -> float:
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise ModelError(f"{where}: {text!r} is not a number") from None


def _origin(element: _Element | None, where: str) -> FloatArray:
    if element is None:
        return np.eye(4)
    xyz = _floats(element.attrib.get("xyz"), 3, (0.0, 0.0, 0.0), f"{where} <origin xyz>")
    rpy = _floats(element.attrib.get("rpy"), 3, (0.0, 0.0, 0.0), f"{where} <origin rpy>")
    return rpy_transform(xyz.tolist(), rpy.tolist())


def _joint(element: _Element, path: Path) -> UrdfJoint:
    name = element.attrib.get("name")
    where = f"{path}:{element.line}: joint {name!r}"
    if not name:
        raise ModelError(f"{path}:{element.line}: a <joint> has no name")
    kind = element.attrib.get("type")
    if kind not in URDF_JOINT_TYPES:
        raise ModelError(
            f"{where}: unknown joint type {kind!r}; URDF types: {list(URDF_JOINT_TYPES)}"
        )
    if kind not in SUPPORTED_JOINT_TYPES:
        raise ModelError(
            f"{where}: joint type {kind!r} is not supported; supported: {list(SUPPORTED_JOINT_TYPES)}"
        )
    links = []
    for tag in ("parent", "child"):
        sub = element.find(tag)
        link = None if sub is None else sub.attrib.get("link")
        if not link:
            raise ModelError(f"{where}: missing <{tag} link=...>")
        links.append(link)
    origin = _origin(element.find("origin"), where)
    axis_el = element.find("axis")
    axis = _floats(
        None if axis_el is None else axis_el.attrib.get("xyz"),
        3,
        (1.0, 0.0, 0.0),
        f"{where} <axis>",
    )
    if kind != "fixed" and float(np.linalg.norm(axis)) < 1e-12:
        raise ModelError(f"{where}: <axis xyz> must be a non-zero vector, got {axis.tolist()}")
    limit = element.find("limit")
    lower, upper, velocity = -math.inf, math.inf, math.inf
    if limit is not None:
        velocity = _float(limit.attrib.get("velocity"), math.inf, f"{where} <limit velocity>")
    if kind in ("revolute", "prismatic"):
        if limit is None:
            raise ModelError(f"{where}: a {kind} joint needs a <limit lower upper velocity>")
        lower = _float(limit.attrib.get("lower"), 0.0, f"{where} <limit lower>")
        upper = _float(limit.attrib.get("upper"), 0.0, f"{where} <limit upper>")
        if lower > upper:
            raise ModelError(f"{where}: <limit> lower {lower:g} is above upper {upper:g}")
    mimic_el = element.find("mimic")
    mimic = None
    if mimic_el is not None:
        source = mimic_el.attrib.get("joint")
        if not source:
            raise ModelError(f"{where}: <mimic> has no joint attribute")
        mimic = (
            source,
            _float(mimic_el.attrib.get("multiplier"), 1.0, f"{where} <mimic multiplier>"),
            _float(mimic_el.attrib.get("offset"), 0.0, f"{where} <mimic offset>"),
        )
    return UrdfJoint(
        name,
        kind,
        links[0],
        links[1],
        origin,
        axis,
        lower,
        upper,
        velocity,
        mimic,
        element.line,
    )


def parse_urdf(path: str | Path) -> UrdfModel:
    """Read the links and joints of a URDF file (no meshes, no dynamics).

    Raises :class:`ModelError` naming ``file:line`` and the element for a missing file, bad XML,
    an unknown or unsupported joint type, a joint naming an unknown link, a link with two
    parents or a name used twice.
    """
    path = Path(path)
    robot = _read_xml(path)
    links: list[str] = []
    link_lines: dict[str, int] = {}
    joints: list[UrdfJoint] = []
    for element in robot.children:
        if element.tag == "link":
            name = element.attrib.get("name")
            if not name:
                raise ModelError(f"{path}:{element.line}: a <link> has no name")
            if name in link_lines:
                raise ModelError(
                    f"{path}:{element.line}: link name {name!r} is used twice "
                    f"(also at line {link_lines[name]})"
                )
            links.append(name)
            link_lines[name] = element.line
        elif element.tag == "joint":
            joints.append(_joint(element, path))
    if not links:
        raise ModelError(f"{path}: the <robot> has no <link>")
    seen_joint: dict[str, int] = {}
    child_of: dict[str, str] = {}
    for j in joints:
        if j.name in seen_joint:
            raise ModelError(
                f"{path}:{j.line}: joint name {j.name!r} is used twice (also at line {seen_joint[j.name]})"
            )
        seen_joint[j.name] = j.line
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in link_lines:
                raise ModelError(
                    f"{path}:{j.line}: joint {j.name!r} names unknown {role} link {link!r}"
                )
        if j.child in child_of:
            raise ModelError(
                f"{path}:{j.line}: joint {j.name!r}: link {j.child!r} is already the child of "
                f"joint {child_of[j.child]!r}; a link has one parent"
            )
        child_of[j.child] = j.name
    return UrdfModel(
        path, robot.attrib.get("name", path.stem), tuple(links), tuple(joints), link_lines
    )


def _offset(spec: Any, where: str) -> FloatArray:
    """A frame offset: None, a 4x4 transform, or a mapping ``{xyz: [...], rpy: [...]}``."""
    if spec is None:
        return np.eye(4)
    if isinstance(spec, Mapping):
        unknown = [k for k in spec if k not in ("xyz", "rpy")]
        if unknown:
            raise ModelError(f"{where}: unknown offset key {unknown[0]!r}; allowed: ['xyz', 'rpy']")
        xyz = np.asarray(spec.get("xyz", (0.0, 0.0, 0.0)), dtype=float)
        rpy = np.asarray(spec.get("rpy", (0.0, 0.0, 0.0)), dtype=float)
        if xyz.shape != (3,) or rpy.shape != (3,):
            raise ModelError(f"{where}: offset xyz and rpy must be 3-vectors")
        return rpy_transform(xyz.tolist(), rpy.tolist())
    T = np.asarray(spec, dtype=float)
    if T.shape != (4, 4):
        raise ModelError(f"{where}: offset must be a 4x4 transform or {{xyz, rpy}}, got {T.shape}")
    return T


def load_urdf(
    path: str | Path,
    *,
    fingertips: Mapping[str, Mapping[str, Any]] | Sequence[str],
    root: str | None = None,
    mimic: MimicPolicy = "error",
    base: FloatArray | None = None,
    name: str | None = None,
) -> Hand:
    """A :class:`Hand` from a URDF file, with one frame per entry of ``fingertips``.

    ``fingertips`` is a list of link names (each becomes a frame of that name at the link's
    origin) or a mapping ``frame name -> {"link": link, "offset": {"xyz", "rpy"} | 4x4}``
    (contacts attached to a link with an offset). ``root`` is the link whose frame is the hand
    base (default: the tree's root); only joints below it are loaded. ``mimic``: see the
    module docstring. ``base`` is the pose of the root link in the world (default identity).

    The joints of the hand are the moving joints below ``root`` in depth-first order (children
    in document order), so every parent comes before its children.
    """
    model = parse_urdf(path)
    if mimic not in ("error", "independent"):
        raise ModelError(f"mimic={mimic!r} is not allowed; allowed: ['error', 'independent']")
    root_link = model.root_link if root is None else root
    if root_link not in model.link_lines:
        raise ModelError(
            f"{model.path}: unknown root link {root_link!r}; links: {list(model.links)}"
        )
    by_parent: dict[str, list[UrdfJoint]] = {}
    for j in model.joints:
        by_parent.setdefault(j.parent, []).append(j)
    # link -> (moving joint it hangs from (None: base), offset from that joint's frame)
    link_frame: dict[str, tuple[str | None, FloatArray]] = {root_link: (None, np.eye(4))}
    joints: list[Joint] = []
    # depth first over the joints, children in document order: parents come before children
    stack = list(reversed(by_parent.get(root_link, [])))
    while stack:
        j = stack.pop()
        parent_joint, T_link = link_frame[j.parent]
        if j.type == "fixed":
            link_frame[j.child] = (parent_joint, T_link @ j.origin)
        else:
            if j.mimic is not None and mimic == "error":
                raise ModelError(
                    f"{model.where(j.line)}: joint {j.name!r} mimics joint {j.mimic[0]!r} "
                    f"(q = {j.mimic[1]:g} q_src + {j.mimic[2]:g}); dexik hands have no joint "
                    "map: pass mimic='independent' to load it as an independent joint"
                )
            kind: JointKind = "prismatic" if j.type == "prismatic" else "revolute"
            try:
                joints.append(
                    Joint(
                        j.name,
                        kind,
                        parent_joint,
                        T_link @ j.origin,
                        j.axis,
                        lower=j.lower,
                        upper=j.upper,
                        velocity_limit=j.velocity,
                    )
                )
            except ModelError as exc:
                raise ModelError(f"{model.where(j.line)}: {exc}") from exc
            link_frame[j.child] = (j.name, np.eye(4))
        stack.extend(reversed(by_parent.get(j.child, [])))
    if isinstance(fingertips, Mapping):
        specs = list(fingertips.items())
    else:
        if isinstance(fingertips, str):
            raise ModelError(
                f"{model.path}: fingertips must be a list of link names or a mapping, not a string"
            )
        specs = [(link, {"link": link}) for link in fingertips]
    if not specs:
        raise ModelError(f"{model.path}: no fingertips given; name at least one link")
    frames: list[Frame] = []
    for frame_name, spec in specs:
        where = f"{model.path}: fingertip {frame_name!r}"
        if not isinstance(spec, Mapping) or "link" not in spec:
            raise ModelError(
                f"{where}: expected {{link: NAME, offset: {{xyz, rpy}}}}, got {spec!r}"
            )
        unknown_keys = [k for k in spec if k not in ("link", "offset")]
        if unknown_keys:
            raise ModelError(
                f"{where}: unknown key {unknown_keys[0]!r}; allowed: ['link', 'offset']"
            )
        link = str(spec["link"])
        if link not in link_frame:
            if link in model.link_lines:
                raise ModelError(
                    f"{where}: link {link!r} (line {model.link_lines[link]}) is not below the "
                    f"root link {root_link!r}"
                )
            raise ModelError(f"{where}: unknown link {link!r}; links: {list(model.links)}")
        parent_joint, T_link = link_frame[link]
        frames.append(
            Frame(str(frame_name), parent_joint, T_link @ _offset(spec.get("offset"), where))
        )
    logger.debug(
        "loaded %s: %d moving joints, %d frames, root %r",
        model.path,
        len(joints),
        len(frames),
        root_link,
    )
    try:
        return Hand(joints, frames, base=base, name=model.name if name is None else name)
    except ModelError as exc:
        raise ModelError(f"{model.path}: {exc}") from exc
