"""The adaptive Dormand–Prince 8(5,3) runs (``method="dop853"``) through the Rust driver: settings, size check,
a run with outputs on a regular grid, and its continuation.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np

from .. import _core
from .._checks import TwbrsInputError, finite, fmt, positive
from ..errors import IntegrationFailed, SimulationInterrupted
from ..system import System
from .checks import _bound, _check_size, _event_list, _events, _outputs, _Plan, _x0, check_tolerances
from .cost import CHUNK_SECONDS, LONG_RUN, PROBE_SECONDS, PROBE_STEPS_ADAPTIVE, _duration_text
from .result import SimulationResult, _continued, _dataset
from .stability import default_time_step


def _adaptive_settings(
    system: System,
    t_end: Any,
    t0: Any,
    x: np.ndarray,
    max_step: Any,
    rtol: Any,
    atol: Any,
    output_interval: Any,
    outputs: tuple[str, ...],
    events: Any,
    bound: float,
    nonlinear: bool,
    event_state: bool,
) -> dict[str, Any]:
    t0 = finite("t0", t0)
    t_end = finite("t_end", t_end)
    if not t_end > t0:
        raise TwbrsInputError(f"t_end = {fmt(t_end)} s is out of range; valid range: > {t0!r} s (the start time)")
    rtol, atol = check_tolerances(rtol, atol, x, system)
    interval = (
        default_time_step(system) if output_interval is None else positive("output_interval", output_interval, "s")
    )
    return {
        "method": "dop853",
        "dt": None if max_step is None else positive("dt", max_step, "s"),
        "rtol": rtol,
        "atol": atol,
        "output_interval": interval,
        "max_step": None if max_step is None else float(max_step),
        "outputs": list(outputs),
        "events": [[n, d] for n, d in _event_list(events)],
        "bound": float(bound),
        "nonlinear": bool(nonlinear and system.quadratic is not None),
        "event_state": bool(event_state),
    }


def _adaptive_size(system: System, settings: dict, t_start: float, t_end: float, n_events: int) -> None:
    """The size check of :func:`_check_size` for outputs on the grid of ``output_interval``."""
    interval = float(settings["output_interval"])
    n = int(math.floor((t_end - t_start) / interval))
    _check_size(
        system,
        _Plan(t_start, interval, 0, n, 0.0, t_end),
        1,
        len(system.output_plan(tuple(settings["outputs"])).linear),  # what the core samples
        n_events,
        bool(settings["event_state"]),
    )


def _simulate_dop853(
    system: System,
    t_end: Any,
    x0: Any,
    *,
    t0: Any,
    max_step: Any,
    rtol: Any,
    atol: Any,
    output_interval: Any,
    outputs: Any,
    events: Any,
    bound: Any,
    nonlinear: bool,
    progress: bool | str,
    event_state: bool,
) -> SimulationResult:
    x = _x0(system, x0)
    outputs = _outputs(system, outputs)
    event_names, _, _ = _events(system, events)
    bound = _bound(system, bound, x)
    if progress not in (True, False, "auto"):
        raise TwbrsInputError(f"progress = {progress!r} is not valid; valid values: True, False, 'auto'")
    settings = _adaptive_settings(
        system, t_end, t0, x, max_step, rtol, atol, output_interval, outputs, events, bound, nonlinear, event_state
    )
    t0, t_end = float(t0), float(t_end)
    _adaptive_size(system, settings, t0, t_end, len(event_names))
    point = {"t": t0, "h": math.nan, "grid_next": 0, "events_after": -math.inf}
    return _run_dop853(system, settings, t0, t_end, x, point, progress)


def _run_dop853(
    system: System,
    settings: dict[str, Any],
    origin: float,
    t_end: float,
    x: np.ndarray,
    point: dict[str, Any],
    progress: bool | str,
) -> SimulationResult:
    """DOP853 from ``x`` at ``point`` (t, h, grid_next, events_after) to ``t_end``, outputs on the grid of
    ``origin``; with progress in chunks of accepted steps (each chunk continues the previous one's resume point, so
    the run equals the one-piece run to the last bit)."""
    outputs = tuple(settings["outputs"])
    event_names, event_rows, event_dirs = _events(system, [tuple(e) for e in settings["events"]] or None)
    c = np.ascontiguousarray(system.output_plan(outputs).matrix)
    prepared = system.prepared
    t_start = float(point["t"])

    def call(state: np.ndarray, at: dict, max_steps: int | None) -> dict[str, Any]:
        return dict(
            _core.integrate_dop853(
                prepared,
                c,
                state,
                float(at["t"]),
                t_end,
                settings["rtol"],
                settings["atol"],
                settings["output_interval"],
                output_origin=origin,
                output_next=int(at["grid_next"]),
                h0=float(at["h"]),
                max_step=math.inf if settings["max_step"] is None else float(settings["max_step"]),
                max_steps=max_steps,
                bound=float(settings["bound"]),
                event_rows=event_rows,
                event_directions=event_dirs,
                event_state=settings["event_state"],
                nonlinear=settings["nonlinear"],
                events_after=float(at["events_after"]),
            )
        )

    runs: list[dict] = []
    state, at = x, dict(point)
    chunk = None if progress is False else PROBE_STEPS_ADAPTIVE
    probed, probe_time, bar, interrupted = progress is False, 0.0, None, False
    try:
        while True:
            started = time.perf_counter()
            r = call(state, at, chunk)
            elapsed = time.perf_counter() - started
            runs.append({**r, "keep_first": True})
            state, at = np.asarray(r["resume"]["x"]), {k: v for k, v in r["resume"].items() if k != "x"}
            if bar is not None:
                bar.update(min(float(r["final_time"]), t_end) - bar.n)
            if r["status"] != "paused":
                break
            if not probed:
                probe_time += elapsed
                if probe_time < PROBE_SECONDS:
                    chunk = 2 * (chunk or PROBE_STEPS_ADAPTIVE)
                    continue
                probed = True
                done = float(r["final_time"]) - t_start
                steps = sum(int(q["steps"]) for q in runs)
                per_step = probe_time / max(1, steps)
                chunk = max(1, int(CHUNK_SECONDS / per_step))
                estimate = probe_time * (t_end - t_start) / max(done, 1e-300)
                if progress is True or estimate > LONG_RUN:
                    if progress == "auto":
                        print(
                            f"twbrs: DOP853 to t = {t_end:.4g} s (rtol = {settings['rtol']:.3g}; {system.case.name}, M = "
                            f"{system.mach:.4g}): estimated {_duration_text(estimate)} ({per_step * 1e6:.3g} us per step, "
                            f"timed on the first {steps:,}); Ctrl-C stops and keeps what was computed",
                            file=sys.stderr,
                            flush=True,
                        )
                    if progress is True or sys.stderr.isatty():
                        from tqdm import tqdm

                        bar = tqdm(
                            total=t_end - t_start,
                            initial=float(r["final_time"]) - t_start,
                            unit="s",
                            desc=f"{system.case.name} M={system.mach:.4f}",
                            file=sys.stderr,
                        )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    last = runs[-1] if runs else None
    stats = {k: sum(int(q["stats"][k]) for q in runs) for k in ("accepted", "rejected", "evaluations")}
    if last is None:
        final_state, final_time, status, stop_time, message = x, t_start, "interrupted", t_start, ""
    else:
        final_state, final_time = np.asarray(last["final_state"]), float(last["final_time"])
        status, stop_time, message = str(last["status"]), float(last["stop_time"]), str(last["message"])
    if interrupted or status in ("interrupted", "paused"):
        status, message = "interrupted", "interrupted by the user (Ctrl-C)"
        stop_time = final_time
    plan = _Plan(origin, math.inf if settings["max_step"] is None else float(settings["max_step"]), 0, 0, 0.0, t_end)
    ds = _dataset(system, outputs, runs, settings, event_names, bool(settings["event_state"]), plan, status, stop_time)
    result = SimulationResult(
        ds,
        final_state,
        final_time,
        status,
        stop_time,
        message,
        stats["accepted"],
        resume_state=state,
        resume_step=0,
        t0=origin,
        settings=settings,
        system=system,
        resume_point=at,
        stats=stats,
    )
    if status == "interrupted":
        raise SimulationInterrupted(result)
    if status == "failed":
        raise IntegrationFailed(result)
    return result


def _resume_dop853(run: SimulationResult, t_end: float, progress: bool | str) -> SimulationResult:
    if run.resume_point is None:
        raise TwbrsInputError("the DOP853 run has no resume point; only runs of this version can be resumed")
    if not t_end > run.final_time:
        raise TwbrsInputError(
            f"t_end = {fmt(t_end)} s is out of range for this run; valid range: > {run.final_time!r} s (the time it "
            "reached)"
        )
    system = run.system
    assert system is not None
    s = run.settings
    _adaptive_size(system, s, run.final_time, t_end, len(s["events"]))
    try:
        more = _run_dop853(system, s, run.t0, t_end, np.asarray(run.resume_state), dict(run.resume_point), progress)
        interrupted = None
    except (SimulationInterrupted, IntegrationFailed) as exc:
        more, interrupted = exc.result, exc
    result = _continued(run, more)
    if isinstance(interrupted, SimulationInterrupted):
        raise SimulationInterrupted(result) from None
    if isinstance(interrupted, IntegrationFailed):
        raise IntegrationFailed(result) from None
    return result
