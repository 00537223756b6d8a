"""Many runs of same-shaped systems at once (:func:`simulate_ensemble`): the members in parallel on rayon,
each with its own output and event rows, RK4 or DOP853.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import _core
from .._checks import TwbrsInputError, choice, fmt, integer
from ..system import System
from .adaptive import _adaptive_settings
from .checks import (
    DEFAULT_OUTPUTS,
    METHODS,
    _bound,
    _check_size,
    _event_list,
    _events,
    _outputs,
    _Plan,
    _plan,
    _x0,
    no_every_for_dop853,
)
from .cost import CHUNK_STEPS
from .result import SimulationResult, _dataset
from .run import _rk4_stats
from .stability import check_time_step, default_time_step, divergence_bound


def simulate_ensemble(
    systems: Sequence[System],
    t_end: float,
    dt: float | None = None,
    x0s: Sequence[np.ndarray] | None = None,
    *,
    method: str = "rk4",
    rtol: float | None = None,
    atol: float | None = None,
    output_interval: float | None = None,
    every: int = 1,
    outputs: Sequence[str] | str = DEFAULT_OUTPUTS,
    events: Any = None,
    bound: float | None = None,
    nonlinear: bool = True,
    threads: int = 0,
    progress: bool = False,
    force: bool = False,
) -> list[SimulationResult]:
    """Many independent runs (different Mach numbers, initial conditions or systems of the same size) in one
    call, spread over ``threads`` cores (0: all) by the Rust core; same arguments as :func:`simulate` (``dt`` is
    checked against every member's stability limit; the default ``bound`` is the largest member's
    :func:`divergence_bound`). With ``progress`` the ensemble runs in chunks of ``CHUNK_STEPS`` steps behind a
    progress bar (the same states and times to the last bit; a member that diverges stops there while the
    others go on). Every member uses its own output and event rows; members must share the state layout.
    ``t_end`` should be a whole number of steps: the ensemble does not shorten its last step.

    ``method="dop853"``: each member adaptive with its own steps (``rtol``, ``atol``, ``output_interval`` and
    ``dt`` as the largest step, as :func:`simulate`; the default atol from each member's x0); a member whose step
    size underflows ends with status "failed" while the others go on."""
    if not systems:
        raise TwbrsInputError("simulate_ensemble: systems is empty")
    method = choice("method", method, METHODS)
    if method == "dop853":
        no_every_for_dop853(every)
        return _ensemble_dop853(
            systems, t_end, dt, x0s, rtol, atol, output_interval, outputs, events, bound, nonlinear, threads, progress
        )
    for name, value in (("rtol", rtol), ("atol", atol), ("output_interval", output_interval)):
        if value is not None:
            raise TwbrsInputError(
                f"{name} = {fmt(value)} is for method='dop853'; method='rk4' takes fixed steps dt (and every)"
            )
    if dt is None:
        dt = min(default_time_step(s) for s in systems)
    plan = _plan(t_end, dt, 0.0, 0)
    dt, n_steps = plan.dt, plan.n + (1 if plan.last > 0.5 * plan.dt else 0)
    if n_steps < 1:
        raise TwbrsInputError(f"t_end = {fmt(t_end)} s gives no step of dt = {fmt(dt)} s; valid range: t_end >= dt")
    every = integer("every", every, 1)
    threads = integer("threads", threads, 0, 1024)
    outputs = _outputs(systems[0], outputs)
    if x0s is not None and len(x0s) != len(systems):
        raise TwbrsInputError(f"x0s has {len(x0s)} states for {len(systems)} systems")
    starts = []
    for i, s in enumerate(systems):
        if s.n_states != systems[0].n_states or [b.name for b in s.layout] != [b.name for b in systems[0].layout]:
            raise TwbrsInputError(
                f"systems[{i}] has {s.n_states} states in blocks {[b.name for b in s.layout]}; the ensemble needs every "
                f"member in the layout of systems[0] ({systems[0].n_states} states)"
            )
        check_time_step(s, dt, force=force)
        starts.append(_x0(s, None if x0s is None else x0s[i]))
    if bound is None:
        bound = max(divergence_bound(s, x) for s, x in zip(systems, starts))
    bound = _bound(systems[0], bound, starts[0])
    rows, event_names, event_rows, event_dirs = _member_rows(
        systems, outputs, events, _Plan(0.0, dt, 0, n_steps, 0.0), every
    )
    chunk = n_steps if not progress else max(every, (CHUNK_STEPS // every) * every)
    pieces: list[list[dict[str, Any]]] = [[] for _ in systems]
    active = list(range(len(systems)))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=n_steps * len(systems), unit="step", unit_scale=True, desc=f"{len(systems)} runs", file=sys.stderr
        )
    done = 0
    try:
        while done < n_steps and active:
            k = min(chunk, n_steps - done)
            runs = _core.integrate_ensemble_prepared(
                [systems[i].prepared for i in active],
                [starts[i] if not pieces[i] else pieces[i][-1]["final_state"] for i in active],
                [rows[i] for i in active],
                0.0,
                dt,
                k,
                every,
                float(bound),
                None if event_rows is None else [event_rows[i] for i in active],
                event_dirs,
                threads,
                False,
                bool(nonlinear),
                done,
            )
            if any(r["status"] == "interrupted" for r in runs):
                raise KeyboardInterrupt("ensemble interrupted")
            for i, r in zip(active, runs):
                pieces[i].append(dict(r))
            if bar is not None:
                bar.update(sum(int(r["steps"]) for r in runs))
            active = [i for i, r in zip(active, runs) if r["status"] == "completed"]
            done += k
    finally:
        if bar is not None:
            bar.close()
    settings = {
        "method": "rk4",
        "dt": dt,
        "every": every,
        "outputs": list(outputs),
        "events": [[n, d] for n, d in _event_list(events)],
        "bound": float(bound),
        "nonlinear": bool(nonlinear),
        "event_state": False,
    }
    results = []
    for s, member_runs in zip(systems, pieces):
        last = member_runs[-1]
        for j, piece in enumerate(member_runs):
            piece["keep_first"] = j == 0
        steps = sum(int(piece["steps"]) for piece in member_runs)
        ds = _dataset(
            s, outputs, member_runs, settings, event_names, False, plan, last["status"], float(last["stop_time"])
        )
        results.append(
            SimulationResult(
                ds,
                last["final_state"],
                last["final_time"],
                last["status"],
                last["stop_time"],
                last["message"],
                steps,
                resume_step=steps,
                t0=0.0,
                settings=settings,
                system=s,
                stats=_rk4_stats(steps, runs),
            )
        )
    return results


def _check_members(systems: Sequence[System], x0s: Sequence[np.ndarray] | None) -> list[np.ndarray]:
    if x0s is not None and len(x0s) != len(systems):
        raise TwbrsInputError(f"x0s has {len(x0s)} states for {len(systems)} systems")
    starts = []
    for i, s in enumerate(systems):
        if s.n_states != systems[0].n_states or [b.name for b in s.layout] != [b.name for b in systems[0].layout]:
            raise TwbrsInputError(
                f"systems[{i}] has {s.n_states} states in blocks {[b.name for b in s.layout]}; the ensemble needs every "
                f"member in the layout of systems[0] ({systems[0].n_states} states)"
            )
        starts.append(_x0(s, None if x0s is None else x0s[i]))
    return starts


def _ensemble_dop853(
    systems: Sequence[System],
    t_end: Any,
    max_step: Any,
    x0s: Sequence[np.ndarray] | None,
    rtol: Any,
    atol: Any,
    output_interval: Any,
    outputs: Any,
    events: Any,
    bound: Any,
    nonlinear: bool,
    threads: Any,
    progress: bool,
) -> list[SimulationResult]:
    threads = integer("threads", threads, 0, 1024)
    outputs = _outputs(systems[0], outputs)
    starts = _check_members(systems, x0s)
    if bound is None:
        bound = max(divergence_bound(s, x) for s, x in zip(systems, starts))
    bound = _bound(systems[0], bound, starts[0])
    if output_interval is None:
        output_interval = min(default_time_step(s) for s in systems)
    member_settings = [
        _adaptive_settings(
            s, t_end, 0.0, x, max_step, rtol, atol, output_interval, outputs, events, bound, nonlinear, False
        )
        for s, x in zip(systems, starts)
    ]
    t_end = float(t_end)
    first = member_settings[0]
    rows, event_names, event_rows, event_dirs = _member_rows(
        systems,
        outputs,
        events,
        _Plan(0.0, first["output_interval"], 0, int(t_end / first["output_interval"]), 0.0, t_end),
        1,
    )
    points: list[dict[str, Any]] = [
        {"t": 0.0, "h": math.nan, "grid_next": 0, "events_after": -math.inf} for _ in systems
    ]
    states = list(starts)
    pieces: list[list[dict[str, Any]]] = [[] for _ in systems]
    active = list(range(len(systems)))
    chunk = CHUNK_STEPS // 8 if progress else None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=t_end * len(systems), unit="s", desc=f"{len(systems)} runs (DOP853)", file=sys.stderr)
    try:
        while active:
            # members of different tolerances' atol share one call only if equal; the default atol differs per x0
            groups: dict[float, list[int]] = {}
            for i in active:
                groups.setdefault(member_settings[i]["atol"], []).append(i)
            still = []
            for atol_i, members in groups.items():
                answers = _core.integrate_ensemble_dop853(
                    [systems[i].prepared for i in members],
                    [states[i] for i in members],
                    [rows[i] for i in members],
                    [float(points[i]["t"]) for i in members],
                    t_end,
                    first["rtol"],
                    atol_i,
                    first["output_interval"],
                    0.0,
                    output_nexts=[int(points[i]["grid_next"]) for i in members],
                    h0s=[float(points[i]["h"]) for i in members],
                    max_step=math.inf if first["max_step"] is None else float(first["max_step"]),
                    max_steps=chunk,
                    bound=float(bound),
                    event_rows=None if event_rows is None else [event_rows[i] for i in members],
                    event_directions=event_dirs,
                    threads=threads,
                    nonlinear=bool(nonlinear),
                    events_afters=[float(points[i]["events_after"]) for i in members],
                )
                runs: list[dict[str, Any]] = [dict(r) for r in answers]
                if any(r["status"] == "interrupted" for r in runs):
                    raise KeyboardInterrupt("ensemble interrupted")
                for i, r in zip(members, runs):
                    pieces[i].append({**r, "keep_first": True})
                    states[i] = np.asarray(r["resume"]["x"])
                    points[i] = {k: v for k, v in r["resume"].items() if k != "x"}
                    if bar is not None:
                        bar.update(
                            float(r["final_time"]) - float(pieces[i][-2]["final_time"] if len(pieces[i]) > 1 else 0.0)
                        )
                    if r["status"] == "paused":
                        still.append(i)
            active = sorted(still)
    finally:
        if bar is not None:
            bar.close()
    results = []
    for i, (s, runs) in enumerate(zip(systems, pieces)):
        last = runs[-1]
        settings = member_settings[i]
        stats = {k: sum(int(q["stats"][k]) for q in runs) for k in ("accepted", "rejected", "evaluations")}
        plan = _Plan(0.0, math.inf if settings["max_step"] is None else float(settings["max_step"]), 0, 0, 0.0, t_end)
        status = str(last["status"])
        ds = _dataset(s, outputs, runs, settings, event_names, False, plan, status, float(last["stop_time"]))
        results.append(
            SimulationResult(
                ds,
                np.asarray(last["final_state"]),
                float(last["final_time"]),
                status,
                float(last["stop_time"]),
                str(last["message"]),
                stats["accepted"],
                resume_state=states[i],
                t0=0.0,
                settings=settings,
                system=s,
                resume_point=points[i],
                stats=stats,
            )
        )
    return results


def _member_rows(
    systems: Sequence[System], outputs: Any, events: Any, plan: _Plan, every: int
) -> tuple[list[np.ndarray], list[str], list[np.ndarray] | None, list[int]]:
    """Each member's output rows and event rows (its own modes), after the memory check of the whole ensemble
    (what the core samples, for every member): (rows, event names, event rows or None, event directions)."""
    _check_size(
        systems[0],
        plan,
        every,
        len(systems[0].output_plan(outputs).linear) * len(systems),
        len(_event_list(events)) * len(systems),
        False,
    )
    rows = [np.ascontiguousarray(s.output_plan(outputs).matrix) for s in systems]
    member_events = [_events(s, events) for s in systems]
    event_rows = None if member_events[0][1] is None else [np.ascontiguousarray(e[1]) for e in member_events]
    return rows, member_events[0][0], event_rows, member_events[0][2]
