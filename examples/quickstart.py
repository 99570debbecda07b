"""Quickstart: a planar two-finger grasp built in Python and stepped in your own loop.

Two 2-link fingers (bases at (-1.5, 0) and (1.5, 0), unit links) hold a disc of radius 0.5
centred at (0, 1) with point contacts (the contact point rolls: xi is a variable, a passive joint
of the extended finger). The object is lifted by 0.2 along a quintic line while a posture task
uses the redundancy; each step is one `dexik.solve_ik` call, integrated by hand.

dexik logs one warning when the experiment is made, and it is true: two frictionless point
contacts cannot hold a disc with the joints locked (the grasp is indeterminate; "hard" contacts
would hold it, but their contact points could not roll, which examples/user_task.py uses).

    python examples/quickstart.py            # DEXIK_EXAMPLE_STEPS=20 shortens it
"""

from __future__ import annotations

import math
import os

import numpy as np

import dexik


def build() -> dexik.Experiment:
    joints_a, tips_a = dexik.planar_chain(["a1", "a2"], [1.0, 1.0], base=(-1.5, 0.0), tip="tip_a")
    joints_b, tips_b = dexik.planar_chain(["b1", "b2"], [1.0, 1.0], base=(1.5, 0.0), tip="tip_b")
    hand = dexik.Hand(joints_a + joints_b, tips_a + tips_b, name="two_fingers")
    disc = dexik.PlanarCircle(0.5, (0.0, 1.0), name="disc")
    contacts = [
        dexik.Contact("a", "tip_a", disc, "point", xi=math.pi),  # theta: closed by close_grasp
        dexik.Contact("b", "tip_b", disc, "point", xi=0.0),
    ]
    q0 = [math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]  # tips at (-0.5, 1) and (0.5, 1)
    model, x0 = dexik.close_grasp(hand, contacts, q0, object_orientation=0.0)
    lift = dexik.Trajectory(
        [dexik.Line((0.0, 0.0), (0.0, 0.2), 2.0, law="quintic")], start=[0.0, 0.0, 0.0]
    )
    levels = {
        "main": [dexik.ObjectPoseTask(lift, gain=50.0)],
        "posture": [dexik.PostureTask(["a2", "b2"], reference=[-1.3, 1.3], gain=1.0)],
    }
    return dexik.make_experiment(
        model, x0, levels, dexik.make_resolver("clik"), trajectory=lift, duration=2.0, dt=0.01
    )


def main(steps: int | None = None) -> dict[str, float]:
    exp = build()
    steps = steps if steps is not None else round(exp.duration / exp.dt)
    x = exp.x0.copy()
    for k in range(steps):
        result = dexik.solve_ik(exp, x, t=k * exp.dt)  # velocity, per-level reports, status
        x = x + exp.dt * result.velocity
    closure = float(np.abs(exp.model.closure_residuals(x)).max())
    print(f"{steps} steps, status {result.status}, closure residual {closure:.2e}")
    return {"closure": closure, "steps": steps, "residual": result.levels[0].residual}


if __name__ == "__main__":
    main(int(os.environ["DEXIK_EXAMPLE_STEPS"]) if "DEXIK_EXAMPLE_STEPS" in os.environ else None)
