"""Kinematic trees of revolute and prismatic joints: frame poses and Jacobians (eq. 1).

A :class:`Hand` is a tree of joints rooted at the hand base (fingers may share joints: a palm or an
arm carrying the hand) plus named frames (fingertips) attached to joints. Joint ``k`` has a fixed
``origin`` transform from its parent's frame (the parent joint's frame *after* its motion, or the
hand base) and a unit ``axis`` in its own frame. The motion of a revolute joint is a rotation of
``q_k`` about the axis; of a prismatic joint a translation of ``q_k`` along it.

The Jacobian of a frame with origin ``p`` (eq. 1, base frame, rows ``[linear; angular]``) has, for
every joint ``k`` on the frame's path to the root (zero columns elsewhere),

- revolute:  ``J_P[:, k] = z_k x (p - p_k)``, ``J_O[:, k] = z_k``
- prismatic: ``J_P[:, k] = z_k``,              ``J_O[:, k] = 0``

where ``z_k`` and ``p_k`` are the joint's axis and origin in the base frame.

A planar hand (every revolute axis along z, every prismatic axis and every origin in the xy
plane) is handled by the same code; :meth:`Hand.is_planar` tells, and the grasp keeps the rows
``[vx, vy, wz]`` of the Jacobians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from dexik.exceptions import ModelError

FloatArray = NDArray[np.float64]
JointKind = Literal["revolute", "prismatic"]
JOINT_KINDS = ("revolute", "prismatic")


def translation(x: float, y: float = 0.0, z: float = 0.0) -> FloatArray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rpy_transform(xyz: Sequence[float], rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> FloatArray:
    """Homogeneous transform from a translation and roll-pitch-yaw (URDF: Rz(y) Ry(p) Rx(r))."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    T = np.eye(4)
    T[:3, :3] = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    T[:3, 3] = [float(v) for v in xyz]
    return T


@dataclass(frozen=True)
class Joint:
    """One joint of the tree. ``parent`` is a joint name, or None for the hand base."""

    name: str
    kind: JointKind = "revolute"
    parent: str | None = None
    origin: FloatArray = field(default_factory=lambda: np.eye(4))
    axis: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = -math.inf
    upper: float = math.inf
    velocity_limit: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in JOINT_KINDS:
            raise ModelError(
                f"joint {self.name!r}: type {self.kind!r} is not allowed; allowed: {list(JOINT_KINDS)}"
            )
        origin = np.asarray(self.origin, dtype=float)
        if origin.shape != (4, 4):
            raise ModelError(
                f"joint {self.name!r}: origin must be a 4x4 transform, got {origin.shape}"
            )
        axis = np.asarray(self.axis, dtype=float)
        norm = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
        if axis.shape != (3,) or not math.isfinite(norm) or norm < 1e-12:
            raise ModelError(f"joint {self.name!r}: axis {self.axis!r} must be a non-zero 3-vector")
        if not self.lower <= self.upper:
            raise ModelError(
                f"joint {self.name!r}: lower limit {self.lower} is above upper limit {self.upper}"
            )
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "axis", axis / norm)


@dataclass(frozen=True)
class Frame:
    """A named frame (fingertip) rigidly attached to a joint (or the base when ``parent`` is None)."""

    name: str
    parent: str | None
    offset: FloatArray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        offset = np.asarray(self.offset, dtype=float)
        if offset.shape != (4, 4):
            raise ModelError(
                f"frame {self.name!r}: offset must be a 4x4 transform, got {offset.shape}"
            )
        object.__setattr__(self, "offset", offset)


@dataclass
class HandKinematics:
    """Forward kinematics of a hand at one joint vector: joint and frame transforms (base frame)."""

    q: FloatArray
    joint_transforms: FloatArray  # (n, 4, 4), joint frames after their motion
    frame_transforms: dict[str, FloatArray]


