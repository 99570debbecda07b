"""The result of one resolution step, the same for every method (CLIK or HQP)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass
class LevelReport:
    """What one priority level achieved.

    ``residual``: for equality rows, ``||W (J xdot - target)||``; for inequality rows, the norm of
    their violation ``||max(0, lower - J xdot, J xdot - upper)||``; ``active_rows``: indices (within
    the level's stacked inequality rows) of inequalities at a bound; ``relaxed_rows``: indices of
    rows left unmet (violation above the method's tolerance).
    """

    name: str
    residual: float
    equality_residual: float = 0.0
    inequality_violation: float = 0.0
    active_rows: tuple[int, ...] = ()
    relaxed_rows: tuple[int, ...] = ()
    tasks: tuple[str, ...] = ()


@dataclass
class StepResult:
    """Velocity of all variables and how every level fared.

    ``status``: ``"ok"``, ``"relaxed"`` (a level could not be met and was relaxed, reported in
    ``levels``) or ``"failed"``; ``backend``: the method/backend that produced ``velocity``
    (after any fallback); ``fallbacks``: backends tried before it that failed, with the reason.
    Times are in seconds.
    """

    velocity: FloatArray
    levels: list[LevelReport]
    status: str = "ok"
    method: str = ""
    backend: str = ""
    build_time: float = 0.0
    solve_time: float = 0.0
    fallbacks: list[tuple[str, str]] = field(default_factory=list)
    info: dict[str, object] = field(default_factory=dict)
