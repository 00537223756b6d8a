"""BLAS on one thread around the small dense eigenproblems (threadpoolctl), without scanning the loaded shared
libraries at every call (a ``threadpool_limits`` does, ≈ 2 ms: as much as a quarter of a flutter solution)."""

from __future__ import annotations

import sys
from contextlib import AbstractContextManager
from functools import lru_cache
from typing import Any


@lru_cache(maxsize=1)
def _controller(n_modules: int) -> Any:
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_thread() -> AbstractContextManager[Any]:
    """A context manager that limits every loaded BLAS to one thread. The controller that finds the libraries is
    kept, and made again whenever modules were imported since it was made (a BLAS comes with an extension module:
    numpy's, scipy's own OpenBLAS with scipy.linalg, scipy.special or scipy.fft, or any other), so in a long run it
    is made a few times at the start and then reused."""
    return _controller(len(sys.modules)).limit(limits=1, user_api="blas")
