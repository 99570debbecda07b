"""What the benchmark ran on: platform, CPUs, library and backend versions, BLAS."""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import platform
import sys
from collections.abc import Iterator
from importlib import metadata
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

#: distributions whose versions are recorded (the QP backends under their PyPI names)
PACKAGES = (
    "numpy",
    "scipy",
    "qpsolvers",
    "daqp",
    "osqp",
    "proxsuite",
    "clarabel",
    "quadprog",
    "piqp",
    "highspy",
    "matplotlib",
    "dexik",
)


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _blas() -> dict[str, Any]:
    """numpy's BLAS/LAPACK build information (numpy >= 1.25 gives it as a dict), and the
    thread-count environment variables that change BLAS timings."""
    info: dict[str, Any] = {}
    try:
        show: Any = np.show_config
        cfg: Any = show(mode="dicts")
        deps = (cfg or {}).get("Build Dependencies", {})
        for key in ("blas", "lapack"):
            d = deps.get(key, {})
            info[key] = {k: d.get(k) for k in ("name", "version", "openblas configuration")}
    except Exception as exc:  # older numpy: no mode= (not worth failing a benchmark over)
        logger.debug("no BLAS info: %s", exc)
    info["threads_env"] = {
        k: os.environ[k]
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
        if k in os.environ
    }
    return info


def machine_info() -> dict[str, Any]:
    """Platform, Python, CPU count (and affinity), package versions and BLAS information."""
    try:
        affinity: int | None = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    cpu_model = platform.processor() or None
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu_model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "python": sys.version.split()[0],
        "cpu_model": cpu_model,
        "cpu_count": os.cpu_count(),
        "cpu_affinity": affinity,
        "versions": _versions(),
        "blas": _blas(),
    }


# ---------------------------------------------------------------------------------------------
# BLAS threads

_SET_NAMES = (
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
)
_GET_NAMES = (
    "scipy_openblas_get_num_threads64_",
    "scipy_openblas_get_num_threads",
    "openblas_get_num_threads64_",
    "openblas_get_num_threads",
)


def _loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries loaded in this process (numpy's and scipy's wheels each
    bundle one), from ``/proc/self/maps``; empty where that file does not exist."""
    paths: list[str] = []
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            for line in fh:
                path = line.rsplit(None, 1)[-1] if "/" in line else ""
                if "openblas" in os.path.basename(path).lower() and path not in paths:
                    paths.append(path)
    except OSError:
        pass
    return paths


def _symbol(lib: ctypes.CDLL, names: tuple[str, ...]) -> Any:
    for name in names:
        fn = getattr(lib, name, None)
        if fn is not None:
            return fn
    return None


def blas_thread_counts() -> dict[str, int]:
    """Current thread count of every loaded OpenBLAS (by library file name)."""
    out: dict[str, int] = {}
    for path in _loaded_openblas():
        try:
            get = _symbol(ctypes.CDLL(path), _GET_NAMES)
        except OSError:
            continue
        if get is not None:
            get.restype = ctypes.c_int
            out[os.path.basename(path)] = int(get())
    return out


@contextlib.contextmanager
def blas_threads(count: int | None) -> Iterator[dict[str, int]]:
    """Run with every loaded OpenBLAS limited to ``count`` threads (``None``: unchanged), and
    restore the previous counts afterwards. Yields the counts in effect.

    A control loop runs one step at a time on one core; on a shared machine a multithreaded
    BLAS also slows small factorizations badly (measured here: ``pinv`` of 200 x 100 took 12 ms
    with two threads under load, 2.3 ms with one). Best effort: libraries without the OpenBLAS
    symbols are left alone.
    """
    if count is None:
        yield blas_thread_counts()
        return
    previous = blas_thread_counts()
    changed: list[tuple[Any, int]] = []
    for path in _loaded_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        setter = _symbol(lib, _SET_NAMES)
        if setter is None:
            continue
        setter.argtypes = [ctypes.c_int]
        setter(int(count))
        changed.append((setter, previous.get(os.path.basename(path), 0)))
    try:
        yield blas_thread_counts()
    finally:
        for setter, old in changed:
            if old > 0:
                setter(old)
