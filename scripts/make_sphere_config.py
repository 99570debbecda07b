"""Write ``configs/sphere_hqp.yaml``: three spatial fingers with soft-finger contacts on a sphere.

The numbers of that file are computed here so that every fingertip sits exactly on the sphere at
its chart coordinates ``xi = (u, v)`` (``u`` longitude, ``v`` latitude) at the initial joints.

Hand. Finger k is a serial chain of five revolute joints. Its first joint frame is at the finger's
base ``b_k``, turned by the finger's azimuth ``psi_k`` about the palm normal ``z`` (so that its
``x`` axis points away from the palm centre):

======  ================  ======================================================
joint   axis (own frame)  role
======  ================  ======================================================
``s``   ``z``             spread: turns the whole finger about the palm normal
``a``   ``x``             abduction: tilts the finger sideways
``m``   ``-y``            MCP flexion (positive curls towards the palm centre)
``p``   ``-y``            PIP flexion, ``L1`` above ``m``
``d``   ``-y``            DIP flexion, ``L2`` above ``p``
======  ================  ======================================================

The fingertip frame is ``L3`` above ``d``, turned by ``rpy = (pi, 0, pi/2)``: when the distal link
points along the inward normal the fingertip frame is the sphere's Gauss frame ``[c_u, c_v, n]``
and ``theta = 0``; with the initial curls used here the contacts start at ``theta2 = 0`` and
``|theta1| < 0.2``, far from the XYZ-Euler singularity ``theta2 = +-pi/2``.

Placement. With the base at the origin, forward kinematics gives the fingertip position
``t_k(q0)``. The contact point is ``p_k = o + c(u_k, v_k)``, ``c(u, v) = r [cos v cos u,
cos v sin u, sin v]`` (object orientation: identity), and the base is ``b_k = p_k - t_k(q0)`` (a
translation of the whole chain moves the tip by the same vector). The sphere's centre ``o`` is
on the palm axis at the height that puts the lowest finger base on the palm plane ``z = 0``.
``theta: auto`` then closes the contact orientation when the file is loaded.

Why five joints and not four. A soft-finger contact lets only two contact angles vary (``theta1``,
``theta2``: the fingertip rolls about the tangent plane; the twist about the normal is locked).
With one abduction and three parallel flexion joints whose plane contains the sphere's centre, the
flexion axis lies in the tangent plane, so the flexion joints and ``theta`` both turn about it and
nothing separates the sideways motion of the tip from the twist about the normal: the extended
finger Jacobian ``J~_i`` (6 x 6) has rank 5, the object cannot move in all six directions. The
spread joint restores the rank; each extended finger then has 7 columns of rank 6 and a
one-dimensional null space (flex while rolling, the object held still): the grasp is redundant,
which lets a hard joint limit become active while the object pose is still tracked.

Run ``python scripts/make_sphere_config.py`` (``--out PATH`` to write elsewhere, ``--check`` to
compare with the file instead of writing it).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dexik.kinematics.chain import Frame, Hand, Joint, rpy_transform

FloatArray = NDArray[np.float64]

RADIUS = 0.045  # sphere radius (m)
LINKS = (0.06, 0.04, 0.03)  # proximal, middle, distal (m)
TIP_RPY = (math.pi, 0.0, math.pi / 2)
TIP_RPY_TEXT = "[pi, 0.0, pi/2]"
JOINTS = ("s", "a", "m", "p", "d")
AXES: dict[str, tuple[float, float, float]] = {
    "s": (0.0, 0.0, 1.0),
    "a": (1.0, 0.0, 0.0),
    "m": (0.0, -1.0, 0.0),
    "p": (0.0, -1.0, 0.0),
    "d": (0.0, -1.0, 0.0),
}
LIMITS: dict[str, tuple[float, float]] = {  # rad
    "s": (-0.6, 0.6),
    "a": (-0.5, 0.5),
    "m": (-0.5, 1.6),
    "p": (0.0, 1.6),
    "d": (0.0, 1.4),
}
#: hard guard on the soft-finger angle theta2 (XYZ-Euler singularity at +-pi/2)
THETA2_GUARD = 1.2
LATITUDE = 0.2  # contact latitude v (rad), slightly above the equator


@dataclass(frozen=True)
class Finger:
    """One finger: azimuth of its flexion plane (= contact longitude), latitude, initial joints."""

    name: str
    azimuth: float
    latitude: float
    q0: tuple[float, float, float, float, float]  # s, a, m, p, d


FINGERS = (
    Finger("f1", math.radians(90.0), LATITUDE, (0.0, 0.0, 0.2, 1.0, 0.6)),
    Finger("f2", math.radians(210.0), LATITUDE, (0.0, 0.0, 0.2, 1.0, 0.6)),
    # finger 3 starts with its PIP more curled: the motion drives it onto its upper limit 1.6
    Finger("f3", math.radians(330.0), LATITUDE, (0.0, 0.0, 0.2, 1.45, 0.3)),
)

#: the object's motion, as offsets from its initial position: (kind, duration, offset, rotation
#: as (axis, angle) reached at the end of the segment, or None to hold it)
SEGMENTS: tuple[tuple[str, float, tuple[float, float, float], tuple[tuple[float, ...], float]], ...]
SEGMENTS = (
    ("pause", 0.5, (0.0, 0.0, 0.0), ((0.0, 0.0, 1.0), 0.0)),
    ("line", 3.0, (0.02, -0.01, 0.005), ((0.3, 0.3, 1.0), 0.3)),
    ("pause", 1.0, (0.0, 0.0, 0.0), ((0.0, 0.0, 1.0), 0.0)),
    ("line", 3.0, (-0.01, 0.015, -0.005), ((1.0, -0.4, 0.3), 0.35)),
    ("pause", 0.5, (0.0, 0.0, 0.0), ((0.0, 0.0, 1.0), 0.0)),
)


# -- geometry -------------------------------------------------------------------------------------
def joint_origins(
    finger: Finger, base: tuple[float, float, float]
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """``(xyz, rpy)`` of each joint's origin of ``finger`` with its base at ``base``."""
    zero = (0.0, 0.0, 0.0)
    return [
        (base, (0.0, 0.0, finger.azimuth)),
        (zero, zero),
        (zero, zero),
        ((0.0, 0.0, LINKS[0]), zero),
        ((0.0, 0.0, LINKS[1]), zero),
    ]


