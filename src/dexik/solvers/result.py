"""The result of one resolution step, the same for every method (CLIK or HQP)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from dexik._types import FloatArray

if TYPE_CHECKING:
    from dexik.tasks.rows import LevelRows


#: the statuses of a step, from healthy to broken (``final`` marks the last, unintegrated sample)
STATUSES = ("ok", "compromise", "relaxed", "failed")
#: what each status means, in words (the CLI summary)
STATUS_WORDS = {
    "ok": "every level met",
    "compromise": "a lower level yielded to higher ones, as the priorities ask",
    "relaxed": "hard constraints that could not be met",
    "failed": "no answer",
}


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

    ``status`` (:func:`step_status`): ``"ok"`` (every level met), ``"compromise"`` (an equality
    level is met only as far as the higher levels allow), ``"relaxed"`` (inequality rows, hard
    constraints, could not be met) or ``"failed"``; ``backend``: the method/backend that produced ``velocity``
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


class LazyStepResult(StepResult):
    """A :class:`StepResult` of a compiled step whose ``levels`` and ``info`` are built from the
    step's buffer on first access (:meth:`_level_reports`, :meth:`_info`); both may be assigned,
    as on a plain result. The subclass fills the other fields into ``__dict__``."""

    def _level_reports(self) -> list[LevelReport]:
        raise NotImplementedError

    def _info(self) -> dict[str, object]:
        raise NotImplementedError

    @property
    def levels(self) -> list[LevelReport]:
        cached = self.__dict__.get("_levels")
        if cached is None:
            cached = self.__dict__["_levels"] = self._level_reports()
        return cached

    @levels.setter
    def levels(self, value: list[LevelReport]) -> None:
        self.__dict__["_levels"] = value

    @property
    def info(self) -> dict[str, object]:
        cached = self.__dict__.get("_info")
        if cached is None:
            cached = self.__dict__["_info"] = self._info()
        return cached

    @info.setter
    def info(self, value: dict[str, object]) -> None:
        self.__dict__["_info"] = value


def _inequality_positions(level: LevelRows) -> set[int]:
    """Positions of the inequality rows among the level's active rows, stacked in task order
    (the positions ``LevelReport.relaxed_rows`` counts in)."""
    out: set[int] = set()
    row = 0
    for task in level.active_tasks():
        m = int(np.shape(task.J)[0])
        if task.kind != "equality":
            out.update(range(row, row + m))
        row += m
    return out


def step_status(
    reports: Sequence[LevelReport],
    levels: Sequence[LevelRows] | None = None,
    *,
    dropped_hard: bool = False,
) -> str:
    """The status of a step from its level reports (``levels[k]`` the rows of ``reports[k]``).

    - ``relaxed``: an inequality row (a hard constraint: bounds, joint and model limits) is
      among a level's unmet rows, or a solver dropped inequality tasks (``dropped_hard``);
    - ``compromise``: only equality rows are unmet: a lower level conflicts with higher ones and
      is met as far as the priorities allow (the hierarchy at work, not a fault);
    - ``ok``: every row of every level met. (``failed`` is set where a step raises.)
    Without ``levels`` every unmet row counts as an equality row.
    """
    unmet = False
    hard = dropped_hard
    for k, report in enumerate(reports):
        if not report.relaxed_rows:
            continue
        unmet = True
        if not hard and levels is not None and k < len(levels):
            ineq = _inequality_positions(levels[k])
            hard = any(i in ineq for i in report.relaxed_rows)
    if hard:
        return "relaxed"
    return "compromise" if unmet else "ok"
