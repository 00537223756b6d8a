"""BLAS on one thread around the small dense eigenproblems (threadpoolctl), without scanning the loaded shared
libraries at every call (a ``threadpool_limits`` does, ≈ 2 ms: as much as a quarter of a flutter solution)."""

from __future__ import annotations

import sys
from contextlib import AbstractContextManager
from functools import cache
from typing import Any


@cache
def _controller(scipy_linalg_loaded: bool) -> Any:
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_thread() -> AbstractContextManager[Any]:
    """A context manager that limits every loaded BLAS to one thread. The controller that finds the libraries is
    made once per process, and once more after ``scipy.linalg`` (which loads its own OpenBLAS) is imported."""
    return _controller("scipy.linalg" in sys.modules).limit(limits=1, user_api="blas")
