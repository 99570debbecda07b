"""Write ``configs/allegro_hqp.yaml``: the Allegro right hand holds a sphere with four fingertips.

The hand is example-robot-data's ``allegro_hand_description/urdf/allegro_right_hand.urdf``, read
through ``package://`` (see :func:`dexik.kinematics.urdf.resolve_model_path`). Its fingertip links
``link_{3,7,11,15}.0_tip`` (index, middle, ring, thumb) carry a collision sphere of radius
``RF = 12 mm`` centred at the link origin. This script computes the numbers of the file so that
the initial grasp closes exactly.

Grasp. Unknowns: the 16 joint angles ``q`` and the sphere's centre ``o`` (radius ``RADIUS``,
orientation the identity). Conditions: every fingertip sphere touches the object,
``|c_i(q) - o| = RADIUS + RF`` with ``c_i`` the centre of fingertip i. The contact point is then
on the line of centres, ``p_i = c_i + RF u_i`` with ``u_i = (o - c_i) / |o - c_i|``, at
``o + RADIUS n_i`` with ``n_i = -u_i`` the object's outward normal there, so the object's sphere
and the fingertip's are tangent at ``p_i``. The four conditions leave 15 of the 19 unknowns free;
they are chosen by a least-squares problem (``scipy.optimize.least_squares``, joints kept
``MARGIN`` inside their limits) that also pulls ``q`` towards a relaxed grasp posture
``Q_PREF``, the pad direction ``R_i^T u_i`` (in the fingertip link frame) towards ``PAD_NOMINAL``
(``PAD_ANGLE`` from the link axis towards the palmar side ``+x``), keeps the fingertip spheres
``MIN_TIP_GAP`` apart and every joint origin out of the ball. The touch conditions are then
solved to rounding by Newton steps of minimum norm (Gauss-Newton on 4 equations in 19 unknowns).

Fingertip frames. On link i the contact frame sits at the pad point, offset ``RF d_i`` with
``d_i = R_i^T u_i`` from the link origin (constant: a hard-finger contact keeps its point on the
finger), turned so that its ``z`` axis is the outward object normal ``-d_i``; its ``x`` axis is
the link's flexion axis ``y`` made orthogonal to ``z``. The contact frame ``[t_u, t_v, n]`` of the
sphere then differs from it by a turn about ``z`` only: ``theta: auto`` gives ``theta1 =
theta2 = 0`` at the start, far from the XYZ-Euler singularity ``theta2 = +-pi/2``.

Contacts: hard fingers (``theta1..3`` vary, the contact point is fixed on the object and on the
finger). Each extended finger has 4 joints + 3 angles = 7 columns for 6 rows: one self-motion
per finger, so a hard joint limit can become active while the object is still tracked. There
are no sliding variables, so no contact-patch bound applies (``contact_patch`` would be empty);
the hard level bounds the rolling angle ``theta2`` instead (``|theta2| <= THETA2_GUARD``).

Run ``python scripts/make_allegro_config.py`` (``--out PATH`` to write elsewhere, ``--check``
to compare the numbers with the file, to ``CHECK_TOL``, instead of writing it).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from dexik.kinematics.chain import Hand
from dexik.kinematics.urdf import load_urdf

FloatArray = NDArray[np.float64]

URDF = "package://allegro_hand_description/urdf/allegro_right_hand.urdf"
#: (finger, contact name, fingertip link)
FINGERS = (
    ("index", "index", "link_3.0_tip"),
    ("middle", "middle", "link_7.0_tip"),
    ("ring", "ring", "link_11.0_tip"),
    ("thumb", "thumb", "link_15.0_tip"),
)
RADIUS = 0.045  # sphere radius (m): a 9 cm ball
RF = 0.012  # fingertip sphere radius of the Allegro URDF (m)
PAD_ANGLE = math.radians(45.0)  # nominal pad direction: from the link axis z towards +x
PAD_NOMINAL = np.array([math.sin(PAD_ANGLE), 0.0, math.cos(PAD_ANGLE)])
#: relaxed grasp posture (rad): fingers [abduction, MCP, PIP, DIP] x 3, then the thumb
Q_PREF = np.array([0.0, 0.6, 0.6, 0.5, 0.0, 0.6, 0.6, 0.5, 0.0, 0.6, 0.6, 0.5, 1.0, 0.6, 0.4, 0.6])
O_PREF = np.array([0.11, 0.0, 0.03])  # initial guess of the sphere centre (palm frame, m)
MARGIN = 0.15  # rad: the initial joints stay this far inside their limits
MIN_TIP_GAP = 0.032  # m between fingertip sphere centres (2 RF = 0.024 and some clearance)
#: hard guard on the XYZ-Euler angle theta2 of every contact (singular at +-pi/2)
THETA2_GUARD = 1.2
CHECK_TOL = 1e-9

#: the object's motion, as offsets from its initial position: (kind, duration, offset, rotation
#: reached at the end as (axis, angle), absolute since the initial orientation is the identity)
SEGMENTS: tuple[tuple[str, float, tuple[float, float, float], tuple[tuple[float, ...], float]], ...]
SEGMENTS = (
    ("pause", 0.3, (0.0, 0.0, 0.0), ((0.0, 0.0, 1.0), 0.0)),
    ("line", 2.0, (-0.01, 0.015, -0.015), ((0.3, 1.0, 0.0), 0.3)),
    ("pause", 0.5, (0.0, 0.0, 0.0), ((0.0, 0.0, 1.0), 0.0)),
    ("line", 2.0, (-0.01, -0.015, 0.0), ((1.0, 0.0, 0.5), -0.3)),
    ("pause", 0.3, (0.0, 0.0, 0.0), ((0.0, 0.0, 1.0), 0.0)),
)


@dataclass(frozen=True)
class Grasp:
    """The solved initial grasp."""

    q: FloatArray  # (16,) joint angles, in the hand's joint order
    center: FloatArray  # (3,) sphere centre
    pads: FloatArray  # (4, 3) d_i: unit pad directions in the fingertip link frames
    normals: FloatArray  # (4, 3) n_i: outward object normals at the contacts (base frame)
    touch_residual: float  # max | |c_i - o| - (RADIUS + RF) |


def allegro() -> Hand:
    """The Allegro right hand with one frame at each fingertip link origin (the sphere centre)."""
    return load_urdf(URDF, fingertips=[link for _, _, link in FINGERS], name="allegro_right")


def _tips(hand: Hand, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Centres ``c_i`` (4, 3) and rotations ``R_i`` (4, 3, 3) of the fingertip links."""
    F = hand.forward(q).frame_transforms
    T = np.array([F[link] for _, _, link in FINGERS])
    return T[:, :3, 3], T[:, :3, :3]