def finger_hand(finger: Finger, base: tuple[float, float, float]) -> Hand:
    """The finger alone, built as ``dexik.config.build.build_hand`` builds a serial chain."""
    joints = []
    parent: str | None = None
    for key, (xyz, rpy) in zip(JOINTS, joint_origins(finger, base), strict=True):
        name = f"{finger.name}_{key}"
        lo, hi = LIMITS[key]
        joints.append(
            Joint(name, "revolute", parent, rpy_transform(xyz, rpy), np.asarray(AXES[key]), lo, hi)
        )
        parent = name
    tip = Frame(f"{finger.name}_tip", parent, rpy_transform((0.0, 0.0, LINKS[2]), TIP_RPY))
    return Hand(joints, [tip], name=finger.name)


def chart_point(finger: Finger) -> FloatArray:
    """``c(u, v)`` in the object frame (sphere centred at the object origin)."""
    u, v = finger.azimuth, finger.latitude
    return RADIUS * np.array([math.cos(v) * math.cos(u), math.cos(v) * math.sin(u), math.sin(v)])


def fingertip_at_origin(finger: Finger) -> FloatArray:
    """``t(q0)``: the fingertip position with the finger's base at the origin."""
    hand = finger_hand(finger, (0.0, 0.0, 0.0))
    return hand.frame_transform(f"{finger.name}_tip", np.asarray(finger.q0))[:3, 3]


