"""A saved run: loading it with its system (:func:`load_result`), and continuing it bit-identically to a run
in one piece (:func:`resume`).
"""

from __future__ import annotations

import json
from pathlib import Path

from .._checks import TwbrsInputError, finite, fmt
from ..errors import SimulationInterrupted
from ..system import System
from .adaptive import _resume_dop853
from .result import SimulationResult, _continued
from .run import simulate


def load_result(path: str | Path) -> SimulationResult:
    """A run saved by :meth:`SimulationResult.save` (its system rebuilt from the case and Mach number it
    records)."""
    import xarray as xr

    from ..case import Case

    p = Path(path)
    try:
        with xr.open_dataset(p, engine="h5netcdf") as f:
            ds = f.load()
    except (OSError, ValueError) as exc:
        raise TwbrsInputError(f"run file {str(p)!r} cannot be read as netCDF: {exc}") from None
    needed = ("case_json", "settings", "t0", "resume_step", "status", "final_time", "mach")
    missing = [k for k in needed if k not in ds.attrs] + [k for k in ("resume_state", "final_state") if k not in ds]
    if missing:
        raise TwbrsInputError(
            f"run file {str(p)!r} has no {', '.join(missing)}; only files written by twbrs simulate --out (this "
            "version) can be resumed"
        )
    case = Case.from_dict(
        json.loads(ds.attrs["case_json"]),
        source=str(ds.attrs.get("case_source", "")),
        source_text=str(ds.attrs.get("case_toml", "")),
        overrides=json.loads(ds.attrs.get("case_overrides", "{}")),
    )
    system = System.from_case(case, float(ds.attrs["mach"]))
    final, resume_state = ds["final_state"].values, ds["resume_state"].values
    history = ds.drop_vars(["final_state", "resume_state"])
    for k in ("final_time", "t0", "resume_step", "resume_time", "settings", "message", "stats", "resume_point"):
        history.attrs.pop(k, None)
    return SimulationResult(
        history,
        final,
        float(ds.attrs["final_time"]),
        str(ds.attrs["status"]),
        float(ds.attrs.get("stop_time", ds.attrs["final_time"])),
        str(ds.attrs.get("message", "")),
        0,
        resume_state=resume_state,
        resume_step=int(ds.attrs["resume_step"]),
        t0=float(ds.attrs["t0"]),
        settings=json.loads(ds.attrs["settings"]),
        system=system,
        resume_point=json.loads(ds.attrs["resume_point"]) if "resume_point" in ds.attrs else None,
        stats=json.loads(ds.attrs.get("stats", "{}")),
    )


def resume(run: SimulationResult | str | Path, t_end: float, *, progress: bool | str = False) -> SimulationResult:
    """Continue ``run`` (a result, or the path of a file it was saved to) to ``t_end`` (s) with the settings it
    was made with; the history is joined so that the result equals — to the last bit, time coordinate included —
    the run made in one piece to ``t_end``.

    Raises:
        TwbrsInputError: a diverged run, a ``t_end`` not past the run's grid time, or a file that lacks what a
            continuation needs.
        SimulationInterrupted: Ctrl-C; ``.result`` is the joined run so far (resumable again).
    """
    if not isinstance(run, SimulationResult):
        run = load_result(run)
    if run.status in ("diverged", "failed"):
        raise TwbrsInputError(
            f"the run {run.status} at t = {run.stop_time!r} s ({run.message}); a continuation would start from a "
            "diverging state: there is nothing to resume"
        )
    if run.system is None:
        raise TwbrsInputError(
            "run has no system to continue with; load it from its file with twbrs.simulate.load_result"
        )
    s = run.settings
    t_end = finite("t_end", t_end)
    if s.get("method", "rk4") == "dop853":
        return _resume_dop853(run, t_end, progress)
    if not t_end > run.resume_time:
        raise TwbrsInputError(
            f"t_end = {fmt(t_end)} s is out of range for this run; valid range: > {run.resume_time!r} s (the time it "
            "reached on its grid)"
        )
    events = [tuple(e) for e in s["events"]]
    try:
        more = simulate(
            run.system,
            t_end,
            s["dt"],
            run.resume_state,
            t0=run.t0,
            start_step=run.resume_step,
            every=s["every"],
            outputs=tuple(s["outputs"]),
            events=events or None,
            bound=s["bound"],
            nonlinear=s["nonlinear"],
            progress=progress,
            event_state=s["event_state"],
            force=True,  # checked when the run was started
        )
        interrupted = None
    except SimulationInterrupted as exc:
        more, interrupted = exc.result, exc
    result = _continued(run, more)
    if interrupted is not None:
        raise SimulationInterrupted(result) from None
    return result