def _objective(x: FloatArray, hand: Hand) -> FloatArray:
    """Residuals of the regularized grasp problem (see the module docstring)."""
    q, o = x[:16], x[16:]
    kin = hand.forward(q)
    c, R = _tips(hand, q)
    gap = o - c
    dist = np.linalg.norm(gap, axis=1)
    u = gap / dist[:, None]
    pads = np.einsum("kji,kj->ki", R, u)  # R_i^T u_i
    seps = [
        max(0.0, MIN_TIP_GAP - float(np.linalg.norm(c[i] - c[j])))
        for i in range(4)
        for j in range(i + 1, 4)
    ]
    joints = kin.joint_transforms[:, :3, 3]
    inside = np.maximum(0.0, RADIUS + RF - np.linalg.norm(joints - o, axis=1))
    return np.concatenate(
        [
            100.0 * (dist - (RADIUS + RF)),
            0.05 * (q - Q_PREF),
            0.02 * (pads - PAD_NOMINAL).ravel(),
            10.0 * np.array(seps),
            10.0 * inside,
        ]
    )


def _touch(hand: Hand, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The touch conditions ``|c_i - o| - (RADIUS + RF)`` (4,) and their Jacobian (4, 19)."""
    q, o = x[:16], x[16:]
    kin = hand.forward(q)
    c, _ = _tips(hand, q)
    J6 = hand.frame_jacobians([link for _, _, link in FINGERS], kin)
    gap = c - o
    dist = np.linalg.norm(gap, axis=1)
    u = gap / dist[:, None]
    J = np.zeros((4, 19))
    J[:, :16] = np.einsum("ki,kij->kj", u, J6[:, :3, :])
    J[:, 16:] = -u
    return dist - (RADIUS + RF), J


def solve_grasp(hand: Hand | None = None) -> Grasp:
    """The initial grasp: regularized least squares, then Newton on the touch conditions."""
    hand = allegro() if hand is None else hand
    lo, hi = hand.lower_limits + MARGIN, hand.upper_limits - MARGIN
    x0 = np.concatenate([np.clip(Q_PREF, lo, hi), O_PREF])
    bounds = (np.concatenate([lo, [-1.0] * 3]), np.concatenate([hi, [1.0] * 3]))
    sol = least_squares(
        _objective, x0, args=(hand,), bounds=bounds, xtol=1e-14, ftol=1e-14, gtol=1e-14
    )
    x = sol.x
    for _ in range(20):
        r, J = _touch(hand, x)
        if float(np.abs(r).max()) < 1e-15:
            break
        x = x - np.linalg.lstsq(J, r, rcond=None)[0]
    r, _ = _touch(hand, x)
    q, o = x[:16], x[16:]
    if not (np.all(q >= hand.lower_limits) and np.all(q <= hand.upper_limits)):
        raise RuntimeError(f"the grasp leaves the joint limits: q = {q.tolist()}")
    c, R = _tips(hand, q)
    u = (o - c) / np.linalg.norm(o - c, axis=1)[:, None]
    pads = np.einsum("kji,kj->ki", R, u)
    return Grasp(q, o, pads, -u, float(np.abs(r).max()))


def pad_offset(d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(xyz, rpy)`` of the contact frame on a fingertip link: at ``RF d``, ``z = -d``.

    ``x`` is the link's ``y`` axis (the flexion axis) made orthogonal to ``z``; ``rpy`` in the
    URDF convention ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
    """
    z = -d / np.linalg.norm(d)
    ey = np.array([0.0, 1.0, 0.0])
    x = ey - (ey @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z])
    pitch = -math.asin(max(-1.0, min(1.0, float(R[2, 0]))))
    roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
    yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return RF * d, np.array([roll, pitch, yaw])


