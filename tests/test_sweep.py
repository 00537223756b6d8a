"""Sweeps of independent points: local processes and a Dask distributed cluster give the same labelled results
as running the points one after another (the runs are deterministic)."""

import numpy as np
import pytest
import xarray as xr

from twbrs import cases
from twbrs.dynamics import bifurcation_sweep
from twbrs.sweep import flutter_sweep, run_points

PAPER = {"model.indicial": "paper"}
GRID = {"structure.fiber_angle": [-75.0, -90.0], "flow.sweep": [0.0, 30.0]}


def _square(x: float) -> float:
    return x * x


def test_run_points_keeps_order_in_processes():
    assert run_points(_square, [3.0, 1.0, 2.0], workers=2) == [9.0, 1.0, 4.0]


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    with distributed.Client(processes=False, n_workers=2, threads_per_worker=1, dashboard_address=None) as c:
        yield c


def test_flutter_sweep_on_dask_equals_local(client):
    case = cases.load("composite-cas", PAPER)
    local = flutter_sweep(case, GRID)
    remote = flutter_sweep(case, GRID, client=client)
    xr.testing.assert_identical(local, remote)
    assert local.kind.sel(fiber_angle=-90.0, sweep=0.0).item() == "divergence"  # paper Table 6: −90° diverges


def test_bifurcation_sweep_on_dask_equals_local(client):
    case = cases.load("composite-cas", PAPER)
    grid = {"flow.sweep": [0.0, 30.0]}
    local = bifurcation_sweep(case, grid, [1.02, 1.04], 3.0, 2e-4, threads=1)
    remote = bifurcation_sweep(case, grid, [1.02, 1.04], 3.0, 2e-4, threads=1, client=client)
    xr.testing.assert_identical(local, remote)
    assert np.all(local.status.values == "completed")