def sphere_center() -> FloatArray:
    """``o = (0, 0, h)`` with ``h`` putting the lowest base on ``z = 0``: ``h = max(t_z - c_z)``."""
    h = max(float(fingertip_at_origin(f)[2] - chart_point(f)[2]) for f in FINGERS)
    return np.array([0.0, 0.0, h])


def finger_base(finger: Finger, center: FloatArray) -> tuple[float, float, float]:
    """``b = p - t(q0)`` with ``p = o + c(u, v)``: the fingertip lands on its contact point."""
    b = center + chart_point(finger) - fingertip_at_origin(finger)
    return (float(b[0]), float(b[1]), float(b[2]))


# -- text -----------------------------------------------------------------------------------------
def _num(x: float) -> str:
    """A number for the file: a multiple of pi/6 as such, otherwise up to 10 decimals."""
    sixths = x / (math.pi / 6)
    k = round(sixths)
    if k != 0 and abs(sixths - k) < 1e-12:
        g = math.gcd(k, 6)
        num, den = k // g, 6 // g
        text = ("-" if num < 0 else "") + ("pi" if abs(num) == 1 else f"{abs(num)}*pi")
        return text if den == 1 else f"{text}/{den}"
    s = f"{x:.10f}".rstrip("0")
    s = s + "0" if s.endswith(".") else s
    return "0.0" if s == "-0.0" else s


def _vec(v: tuple[float, ...] | list[float] | FloatArray) -> str:
    return "[" + ", ".join(_num(float(x)) for x in v) + "]"


def _chains(center: FloatArray) -> list[str]:
    lines = []
    for finger in FINGERS:
        lines += [f"      - name: {finger.name}", "        type: serial", "        joints:"]
        origins = joint_origins(finger, finger_base(finger, center))
        for key, (xyz, rpy) in zip(JOINTS, origins, strict=True):
            lines.append(
                f"          - {{name: {finger.name}_{key}, axis: {_vec(AXES[key])}, "
                f"origin: {{xyz: {_vec(xyz)}, rpy: {_vec(rpy)}}}, limits: {_vec(LIMITS[key])}}}"
            )
        lines.append(
            f"        tip: {{name: {finger.name}_tip, offset: {{xyz: {_vec((0.0, 0.0, LINKS[2]))}, "
            f"rpy: {TIP_RPY_TEXT}}}}}"
        )
    return lines


def _segments(center: FloatArray) -> list[str]:
    lines = []
    for kind, duration, offset, (axis, angle) in SEGMENTS:
        if kind == "pause":
            lines.append(f"    - {{type: pause, duration: {_num(duration)}}}")
            continue
        position = center + np.asarray(offset)
        lines.append(
            f"    - {{type: line, to: {_vec(position)}, duration: {_num(duration)}, law: quintic, "
            f"orientation: {{axis: {_vec(axis)}, angle: {_num(angle)}}}}}"
        )
    return lines


def render() -> str:
    """The whole configuration file as text."""
    center = sphere_center()
    names = [f"{f.name}_{k}" for f in FINGERS for k in JOINTS]
    q0 = [q for f in FINGERS for q in f.q0]
    limits = [
        f"      - {{type: joint_limit, name: limit_{name}, variable: {name}, mode: bound, "
        f"lower: {_num(LIMITS[name[-1]][0])}, upper: {_num(LIMITS[name[-1]][1])}, gamma: 0.5}}"
        for name in names
    ]
    guards = [
        f"      - {{type: joint_limit, name: guard_theta2_{c}, variable: theta2_{c}, mode: bound, "
        f"lower: {_num(-THETA2_GUARD)}, upper: {_num(THETA2_GUARD)}, gamma: 0.5}}"
        for c in ("1", "2", "3")
    ]
    contacts = [
        f"    - {{name: '{f.name[1:]}', finger: {f.name}_tip, surface: ball, type: soft, "
        f"xi: {_vec((f.azimuth, f.latitude))}, theta: auto}}"
        for f in FINGERS
    ]
    q_lines = [f"      {n}: {_num(q)}" for n, q in zip(names, q0, strict=True)]
    return TEMPLATE.format(
        chains="\n".join(_chains(center)),
        center=_vec(center),
        radius=_num(RADIUS),
        contacts="\n".join(contacts),
        q="\n".join(q_lines),
        segments="\n".join(_segments(center)),
        limits="\n".join(limits + guards),
        posture_variables="[" + ", ".join(names) + "]",
        posture_reference="[" + ", ".join(_num(q) for q in q0) + "]",
    )


