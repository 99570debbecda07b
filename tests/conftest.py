"""Test-suite wide markers: ``peers`` on the tests that need the [peers] extra (Pinocchio,
example-robot-data, pink, mink), so that CI can run them on their own after installing it
(``pytest -m peers``). Tests elsewhere carry ``@pytest.mark.peers`` themselves; here are those
recognised by what they use: the Allegro experiment fixture, a Pinocchio cross-check in the
Allegro module, and any test parametrized with the Allegro configuration. ``backends`` on the
modules that exercise every installed QP backend, so that CI runs them again after installing the
[backends] extra (``pytest -m "peers or backends"``).

Below them, the fixtures shared by several files: the case study's closed-loop runs, computed
once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from case_study import bar_clik_run
from dexik.simulate import TimeHistory


def _uses_allegro_config(item: pytest.Item) -> bool:
    callspec = getattr(item, "callspec", None)
    if callspec is None:
        return False
    return any(isinstance(v, (str, Path)) and "allegro" in str(v) for v in callspec.params.values())


#: test modules that loop over (or are parametrized by) every installed QP backend
BACKEND_MODULES = {
    "test_hqp",
    "test_hierarchy_suite",
    "test_bench",
    "test_fault_table",
    "test_fallback",
    "test_properties",
    "test_sweep",
    "test_warm_start",
    "test_cascade_roundoff",
    "test_fused_declined",
    "test_flat_centering",
}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and module.__name__.rsplit(".", 1)[-1] in BACKEND_MODULES:
            item.add_marker(pytest.mark.backends)
        in_allegro = module is not None and module.__name__.endswith("test_allegro")
        fixtures = getattr(item, "fixturenames", ())
        if (
            (in_allegro and ("exp" in fixtures or "pinocchio" in item.name))
            or _uses_allegro_config(item)
            or item.name.startswith("test_package_uri_from_example_robot_data")
        ):
            item.add_marker(pytest.mark.peers)


# ---------------------------------------------------------------------------------------------
# the case study's closed-loop runs (44 s at dt = 10 ms, CLIK pinv / augmented), computed once
# per session and shared by the files that check them (test_case_study_clik, test_case_study_hqp)


@pytest.fixture(scope="session")
def bar_run_without() -> TimeHistory:
    """The main task alone (the paper's dashed lines)."""
    return bar_clik_run(False)


@pytest.fixture(scope="session")
def bar_runs(bar_run_without: TimeHistory) -> dict[str, TimeHistory]:
    """``without`` (main task only), ``with`` (a > b > c, binary activation) and ``continuous``
    (the same with blended projectors, as configs/bar_clik_secondary.yaml)."""
    return {
        "without": bar_run_without,
        "with": bar_clik_run(True),
        "continuous": bar_clik_run(True, activation="continuous"),
    }
