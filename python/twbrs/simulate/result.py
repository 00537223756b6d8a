"""The result of a run (:class:`SimulationResult`), its dataset built from the chunks the core returns, the
join of a resumed run onto its start, and the netCDF file.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..system import System
from .checks import _Plan

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr


@dataclass
class SimulationResult:
    """A run: ``dataset`` (time, outputs, events), the final state and time, and how it stopped.

    Attributes:
        dataset: xarray Dataset: one variable per output on ``time`` (s); the events on ``event``
            (``event_time``, ``event_direction``, ``event_output``, and every output at the crossing as
            ``event_<output>``); attributes: case, mach, dt, every, status, the resolved model (JSON) and the
            case content and overrides (``case_json``, ``case_toml``, ``case_overrides``).
        final_state: state at ``final_time``, s (``t_end`` for a completed run).
        status: "completed", "diverged" or "interrupted".  stop_time: time the run stopped, s.  message: why.
        steps: steps taken by this call (a shortened last step counts as one; DOP853: accepted steps).
        resume_state: RK4: the last state on the regular grid t0 + k dt (equal to ``final_state`` unless the last
            step was shortened to land on ``t_end``); ``resume_step``: its k; ``t0``: the grid origin, s. DOP853:
            the state at the start of the step that crossed ``t_end`` (or where the run stopped), from which a
            continuation takes the same steps as the run in one piece; ``resume_point`` holds its time ``t``, the
            step size ``h`` proposed there, the next output grid index ``grid_next`` and ``events_after`` (the
            crossings up to this time are recorded).
        settings: method, dt, every, outputs, events, bound, nonlinear, event_state, and for DOP853 rtol, atol,
            output_interval, max_step (everything :func:`resume` needs besides the system).
        stats: ``accepted`` and ``rejected`` steps and right-hand-side ``evaluations`` of this call (RK4: four per
            step and one per crossing, for its dense output).
        system: the System the run integrated (not saved; a file keeps its case and Mach number instead).
    """

    dataset: xr.Dataset
    final_state: np.ndarray
    final_time: float
    status: str
    stop_time: float
    message: str
    steps: int
    resume_state: np.ndarray | None = None
    resume_step: int = 0
    t0: float = 0.0
    settings: dict[str, Any] = field(default_factory=dict)
    system: System | None = field(default=None, repr=False)
    resume_point: dict[str, Any] | None = None
    stats: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.resume_state is None:
            self.resume_state = self.final_state

    @property
    def diverged(self) -> bool:
        """True when the run stopped because the state left its bound or became non-finite."""
        return self.status == "diverged"

    @property
    def method(self) -> str:
        """The integration method: "rk4" or "dop853"."""
        return str(self.settings.get("method", "rk4"))

    @property
    def resume_time(self) -> float:
        """Time of ``resume_state``, s: t0 + resume_step · dt (DOP853: ``resume_point["t"]``)."""
        if self.resume_point is not None:
            return float(self.resume_point["t"])
        return self.t0 + self.resume_step * float(self.settings.get("dt", 0.0))

    def to_dataset(self) -> xr.Dataset:
        """The dataset with the final and resume states and every attribute :func:`resume` needs."""
        ds = self.dataset.assign(
            final_state=(
                "state",
                np.asarray(self.final_state, float),
                {"long_name": "state at final_time (docs/model.md §2.7)"},
            ),
            resume_state=("state", np.asarray(self.resume_state, float), {"long_name": "state at t0 + resume_step dt"}),
        )
        ds.attrs.update(
            {
                "final_time": float(self.final_time),
                "status": self.status,
                "stop_time": float(self.stop_time),
                "message": self.message,
                "t0": float(self.t0),
                "resume_step": int(self.resume_step),
                "resume_time": float(self.resume_time),
                "settings": json.dumps(self.settings),
                "stats": json.dumps(self.stats),
            }
        )
        if self.resume_point is not None:
            ds.attrs["resume_point"] = json.dumps(self.resume_point)
        return ds

    def save(self, path: str | Path) -> None:
        """Write the run to a netCDF-4 file (replaced atomically: a failed write leaves no half file), with the
        final state, the state to resume from and the case it came from, so that :func:`resume` continues it."""
        write_netcdf(self.to_dataset(), path)


def write_netcdf(ds: xr.Dataset, path: str | Path) -> None:
    """Write ``ds`` to ``path`` (netCDF-4, h5netcdf) through a temporary file in the same folder, renamed over
    ``path`` once complete."""
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        ds.to_netcdf(tmp, engine="h5netcdf")
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def _dataset(
    system: System,
    outputs: tuple[str, ...],
    runs: list[dict],
    settings: dict[str, Any],
    event_names: list[str],
    event_state: bool,
    plan: _Plan,
    status: str,
    stop_time: float,
) -> xr.Dataset:
    import xarray as xr

    sampled = system.output_plan(outputs)  # the core sampled sampled.linear; the energies follow from them
    n_out = len(sampled.linear)
    times, values = [], []
    for r in runs:
        if r.get("short"):
            continue
        s = 0 if r["keep_first"] else 1
        times.append(np.asarray(r["times"])[s:])
        values.append(np.asarray(r["outputs"]).reshape(-1, n_out)[s:])
    t = np.concatenate(times) if times else np.empty(0)
    v = sampled.values(np.concatenate(values) if values else np.empty((0, n_out)))
    data: dict[str, Any] = {
        name: (("time",), v[:, i], {"units": system.output_units(name)}) for i, name in enumerate(outputs)
    }
    ev = [r["events"] for r in runs]
    ev_t = np.concatenate([e["time"] for e in ev]) if ev else np.empty(0)
    ev_w = (np.concatenate([e["which"] for e in ev]) if ev else np.empty(0)).astype(int)
    ev_d = (np.concatenate([e["direction"] for e in ev]) if ev else np.empty(0)).astype(int)
    ev_o = sampled.values(
        np.concatenate([np.asarray(e["outputs"]).reshape(-1, n_out) for e in ev]) if ev else np.empty((0, n_out))
    )
    n_grid_events = sum(len(r["events"]["time"]) for r in runs if not r.get("short"))
    data["event_time"] = (("event",), ev_t, {"units": "s"})
    data["event_direction"] = (("event",), ev_d, {"long_name": "+1 upward, -1 downward crossing"})
    data["event_output"] = (
        ("event",),
        np.array([event_names[i] for i in ev_w] if ev_w.size else [], dtype=object).astype(str),
    )
    for i, name in enumerate(outputs):
        data[f"event_{name}"] = (("event",), ev_o[:, i], {"units": system.output_units(name)})
    if event_state:
        states = (
            np.concatenate([np.asarray(e["state"]).reshape(-1, system.n_states) for e in ev])
            if ev
            else np.empty((0, system.n_states))
        )
        data["event_state"] = (("event", "state"), states, {"long_name": "state at the crossing (docs/model.md §2.7)"})
    attrs = {
        "case": system.case.name,
        "mach": float(system.mach),
        "speed": float(system.speed),
        "method": str(settings.get("method", "rk4")),
        "dt": float(plan.dt),
        "status": status,
        "stop_time": float(stop_time),
        "nonlinear": int(system.quadratic is not None),
        "n_grid_events": int(n_grid_events),
        **system.case.provenance(),
    }
    if "every" in settings:
        attrs["every"] = int(settings["every"])
    for key in ("rtol", "atol", "output_interval", "max_step"):
        if key in settings:
            attrs[key] = math.inf if settings[key] is None else float(settings[key])
    return xr.Dataset(data, coords={"time": ("time", t, {"units": "s"})}, attrs=attrs)


def _continued(run: SimulationResult, more: SimulationResult) -> SimulationResult:
    """``more``, the continuation of ``run`` (its state, status, resume point and statistics, which count the
    continuation only), with the two histories joined."""
    return replace(more, dataset=_join(run.dataset, more.dataset))


def _join(old: xr.Dataset, new: xr.Dataset) -> xr.Dataset:
    """The history of a run followed by that of its continuation: the continuation's first sample (the state it
    started from) and the old run's crossings after its grid time (in a shortened last step) are dropped."""
    import xarray as xr

    keep_events = int(old.attrs.get("n_grid_events", old.sizes.get("event", 0)))
    last = old.time.values[-1] if old.sizes["time"] else -math.inf
    new_t = new.isel(time=new.time.values > last)
    time_vars = [str(k) for k in old.data_vars if old[k].dims == ("time",)]
    event_vars = [str(k) for k in old.data_vars if old[k].dims[:1] == ("event",)]
    data: dict[str, Any] = {}
    for k in time_vars:
        data[k] = (("time",), np.concatenate([old[k].values, new_t[k].values]), dict(old[k].attrs))
    for k in event_vars:
        values = np.concatenate([old[k].values[:keep_events], new[k].values])
        data[k] = (old[k].dims, values, dict(old[k].attrs))
    time = np.concatenate([old.time.values, new_t.time.values])
    attrs = dict(new.attrs)
    attrs["n_grid_events"] = keep_events + int(new.attrs.get("n_grid_events", new.sizes.get("event", 0)))
    return xr.Dataset(data, coords={"time": ("time", time, dict(old.time.attrs))}, attrs=attrs)