TEMPLATE = """\
# Three spatial fingers with soft-finger contacts translate and turn a sphere, resolved by a
# hierarchical QP. GENERATED by scripts/make_sphere_config.py: edit the script, not the numbers.
# Each finger base (its first joint's origin xyz) is placed so that the fingertip sits exactly on
# the sphere at its chart coordinates xi = [u (longitude), v (latitude)] at the initial joint
# values; 'theta: auto' closes the contact orientation (theta2 starts at 0 and |theta1| < 0.2,
# far from the XYZ-Euler singularity theta2 = +-pi/2).
#
# Fingers at 120 deg: spread s (about the palm normal), abduction a, flexions m, p, d. A soft
# contact has two contact variables (theta1, theta2), so each extended finger has 5 + 2 = 7
# columns for 6 rows: one self-motion per finger (flex while rolling). Without the spread joint
# (one abduction and three flexions in a plane through the sphere's centre) J~_i is rank 5.
#
# Levels: hard [rate bounds; contact patch (no sliding variables with soft contacts: kept for
# the day a contact becomes a point contact); every joint limit as a velocity damper; a guard
# |theta2| <= 1.2 away from the Euler singularity], then the 6-D object pose, then a posture
# towards the initial joints. During the first motion the PIP joint of finger 3 (f3_p) reaches
# its upper limit 1.6 and stays there for ~3 s, held by the hard level, while the object pose is
# still tracked through the finger's self-motion (without the bound f3_p would reach ~1.7).
name: sphere_hqp
description: Three soft fingers translate and rotate a sphere (spatial), HQP with hard joint limits

system:
  hand:
    name: three_finger_hand
    chains:
{chains}
  object:
    pose: {{position: {center}, orientation: {{axis: [0.0, 0.0, 1.0], angle: 0.0}}}}
    shape: {{type: sphere, radius: {radius}}}
    surfaces:
      ball: {{type: sphere, radius: {radius}, center: [0.0, 0.0, 0.0]}}
  contacts:
{contacts}
  initial:
    q:
{q}

trajectory:
  # translate ~2 cm and turn 0.3 rad (mostly about z), pause, then move back across and turn
  # to 0.35 rad about another axis (orientations are absolute, reached at a segment's end)
  segments:
{segments}

levels:
  - name: hard
    tasks:
      - {{type: rate_bounds, limit: 2.0}}
      - {{type: contact_patch}}
{limits}
  - name: main
    tasks:
      - {{type: object_pose, gain: 30.0}}
  - name: posture
    tasks:
      - type: posture
        variables: {posture_variables}
        reference: {posture_reference}
        gain: 2.0

resolution:
  method: hqp
  backend: default

simulation:
  dt: 0.01
  duration: 8.0
  integrator: euler

signals:
  pip3: {{f3_p: 1.0}}
  th2_1: {{theta2_1: 1.0}}
  th2_2: {{theta2_2: 1.0}}
  th2_3: {{theta2_3: 1.0}}
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write configs/sphere_hqp.yaml")
    root = Path(__file__).resolve().parents[1]
    parser.add_argument("--out", type=Path, default=root / "configs" / "sphere_hqp.yaml")
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        same = args.out.exists() and args.out.read_text() == text
        if not same:
            sys.stderr.write(f"{args.out} differs from what the script generates\n")
        return 0 if same else 1
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
