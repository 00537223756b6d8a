"""Checks of a run's arguments before anything is computed (outputs, events, x0, bound, the time grid, the
memory its history needs, the DOP853 tolerances), and the paper's initial state.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import TwbrsInputError, choice, finite, finite_array, fmt, integer, positive, real
from ..system import System
from .stability import DIVERGENCE_FACTOR, divergence_bound

DEFAULT_OUTPUTS = ("tip_v0", "tip_phi", "tip_v0_rate", "tip_phi_rate")
# Paper Section 4.3: the wing starts at rest with 1e-6 on every modal coordinate.
PAPER_INITIAL_DISPLACEMENT = 1e-6
DIRECTIONS = {"up": 1, "down": -1, "both": 0}
#: Largest share of this machine's physical memory a run may need for its history (the samples are held about
#: three times over while the chunks are joined into a Dataset).
MEMORY_FRACTION = 0.5
#: Whole steps of dt: (t_end − t0)/dt within this relative distance of an integer counts as that integer.
GRID_TOLERANCE = 1e-9
#: Integration methods: fixed-step RK4 (the default) and the adaptive DOP853.
METHODS = ("rk4", "dop853")
#: Default relative tolerance of the adaptive method.
DEFAULT_RTOL = 1e-6
#: Smallest rtol the adaptive method accepts (below it the error estimate is round-off; SciPy raises it to 2.2e-14).
MIN_RTOL = 1e-14
#: Default atol = ATOL_FRACTION · rtol · max|x0|: components below a millionth of the initial amplitude are
#: controlled absolutely (a start at rest, x0 = 0, takes the state scale of divergence_bound instead).
ATOL_FRACTION = 1e-6


def initial_state(system: System, displacement: float = PAPER_INITIAL_DISPLACEMENT) -> np.ndarray:
    """The paper's initial condition: every modal coordinate displaced by ``displacement``, at rest."""
    x0 = np.zeros(system.n_states)
    x0[: system.n_modes] = displacement
    return x0


def _outputs(system: System, outputs: Any) -> tuple[str, ...]:
    """A tuple of output names; a single name is one output (not a sequence of characters)."""
    if isinstance(outputs, str):
        outputs = (outputs,)
    try:
        names = tuple(outputs)
    except TypeError:
        raise TwbrsInputError(
            f"outputs = {outputs!r} is not valid; expected output names, e.g. {DEFAULT_OUTPUTS}"
        ) from None
    if not names:
        raise TwbrsInputError(
            f"outputs = () is empty; give at least one of: {', '.join(system.output_names + system.energy_names)}"
        )
    for n in names:
        if not isinstance(n, str):
            raise TwbrsInputError(
                f"outputs: {n!r} is not an output name; valid values: "
                f"{', '.join(system.output_names + system.energy_names)}"
            )
    system.output_plan(names)  # checks every name
    return names


def _event_list(events: Any) -> list[tuple[str, str]]:
    """Normalise ``events`` to [(output, direction)]: a name, a (name, direction) pair, a dict, or a list of those."""
    if events is None or (isinstance(events, (list, tuple)) and len(events) == 0):
        return []
    if isinstance(events, (str, dict)) or (isinstance(events, tuple) and isinstance(events[0], str)):
        events = [events]
    out = []
    for e in events:
        name: Any
        if isinstance(e, str):
            name, d = e, "both"
        elif isinstance(e, dict):
            name, d = e.get("output"), e.get("direction", "both")
        elif isinstance(e, (tuple, list)) and 1 <= len(e) <= 2:
            name, d = e[0], e[1] if len(e) > 1 else "both"
        else:
            raise TwbrsInputError(f"events: {e!r} is not valid; expected an output name or (output, direction)")
        if not isinstance(name, str):
            raise TwbrsInputError(f"events: output {name!r} is not an output name")
        out.append((name, choice("events direction", d, tuple(DIRECTIONS))))
    return out


def _events(system: System, events: Any) -> tuple[list[str], np.ndarray | None, list[int]]:
    """Event names, their rows of C and direction codes."""
    spec = _event_list(events)
    if not spec:
        return [], None, []
    names = [n for n, _ in spec]
    for n in names:
        if n in system.energy_names:
            raise TwbrsInputError(
                f"events: {n!r} is a modal energy (never negative, quadratic in the state); an event is a zero "
                f"crossing of a linear output: {', '.join(system.output_names)}"
            )
    return names, np.ascontiguousarray(system.output_matrix(tuple(names))), [DIRECTIONS[d] for _, d in spec]


def _x0(system: System, x0: Any) -> np.ndarray:
    x = initial_state(system) if x0 is None else finite_array("x0", x0)
    if x.shape != (system.n_states,):
        raise TwbrsInputError(f"x0 has shape {x.shape}; expected ({system.n_states},)")
    return np.ascontiguousarray(x, dtype=float)


def _bound(system: System, bound: Any, x0: np.ndarray) -> float:
    if bound is None:
        return divergence_bound(system, x0)
    b = real("bound", bound)
    if math.isnan(b) or b <= 0.0:
        raise TwbrsInputError(f"bound = {fmt(bound)} is out of range; valid range: > 0 (inf for none)")
    return b


