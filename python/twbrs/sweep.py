"""Parameter sweeps of the flutter solution (e.g. paper Fig. 5: critical Mach number against sweep angle for
several fiber angles), as labelled xarray datasets. Independent points run on local processes, or on the
workers of a Dask distributed cluster (``client=``, across machines)."""

from __future__ import annotations

import itertools
from concurrent.futures import ProcessPoolExecutor
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np
import xarray as xr

from ._checks import TwbrsInputError, integer
from .case import Case
from .flutter import flutter

if TYPE_CHECKING:  # pragma: no cover
    from distributed import Client

_COORD_NAMES = {"structure.fiber_angle": "fiber_angle", "flow.sweep": "sweep"}
_UNITS = {"fiber_angle": "deg", "sweep": "deg"}


def _point(args: tuple[dict, dict]) -> dict[str, Any]:
    data, overrides = args
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cp = flutter(Case.from_dict(data).with_overrides(overrides)).critical
    return cp.as_dict()


def run_points(function: Callable[[Any], Any], jobs: Sequence[Any], workers: int = 1, client: "Client | None" = None) -> list:
    """``[function(job) for job in jobs]``, in this process (``workers`` = 1), on ``workers`` local processes, or
    on the workers of the Dask distributed ``client`` (``function`` and the jobs must pickle). Order is kept."""
    workers = integer("workers", workers, 1, 256)
    if client is not None:
        return client.gather(client.map(function, list(jobs), pure=False))
    if workers == 1:
        return [function(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(function, jobs))


def flutter_sweep(
    case: Case, parameters: Mapping[str, Sequence[Any]], *, workers: int = 1, client: "Client | None" = None
) -> xr.Dataset:
    """Critical points over the grid of ``parameters`` (dotted case keys → values), e.g.
    ``{"structure.fiber_angle": [-45, -90], "flow.sweep": [-30, 0, 30]}``.

    Returns a Dataset with ``kind``, ``mach``, ``speed``, ``frequency`` (rad/s), ``reduced_frequency`` and
    ``below_range`` on one dimension per parameter (named ``fiber_angle``, ``sweep`` or the dotted key).
    ``workers > 1`` spreads the points over local processes; a Dask distributed ``client`` spreads them over its
    cluster instead.
    """
    if not parameters:
        raise TwbrsInputError("flutter_sweep: parameters is empty; give at least one key with values")
    keys = list(parameters)
    values = [list(parameters[k]) for k in keys]
    grid = list(itertools.product(*values))
    jobs = [(case.to_dict(), dict(zip(keys, combo))) for combo in grid]
    results = run_points(_point, jobs, workers, client)
    shape = tuple(len(v) for v in values)
    dims = [_COORD_NAMES.get(k, k) for k in keys]

    def field(name: str, dtype=float) -> np.ndarray:
        return np.array([np.nan if r[name] is None else r[name] for r in results], dtype=dtype).reshape(shape)

    ds = xr.Dataset(
        {
            "kind": (dims, np.array([r["kind"] for r in results]).reshape(shape)),
            "mach": (dims, field("mach"), {"long_name": "critical Mach number"}),
            "speed": (dims, field("speed"), {"units": "m/s"}),
            "frequency": (dims, field("frequency"), {"units": "rad/s"}),
            "reduced_frequency": (dims, field("reduced_frequency")),
            "below_range": (dims, field("below_range", bool)),
        },
        coords={d: (d, np.asarray(v), {"units": _UNITS.get(d, "")}) for d, v in zip(dims, values)},
        attrs={"case": case.name, "model": str(case.resolved_model())},
    )
    return ds
