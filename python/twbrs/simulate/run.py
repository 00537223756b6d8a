"""One run of a system (:func:`simulate`): fixed-step RK4 through the Rust driver, in chunks that equal the run
in one piece to the last bit, with the exact end time; ``method="dop853"`` goes to :mod:`.adaptive`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._checks import TwbrsInputError, choice, fmt, integer
from ..errors import SimulationInterrupted
from ..system import System
from .adaptive import _simulate_dop853
from .checks import (
    DEFAULT_OUTPUTS,
    METHODS,
    _bound,
    _check_size,
    _event_list,
    _events,
    _outputs,
    _plan,
    _x0,
    no_every_for_dop853,
)
from .cost import CHUNK_SECONDS, LONG_RUN, PROBE_SECONDS, PROBE_STEPS, _bar, _duration_text
from .result import SimulationResult, _dataset
from .stability import check_time_step, default_time_step


def simulate(
    system: System,
    t_end: float,
    dt: float | None = None,
    x0: np.ndarray | None = None,
    *,
    method: str = "rk4",
    rtol: float | None = None,
    atol: float | None = None,
    output_interval: float | None = None,
    t0: float = 0.0,
    start_step: int = 0,
    every: int = 1,
    outputs: Sequence[str] | str = DEFAULT_OUTPUTS,
    events: Any = None,
    bound: float | None = None,
    nonlinear: bool = True,
    progress: bool | str = False,
    event_state: bool = False,
    force: bool = False,
) -> SimulationResult:
    """Integrate ``system`` from ``t0`` to ``t_end`` with RK4 steps ``dt`` (the default), or with the adaptive
    DOP853 to the tolerances ``rtol`` and ``atol``.

    Args:
        system: the state space (``System.from_case``).
        t_end: final time, s (> the start time); reached exactly (RK4: the last step shortened if needed; DOP853:
            the state at t_end from the dense output of the step that crosses it).
        dt: RK4: time step, s, within RK4's stability limit (:func:`check_time_step`); default
            :func:`default_time_step`. DOP853: the largest step, s (SciPy's ``max_step``; default none); the step
            sizes are the controller's, never a fixed dt.
        x0: initial state (n_states,) of real numbers; default :func:`initial_state` (paper §4.3).
        method: "rk4" (fixed steps, the paper's method) or "dop853" (Dormand–Prince 8(5,3), adaptive).
        rtol, atol: DOP853 only: the local error of each step is kept below atol + rtol · |x| in SciPy's RMS norm;
            rtol default ``DEFAULT_RTOL`` (1e-6), ``MIN_RTOL`` (1e-14) <= rtol < 1; atol > 0, default
            ``ATOL_FRACTION`` · rtol · max|x0|.
        output_interval: DOP853 only: outputs at t0 + j · output_interval, s, up to t_end (from the dense output);
            default :func:`default_time_step` (the grid of an RK4 run at the default step with every = 1).
        t0: time origin, s.  start_step: RK4: x0 is the state at t0 + start_step · dt (to continue a run on its own
            time grid, bit for bit: ``resume_state``, ``t0`` and ``resume_step`` of a result; :func:`resume`).
        every: RK4 only: keep every ``every``-th step of the grid t0 + k dt (k a multiple of ``every``).
        outputs: named outputs (``System.output_names``: tip fields and rates, modal coordinates); one name or
            several.
        events: zero crossings to record: an output name, ``("tip_phi", "both")``, or a list of such; direction
            "up", "down" or "both" (the Poincaré section of paper Figs. 16–18 is tip_phi, both).
        bound: stop ("diverged") when any |state| exceeds it; default :func:`divergence_bound`; ``math.inf`` for
            none (the run still stops at a non-finite state).
        nonlinear: include the structural quadratic and cubic forces (when the structure has them).
        progress: False; True: a progress bar (tqdm, stderr); "auto": time a short probe (``PROBE_STEPS`` steps,
            part of the run, about PROBE_SECONDS of it) and, when the run is estimated to take more than ``LONG_RUN`` s, print the number of
            steps and the estimated time on stderr, and show the bar when stderr is a terminal.
        event_state: also keep the whole state at each crossing (``event_state`` on ``event`` × ``state``).
        force: run a ``dt`` past the stability limit anyway (with a TwbrsWarning; RK4).

    The result's ``stats`` counts the accepted and rejected steps and the right-hand-side evaluations.

    Raises:
        TwbrsInputError: bad arguments, an unstable dt, a history too large for memory.
        SimulationInterrupted: Ctrl-C; ``.result`` is the run so far (status "interrupted"; save, then resume).
        IntegrationFailed: DOP853 only: the step size fell below 10 ulp(t) (``message`` names t); ``.result`` is
            the run up to there (status "failed").
    """
    if not isinstance(system, System):
        raise TwbrsInputError(f"system = {system!r} is not a System; build one with twbrs.System.from_case(case, mach)")
    method = choice("method", method, METHODS)
    if method == "dop853":
        no_every_for_dop853(every)
        if not (isinstance(start_step, int) and start_step == 0):
            raise TwbrsInputError(
                f"start_step = {fmt(start_step)} counts RK4 steps; method='dop853' continues a run with resume()"
            )
        return _simulate_dop853(
            system,
            t_end,
            x0,
            t0=t0,
            max_step=dt,
            rtol=rtol,
            atol=atol,
            output_interval=output_interval,
            outputs=outputs,
            events=events,
            bound=bound,
            nonlinear=nonlinear,
            progress=progress,
            event_state=event_state,
        )
    for name, value in (("rtol", rtol), ("atol", atol), ("output_interval", output_interval)):
        if value is not None:
            raise TwbrsInputError(
                f"{name} = {fmt(value)} is for method='dop853'; method='rk4' takes fixed steps dt (and every)"
            )
    if dt is None:
        dt = default_time_step(system)
    plan = _plan(t_end, dt, t0, start_step)
    every = integer("every", every, 1)
    x = _x0(system, x0)
    outputs = _outputs(system, outputs)
    event_names, event_rows, event_dirs = _events(system, events)
    bound = _bound(system, bound, x)
    if progress not in (True, False, "auto"):
        raise TwbrsInputError(f"progress = {progress!r} is not valid; valid values: True, False, 'auto'")
    check_time_step(system, plan.dt, force=force)
    sampled = system.output_plan(outputs)  # the linear outputs the core samples (the energies need more)
    _check_size(system, plan, every, len(sampled.linear), len(event_names), bool(event_state))
    c = np.ascontiguousarray(sampled.matrix)
    prepared = system.prepared
    use_force = bool(nonlinear and system.quadratic is not None)
    settings = {
        "method": "rk4",
        "dt": plan.dt,
        "every": every,
        "outputs": list(outputs),
        "events": [[n, d] for n, d in _event_list(events)],
        "bound": bound,
        "nonlinear": use_force,
        "event_state": bool(event_state),
    }

    def call(state: np.ndarray, step: int, k: int, keep: int) -> dict[str, Any]:
        return dict(
            prepared.integrate(
                c,
                state,
                plan.t0,
                plan.dt,
                k,
                keep,
                float(bound),
                event_rows,
                event_dirs,
                bool(event_state),
                use_force,
                step,
            )
        )

    runs: list[dict[str, Any]] = []  # chunk results; "keep_first": its first sample is new; "short": the shortened step
    step, state, status = plan.start, x, "completed"
    end = plan.start + plan.n
    bar = None
    chunk = plan.n if progress is False else None
    interrupted = False
    try:
        # 1. up to the first multiple of `every` (keeps only the sample there)
        align = min((-step) % every, end - step)
        if align:
            run = call(state, step, align, align if (step + align) % every == 0 else align + 1)
            runs.append({**run, "keep_first": step % every == 0})
            step, state, status = step + int(run["steps"]), run["final_state"], run["status"]
        # 2. whole multiples of `every`; with progress a timed probe first, then chunks of about CHUNK_SECONDS
        probed, probe_steps, probe_time = False, 0, 0.0
        while status == "completed" and end - step >= every:
            todo = ((end - step) // every) * every
            if chunk is None:  # probing: PROBE_STEPS first, then enough for the rest of PROBE_SECONDS
                rate = probe_time / probe_steps if probe_steps else 0.0
                want = PROBE_STEPS if not probe_steps else int((PROBE_SECONDS - probe_time) / max(rate, 1e-9))
                k = min(todo, max(every, -(-max(want, 1) // every) * every))
            else:
                k = min(todo, chunk)
            started = time.perf_counter()
            run = call(state, step, k, every)
            elapsed = time.perf_counter() - started
            runs.append({**run, "keep_first": len(runs) == 0 and step % every == 0})
            step, state, status = step + int(run["steps"]), run["final_state"], run["status"]
            if bar is not None:
                bar.update(int(run["steps"]))
            probe_steps, probe_time = probe_steps + int(run["steps"]), probe_time + elapsed
            if (
                progress is not False
                and not probed
                and (probe_time >= PROBE_SECONDS or status != "completed" or end - step < every)
            ):
                probed = True
                elapsed = probe_time
                per_step = max(probe_time, 1e-9) / max(1, probe_steps)
                chunk = max(every, int(CHUNK_SECONDS / per_step) // every * every)
                estimate = per_step * (end - step)
                long_run = estimate > LONG_RUN
                if progress is True or long_run:
                    if progress == "auto":
                        print(
                            f"twbrs: {plan.n:,} steps of dt = {plan.dt:.4g} s ({system.case.name}, M = {system.mach:.4g}): "
                            f"estimated {_duration_text(estimate + elapsed)} ({per_step * 1e6:.3g} us per step, timed on "
                            f"the first {probe_steps:,}); Ctrl-C stops and keeps what was computed",
                            file=sys.stderr,
                            flush=True,
                        )
                    if progress is True or sys.stderr.isatty():
                        bar = _bar(plan.n, step - plan.start, system)
        # 3. the steps after the last multiple of `every` (no sample)
        if status == "completed" and end > step:
            run = call(state, step, end - step, end - step + 1)
            runs.append({**run, "keep_first": False})
            step, state, status = step + int(run["steps"]), run["final_state"], run["status"]
        # 4. the shortened last step, to land on t_end
        if status == "completed" and plan.last > 0.0:
            t_grid = plan.t0 + step * plan.dt
            run = dict(
                prepared.integrate(
                    c,
                    state,
                    t_grid,
                    plan.last,
                    1,
                    2,
                    float(bound),
                    event_rows,
                    event_dirs,
                    bool(event_state),
                    use_force,
                    0,
                )
            )
            runs.append({**run, "keep_first": False, "short": True})
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    # what was computed, from the chunks alone (an interrupt may land anywhere above)
    grid_runs = [r for r in runs if not r.get("short")]
    grid_step = plan.start + sum(int(r["steps"]) for r in grid_runs)
    grid_state = np.asarray(grid_runs[-1]["final_state"]) if grid_runs else x
    grid_time = plan.t0 + grid_step * plan.dt
    stopped = next((r for r in runs if r["status"] != "completed"), None)
    final_state, final_time = grid_state, grid_time
    if interrupted or (stopped is not None and stopped["status"] == "interrupted"):
        status, stop_time, message = "interrupted", grid_time, "interrupted by the user (Ctrl-C)"
    elif stopped is not None:
        status, stop_time, message = "diverged", float(stopped["stop_time"]), str(stopped["message"])
    else:
        status, message = "completed", ""
        if runs and runs[-1].get("short"):
            final_state, final_time = np.asarray(runs[-1]["final_state"]), float(runs[-1]["final_time"])
        stop_time = final_time
    ds = _dataset(system, outputs, runs, settings, event_names, bool(event_state), plan, status, stop_time)
    steps = sum(int(r["steps"]) for r in runs)
    result = SimulationResult(
        ds,
        final_state,
        final_time,
        status,
        stop_time,
        message,
        steps,
        resume_state=grid_state,
        resume_step=grid_step,
        t0=plan.t0,
        settings=settings,
        system=system,
        stats=_rk4_stats(steps, runs),
    )
    if status == "interrupted":
        raise SimulationInterrupted(result)
    return result


def _rk4_stats(steps: int, runs: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """RK4's counts: every step accepted, four evaluations per step and one per crossing (its dense output; two
    crossings in one step share it, so this is an upper bound there)."""
    crossings = sum(len(r["events"]["time"]) for r in runs)
    return {"accepted": int(steps), "rejected": 0, "evaluations": int(4 * steps + crossings)}