@dataclass(frozen=True)
class _Plan:
    """Steps of a run: ``n`` whole steps of ``dt`` from the grid step ``start`` (x0 is the state at t0 + start dt),
    then one step of ``last`` s (0: none) to land on t_end."""

    t0: float
    dt: float
    start: int
    n: int
    last: float
    t_end: float = math.nan


def _plan(t_end: Any, dt: Any, t0: Any, start_step: Any) -> _Plan:
    dt = positive("dt", dt, "s")
    t0 = finite("t0", t0)
    start = integer("start_step", start_step, 0)
    t_end = finite("t_end", t_end)
    t_start = t0 + start * dt
    if not t_end > t_start:
        raise TwbrsInputError(f"t_end = {fmt(t_end)} s is out of range; valid range: > {t_start!r} s (the start time)")
    q = (t_end - t_start) / dt
    n = int(round(q))
    if abs(q - n) <= GRID_TOLERANCE * max(1.0, q):
        return _Plan(t0, dt, start, n, 0.0, t_end)
    n = int(math.floor(q))
    rem = t_end - (t0 + (start + n) * dt)
    if rem <= GRID_TOLERANCE * dt:
        return _Plan(t0, dt, start, n, 0.0, t_end)
    return _Plan(t0, dt, start, n, rem, t_end)


def _check_size(system: System, plan: _Plan, every: int, n_out: int, n_events: int, event_state: bool) -> None:
    """Refuse a run whose history would not fit in ``MEMORY_FRACTION`` of this machine's memory."""
    first = -(-plan.start // every) * every  # first kept step ≥ start
    samples = max(0, (plan.start + plan.n - first) // every + 1)
    sample_bytes = 3 * 8 * (n_out + 1)
    span = plan.n * plan.dt + plan.last
    # two crossings per period of the slowest mode, per event output (a response dominated by the first modes,
    # as a flutter or limit-cycle response is; the crossings are not kept in advance, so this is a size to expect)
    crossings = n_events * 2.0 * span * float(np.min(system.modes.omega)) / (2 * math.pi)
    event_bytes = 3 * 8 * (n_out + 4 + (system.n_states if event_state else 0))
    need = samples * sample_bytes + crossings * event_bytes
    limit = MEMORY_FRACTION * _physical_memory()
    if need <= limit:
        return
    fit = max(1, limit - crossings * event_bytes)
    every_fit = int(math.ceil(samples * sample_bytes * every / fit)) if fit > 1 else None
    hint = (
        f"keep fewer samples with every >= {every_fit} (--every {every_fit})"
        if every_fit is not None and crossings * event_bytes < limit
        else "shorten t_end (the expected Poincaré crossings alone do not fit)"
    )
    raise TwbrsInputError(
        f"t_end = {fmt(plan.t_end)} s with dt = {fmt(plan.dt)} s and every = {every} keeps "
        f"{samples:.4g} samples of {n_out} outputs"
        + (f" and up to {crossings:.3g} crossings" if crossings >= 1 else "")
        + f": about {_bytes_text(need)}, more than {MEMORY_FRACTION:.0%} of this machine's memory ({_bytes_text(_physical_memory())}); "
        + hint
    )


def _physical_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 8.0 * 2**30


def _bytes_text(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"  # pragma: no cover


def check_tolerances(rtol: Any, atol: Any, x0: np.ndarray, system: System) -> tuple[float, float]:
    """``rtol`` (default ``DEFAULT_RTOL``; MIN_RTOL <= rtol < 1) and ``atol`` (> 0; default ATOL_FRACTION · rtol ·
    max|x0|, or the state scale of :func:`divergence_bound` for a start at rest) of the adaptive method."""
    rtol = DEFAULT_RTOL if rtol is None else real("rtol", rtol)
    if not (MIN_RTOL <= rtol < 1.0):
        raise TwbrsInputError(
            f"rtol = {fmt(rtol)} is out of range; valid range: {MIN_RTOL:g} <= rtol < 1 (below {MIN_RTOL:g} the error "
            "estimate of a double-precision step is round-off)"
        )
    if atol is None:
        scale = float(np.max(np.abs(x0), initial=0.0))
        if scale == 0.0:
            scale = divergence_bound(system) / DIVERGENCE_FACTOR
        atol = ATOL_FRACTION * rtol * scale
    else:
        atol = real("atol", atol)
        if not (math.isfinite(atol) and atol > 0.0):
            raise TwbrsInputError(f"atol = {fmt(atol)} is out of range; valid range: > 0 and finite (state units)")
    return rtol, float(atol)


def no_every_for_dop853(every: Any) -> None:
    """Refuse ``every`` other than 1 with method="dop853" (it counts RK4 steps; DOP853 outputs on a regular grid)."""
    if not (isinstance(every, int) and not isinstance(every, bool) and every == 1):
        raise TwbrsInputError(
            f"every = {fmt(every)} counts RK4 steps; method='dop853' keeps outputs on a regular grid: give "
            "output_interval (s) instead"
        )