class Hand:
    """A tree of joints with named frames; see the module docstring for the conventions."""

    def __init__(
        self,
        joints: Sequence[Joint],
        frames: Sequence[Frame],
        *,
        base: FloatArray | None = None,
        name: str = "hand",
    ) -> None:
        self.name = name
        self.joints: tuple[Joint, ...] = tuple(joints)
        self.frames: tuple[Frame, ...] = tuple(frames)
        self.base = np.eye(4) if base is None else np.asarray(base, dtype=float)
        index: dict[str, int] = {}
        for k, joint in enumerate(self.joints):
            if joint.name in index:
                raise ModelError(f"hand {name!r}: joint name {joint.name!r} is used twice")
            if joint.parent is not None and joint.parent not in index:
                known = sorted(index)
                raise ModelError(
                    f"hand {name!r}: joint {joint.name!r} has parent {joint.parent!r}, which is not "
                    f"a joint defined before it; defined before it: {known}"
                )
            index[joint.name] = k
        self.joint_index = index
        self.parent_index = np.array(
            [-1 if j.parent is None else index[j.parent] for j in self.joints], dtype=int
        )
        frame_names: set[str] = set()
        for frame in self.frames:
            if frame.name in frame_names:
                raise ModelError(f"hand {name!r}: frame name {frame.name!r} is used twice")
            if frame.parent is not None and frame.parent not in index:
                raise ModelError(
                    f"hand {name!r}: frame {frame.name!r} is attached to unknown joint "
                    f"{frame.parent!r}; joints: {list(index)}"
                )
            frame_names.add(frame.name)
        self.frame_by_name = {f.name: f for f in self.frames}
        # joints on the path from the root to each frame, root first
        self.frame_chain: dict[str, tuple[int, ...]] = {}
        for frame in self.frames:
            chain: list[int] = []
            k = -1 if frame.parent is None else index[frame.parent]
            while k >= 0:
                chain.append(k)
                k = int(self.parent_index[k])
            self.frame_chain[frame.name] = tuple(reversed(chain))
        self._kinds_revolute = np.array([j.kind == "revolute" for j in self.joints], dtype=bool)
        self._axes = np.array([j.axis for j in self.joints]).reshape(-1, 3)
        self._origins = np.array([j.origin for j in self.joints]).reshape(-1, 4, 4)

    # -- sizes and names -------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def lower_limits(self) -> FloatArray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper_limits(self) -> FloatArray:
        return np.array([j.upper for j in self.joints])

    def is_planar(self) -> bool:
        """True when every motion stays in the base xy plane (z axes, in-plane offsets)."""
        ez = np.array([0.0, 0.0, 1.0])
        transforms = [self.base, *(j.origin for j in self.joints), *(f.offset for f in self.frames)]
        for T in transforms:
            if abs(T[2, 3]) > 1e-12 or not np.allclose(T[:3, 2], ez, atol=1e-12):
                return False
        for joint in self.joints:
            if joint.kind == "revolute" and not np.allclose(joint.axis, ez, atol=1e-12):
                return False
            if joint.kind == "prismatic" and abs(joint.axis[2]) > 1e-12:
                return False
        return True

    def check_q(self, q: FloatArray) -> FloatArray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,):
            raise ModelError(
                f"hand {self.name!r}: joint vector has shape {q.shape}, expected ({self.n_joints},)"
            )
        return q

    # -- kinematics ------------------------------------------------------------------------
    def _motion(self, k: int, qk: float) -> FloatArray:
        axis = self._axes[k]
        T = np.eye(4)
        if self._kinds_revolute[k]:
            c, s = math.cos(qk), math.sin(qk)
            x, y, z = axis
            C = 1.0 - c
            T[:3, :3] = [
                [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
            ]
        else:
            T[:3, 3] = qk * axis
        return T

    def forward(self, q: FloatArray) -> HandKinematics:
        """Transforms of every joint frame (after its motion) and every named frame."""
        q = self.check_q(q)
        n = self.n_joints
        Ts = np.empty((n, 4, 4))
        for k in range(n):
            parent = self.parent_index[k]
            T_parent = self.base if parent < 0 else Ts[parent]
            Ts[k] = T_parent @ self._origins[k] @ self._motion(k, float(q[k]))
        frames = {}
        for frame in self.frames:
            T_parent = self.base if frame.parent is None else Ts[self.joint_index[frame.parent]]
            frames[frame.name] = T_parent @ frame.offset
        return HandKinematics(q=q, joint_transforms=Ts, frame_transforms=frames)

    def frame_transform(self, name: str, q: FloatArray) -> FloatArray:
        return self.forward(q).frame_transforms[self._frame(name).name]

    def _frame(self, name: str) -> Frame:
        try:
            return self.frame_by_name[name]
        except KeyError:
            raise ModelError(
                f"hand {self.name!r}: unknown frame {name!r}; frames: {list(self.frame_by_name)}"
            ) from None

    def frame_jacobian(self, name: str, kin: HandKinematics) -> FloatArray:
        """The 6 x n Jacobian (eq. 1) of frame ``name``: rows [linear; angular], base frame."""
        self._frame(name)
        p = kin.frame_transforms[name][:3, 3]
        J = np.zeros((6, self.n_joints))
        for k in self.frame_chain[name]:
            Tk = kin.joint_transforms[k]
            z = Tk[:3, :3] @ self._axes[k]
            if self._kinds_revolute[k]:
                J[:3, k] = np.cross(z, p - Tk[:3, 3])
                J[3:, k] = z
            else:
                J[:3, k] = z
        return J

    def frame_joints(self, name: str) -> tuple[int, ...]:
        """Indices of the joints that move frame ``name`` (root first)."""
        self._frame(name)
        return self.frame_chain[name]


def planar_chain(
    names: Sequence[str],
    lengths: Sequence[float],
    *,
    base: Sequence[float] = (0.0, 0.0),
    base_angle: float = 0.0,
    parent: str | None = None,
    tip: str | None = None,
    kinds: Sequence[JointKind] | None = None,
    limits: Sequence[tuple[float, float]] | None = None,
) -> tuple[list[Joint], list[Frame]]:
    """A planar serial chain: joint k at the end of link k-1, link k of ``lengths[k]`` along x.

    The first joint sits at ``base`` (in the parent's frame: the hand base, or joint ``parent``);
    the tip frame (if named) at the end of the last link, with x along the last link. Revolute
    axes are z; a prismatic joint slides along its frame's x axis.
    """
    if len(names) != len(lengths):
        raise ModelError(
            f"planar chain: {len(names)} joint names but {len(lengths)} link lengths; they must match"
        )
    if kinds is None:
        kinds = ["revolute"] * len(names)
    joints: list[Joint] = []
    origin = rpy_transform((base[0], base[1], 0.0), (0.0, 0.0, base_angle))
    prev = parent
    for k, (name, kind) in enumerate(zip(names, kinds, strict=True)):
        lo, hi = (-math.inf, math.inf) if limits is None else limits[k]
        axis = np.array([0.0, 0.0, 1.0]) if kind == "revolute" else np.array([1.0, 0.0, 0.0])
        joints.append(Joint(name, kind, prev, origin, axis, lower=lo, upper=hi))
        origin = translation(float(lengths[k]))
        prev = name
    frames = [] if tip is None else [Frame(tip, prev, origin)]
    return joints, frames