def chart(n: FloatArray) -> tuple[float, float]:
    """``(u, v)`` with ``n = [cos v cos u, cos v sin u, sin v]`` (the sphere chart)."""
    return math.atan2(float(n[1]), float(n[0])), math.asin(max(-1.0, min(1.0, float(n[2]))))


# -- text -----------------------------------------------------------------------------------------
def _num(x: float) -> str:
    """A number for the file, with up to 12 decimals."""
    s = f"{x:.12f}".rstrip("0")
    s = s + "0" if s.endswith(".") else s
    return "0.0" if s == "-0.0" else s


def _vec(v: tuple[float, ...] | list[float] | FloatArray) -> str:
    return "[" + ", ".join(_num(float(x)) for x in v) + "]"


def render(grasp: Grasp | None = None) -> str:
    """The whole configuration file as text."""
    hand = allegro()
    g = solve_grasp(hand) if grasp is None else grasp
    names = hand.joint_names
    fingertips = []
    contacts = []
    for (finger, contact, link), d, n in zip(FINGERS, g.pads, g.normals, strict=True):
        xyz, rpy = pad_offset(d)
        fingertips.append(
            f"      - {{name: {finger}_tip, link: {link}, offset: {{xyz: {_vec(xyz)}, "
            f"rpy: {_vec(rpy)}}}}}"
        )
        contacts.append(
            f"    - {{name: {contact}, finger: {finger}_tip, surface: ball, type: hard, "
            f"xi: {_vec(chart(n))}, theta: auto}}"
        )
    limits = [
        f"      - {{type: joint_limit, name: limit_{name}, variable: {name}, mode: bound, "
        f"lower: {_num(lo)}, upper: {_num(hi)}, gamma: 0.5}}"
        for name, lo, hi in zip(names, hand.lower_limits, hand.upper_limits, strict=True)
    ]
    guards = [
        f"      - {{type: joint_limit, name: guard_theta2_{c}, variable: theta2_{c}, mode: bound, "
        f"lower: {_num(-THETA2_GUARD)}, upper: {_num(THETA2_GUARD)}, gamma: 0.5}}"
        for _, c, _ in FINGERS
    ]
    segments = []
    for kind, duration, offset, (axis, angle) in SEGMENTS:
        if kind == "pause":
            segments.append(f"    - {{type: pause, duration: {_num(duration)}}}")
            continue
        segments.append(
            f"    - {{type: line, to: {_vec(g.center + np.asarray(offset))}, "
            f"duration: {_num(duration)}, law: quintic, "
            f"orientation: {{axis: {_vec(axis)}, angle: {_num(angle)}}}}}"
        )
    return TEMPLATE.format(
        urdf=URDF,
        fingertips="\n".join(fingertips),
        center=_vec(g.center),
        radius=_num(RADIUS),
        contacts="\n".join(contacts),
        q="\n".join(f"      {n}: {_num(v)}" for n, v in zip(names, g.q, strict=True)),
        segments="\n".join(segments),
        limits="\n".join(limits + guards),
        posture_variables="[" + ", ".join(names) + "]",
        posture_reference=_vec(g.q),
        touch=f"{g.touch_residual:.1e}",
    )


TEMPLATE = """\
# The Allegro right hand (example-robot-data, read through package://) holds a 9 cm ball with four
# hard-finger fingertip contacts (index, middle, ring, thumb) and translates and turns it under a
# hierarchical QP with hard joint limits.
# GENERATED by scripts/make_allegro_config.py (run: .venv/bin/python scripts/make_allegro_config.py;
# --check compares): edit the script, not the numbers. Run the scenario with
#   .venv/bin/dexik run configs/allegro_hqp.yaml --out runs/allegro
#
# Initial grasp: joint angles and ball centre solved so that every fingertip sphere of the URDF
# (radius 12 mm, centred at link_*_tip) touches the ball (touch residual {touch} m); each contact
# frame sits on the fingertip pad at the touching point, 12 mm from the link origin, its z axis
# along the ball's outward normal, so 'theta: auto' starts at theta1 = theta2 = 0.
# Each extended finger has 4 joints + 3 contact angles for 6 rows: one self-motion per finger.
#
# Levels: hard [rate bounds; every joint limit of the URDF as a velocity damper; a guard
# |theta2| <= 1.2 away from the XYZ-Euler singularity] (hard-finger contacts have no sliding
# variables, so there is no contact-patch bound), then the 6-D object pose, then a posture
# towards the initial joints. This motion keeps every joint off its limits (the closest, the ring
# abduction joint_8.0, stays ~0.15 rad away); larger motions drive the thumb's joint_12.0 or an
# abduction onto its bound, which holds, but a 4-joint finger then cannot follow exactly.
name: allegro_hqp
description: Allegro right hand, four hard fingertips move and turn a ball (spatial), HQP with hard joint limits

system:
  hand:
    name: allegro_right
    urdf: {urdf}
    fingertips:
{fingertips}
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
  # translate 2.3 cm (towards the palm, the thumb side and down) while turning 0.3 rad (17 deg)
  # about an axis near the fingers' flexion axis y, pause, then move 3.4 cm across to the ring side
  # while turning to -0.3 rad about another axis (orientations are absolute, reached at a
  # segment's end; the initial orientation is the identity)
  segments:
{segments}

levels:
  - name: hard
    tasks:
      - {{type: rate_bounds, limit: 2.0}}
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
  duration: 5.1
  integrator: euler

signals:
  thumb_rot: {{joint_12.0: 1.0}}
  th2_index: {{theta2_index: 1.0}}
  th2_middle: {{theta2_middle: 1.0}}
  th2_ring: {{theta2_ring: 1.0}}
  th2_thumb: {{theta2_thumb: 1.0}}
"""

_NUMBER = re.compile(r"-?\d+\.\d+(?:e[-+]?\d+)?")


def same_numbers(a: str, b: str, tol: float = CHECK_TOL) -> bool:
    """True when ``a`` and ``b`` differ only in numbers, by at most ``tol`` each."""
    if _NUMBER.sub("#", a) != _NUMBER.sub("#", b):
        return False
    xa = [float(s) for s in _NUMBER.findall(a)]
    xb = [float(s) for s in _NUMBER.findall(b)]
    return len(xa) == len(xb) and all(abs(p - q) <= tol for p, q in zip(xa, xb, strict=True))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write configs/allegro_hqp.yaml")
    root = Path(__file__).resolve().parents[1]
    parser.add_argument("--out", type=Path, default=root / "configs" / "allegro_hqp.yaml")
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        same = args.out.exists() and same_numbers(args.out.read_text(), text)
        if not same:
            sys.stderr.write(f"{args.out} differs from what the script generates\n")
        return 0 if same else 1
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
