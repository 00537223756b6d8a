"""Post-critical response of the nonlinear aeroelastic system (paper Section 4.3, Figs. 6–18): response
amplitudes, power spectra, bifurcation diagrams over the Mach ratio from Poincaré sections, and the largest
Lyapunov exponent.

Functions of runs (:class:`~twbrs.simulate.SimulationResult`) or of a case, returning small result objects or
xarray objects labelled by Mach ratio. The analysis choices (window, section, renormalisation) are documented in
docs/dynamics.md.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import xarray as xr
from scipy import signal

from . import _core
from ._checks import TwbrsInputError, choice, finite_array, integer, positive
from .case import Case
from .simulate import DEFAULT_OUTPUTS, OUTPUT_UNITS, SimulationResult, default_time_step, initial_state, simulate_ensemble
from .system import System

if TYPE_CHECKING:  # pragma: no cover
    from distributed import Client

# Response classification thresholds (docs/dynamics.md §5): heuristics, named so that they can be read and changed.
STATIONARY = 0.01  # largest relative change of the amplitude over the last five tenths of a run (steady)
PERIODIC_SPREAD = 1e-3  # largest peak-to-peak of one direction's section values over the amplitude
CHAOTIC_EXPONENT = 0.02  # 1/s; smallest largest-Lyapunov estimate called chaotic (limit cycles: −0.04…0 over 20 s)


def _samples(run: SimulationResult | xr.Dataset, output: str, last: float) -> tuple[np.ndarray, float]:
    """The last fraction ``last`` of the samples of ``output`` and their sampling interval (s)."""
    ds = run.dataset if isinstance(run, SimulationResult) else run
    output = choice("output", output, tuple(k for k in ds.data_vars if ds[k].dims == ("time",)))
    if not 0.0 < last <= 1.0:
        raise TwbrsInputError(f"last = {last!r} is not a fraction of the run; valid range: 0 < last <= 1")
    t = ds.time.values
    if t.size < 2:
        raise TwbrsInputError(f"the run has {t.size} sample(s); need at least 2")
    keep = t >= t[-1] - last * (t[-1] - t[0]) - 1e-12 * abs(t[-1])
    return np.asarray(ds[output].values[keep], dtype=float), float(np.median(np.diff(t)))


def response_amplitude(run: SimulationResult | xr.Dataset, output: str = "tip_v0", last: float = 0.2) -> float:
    """Half the peak-to-peak value of ``output`` over the last fraction ``last`` of the run (units of the output:
    m for tip_v0, rad for tip_phi) — the limit-cycle amplitude once the transient has died out."""
    v, _ = _samples(run, output, last)
    return 0.5 * float(np.ptp(v))


def power_spectrum(
    run: SimulationResult | xr.Dataset, output: str = "tip_v0", last: float = 0.5, segments: int = 4
) -> xr.DataArray:
    """One-sided power spectral density of ``output`` over the last fraction ``last`` of the run (paper Figs.
    7–15), by Welch's method (scipy.signal.welch: Hann window, segments of 1/``segments`` of the samples
    overlapping by half, mean removed).

    Returns a DataArray over ``frequency`` (Hz) in (output units)²/Hz, with the attribute
    ``dominant_frequency`` (Hz): the highest peak, refined by a parabola through the logarithms of the three
    bins around it (resolution well below the bin width for a clean line).
    """
    segments = integer("segments", segments, 1, 10_000)
    v, h = _samples(run, output, last)
    nperseg = v.size // segments
    if nperseg < 8:
        raise TwbrsInputError(f"segments = {segments} leaves {nperseg} samples per segment; need at least 8")
    f, p = signal.welch(v, fs=1.0 / h, window="hann", nperseg=nperseg, detrend="constant", scaling="density")
    k = int(np.argmax(p[1:])) + 1
    peak = float(f[k])
    if 1 <= k < f.size - 1 and np.all(p[k - 1 : k + 2] > 0):
        a, b, c = np.log(p[k - 1 : k + 2])
        denom = a - 2 * b + c
        if denom < 0:
            peak += 0.5 * (a - c) / denom * (f[1] - f[0])
    ds = run.dataset if isinstance(run, SimulationResult) else run
    units = ds[output].attrs.get("units", "1")
    return xr.DataArray(
        p,
        coords={"frequency": ("frequency", f, {"units": "Hz"})},
        dims="frequency",
        name=f"psd_{output}",
        attrs={"units": f"({units})^2/Hz", "dominant_frequency": peak, "output": output, "last": last},
    )


def bifurcation(
    case: Case,
    mach_ratios: Sequence[float],
    t_end: float,
    dt: float | None = None,
    *,
    transient: float = 0.5,
    output: str = "tip_v0",
    section: str = "tip_phi",
    x0: np.ndarray | None = None,
    threads: int = 0,
    lyapunov: float | None = None,
    progress: bool = False,
) -> xr.Dataset:
    """Bifurcation diagram over the Mach ratio M / M_cr (paper Figs. 7–18): one nonlinear run per ratio (in
    parallel), from the paper's initial condition unless ``x0`` is given, and the values of ``output`` where
    ``section`` crosses zero in either direction after the transient (a single value per direction: a periodic
    limit cycle; a finite set: quasi-periodic or multi-periodic; a cloud: chaos).

    Args:
        case: the wing; its linear critical point M_cr comes from :func:`twbrs.flutter`.
        mach_ratios: M / M_cr for each run (each M within the case's aerodynamic range).
        t_end: run length, s.
        dt: RK4 step, s; default the smallest :func:`~twbrs.simulate.default_time_step` of the runs.
        transient: fraction of the run discarded before collecting crossings and spectra (0 ≤ transient < 1).
        output, section: the sampled output and the one whose zero crossings define the section.
        x0: initial state for every run (n_states,), e.g. a saved limit cycle to continue from.
        threads: cores for the ensemble (0: all).
        lyapunov: when given, the length (s) of a :func:`largest_lyapunov` run from each final state (its first
            quarter as transient), which splits aperiodic responses into quasi-periodic and chaotic.
        progress: show progress bars (tqdm) for the runs and the exponents.

    Returns:
        Dataset on ``mach_ratio`` (coordinate ``mach`` alongside) and ``crossing``: ``poincare_<output>`` and
        ``poincare_direction`` (+1/−1; NaN-padded), ``amplitude_<output>`` and ``amplitude_<section>`` (half
        peak-to-peak over the last 20 %), ``frequency`` (dominant, Hz, after the transient), ``status``,
        ``stop_time`` (s), ``final_state`` (to continue a run), ``response`` (:func:`classify_response`) and
        ``lyapunov_exponent`` (1/s, NaN unless ``lyapunov``); attributes ``critical_mach``, ``nonlinear`` (0
        when the structure model has no nonlinear forces, e.g. bending-torsion, so nothing bounds the growth),
        ``critical_kind``, ``critical_frequency`` (rad/s), ``transient``, ``dt``, ``t_end``.
    """
    from .flutter import flutter

    ratios = finite_array("mach_ratios", mach_ratios).ravel()
    if ratios.size == 0:
        raise TwbrsInputError("mach_ratios is empty")
    if np.any(ratios <= 0):
        raise TwbrsInputError(f"mach_ratios = {ratios.tolist()} must all be > 0")
    t_end = positive("t_end", t_end, "s")
    if not 0.0 <= transient < 1.0:
        raise TwbrsInputError(f"transient = {transient!r} is not a fraction of the run; valid range: 0 <= transient < 1")
    names = tuple(DEFAULT_OUTPUTS)
    output = choice("output", output, names)
    section = choice("section", section, names)
    cp = flutter(case).critical
    if cp.kind == "none":
        raise TwbrsInputError(f"case {case.name!r} has no critical point in its Mach range; no Mach ratio to scale")
    systems = []
    for i, r in enumerate(ratios):
        try:
            systems.append(System.from_case(case, float(r) * cp.mach))
        except TwbrsInputError as exc:
            raise TwbrsInputError(f"mach_ratios[{i}] = {r:g} gives M = {r * cp.mach:.6g} (M_cr = {cp.mach:.6g}): {exc}") from exc
    dt = min(default_time_step(s) for s in systems) if dt is None else positive("dt", dt, "s")
    every = max(1, int(round(1e-3 / dt)))  # outputs at about 1 kHz: many samples per period of the first modes
    x0s = None if x0 is None else [x0] * len(systems)
    runs = simulate_ensemble(systems, t_end, dt, x0s, every=every, events=(section, "both"), threads=threads, progress=progress)
    t_cut = transient * t_end
    points, directions = [], []
    for r in runs:
        ds = r.dataset
        after = ds.event_time.values >= t_cut
        points.append(ds[f"event_{output}"].values[after])
        directions.append(ds.event_direction.values[after])
    width = max((p.size for p in points), default=0)
    pad = lambda rows: np.array([np.pad(np.asarray(x, float), (0, width - x.size), constant_values=np.nan) for x in rows])
    last = 1.0 - transient
    amp_out = [response_amplitude(r, output, min(0.2, last)) for r in runs]
    amp_sec = [response_amplitude(r, section, min(0.2, last)) for r in runs]
    freq = [dominant_frequency(r, output, last) for r in runs]
    exponents = np.full(len(runs), np.nan)
    if lyapunov is not None:
        lyapunov = positive("lyapunov", lyapunov, "s")
        for i, (s, r) in enumerate(zip(systems, runs)):
            if r.status == "completed":
                res = largest_lyapunov(s, lyapunov, dt, r.final_state, transient=lyapunov / 4, progress=progress)
                exponents[i] = res.exponent if res.status == "completed" else math.nan
    response = [
        classify_response(r, p[d == 1], None if math.isnan(e) else float(e), output)
        for r, p, d, e in zip(runs, points, directions, exponents)
    ]
    unit = OUTPUT_UNITS
    ratio, section_dims = ("mach_ratio",), ("mach_ratio", "crossing")
    section_values = pad(points).reshape(len(runs), width)
    section_directions = pad(directions).reshape(len(runs), width)
    return xr.Dataset(
        {
            f"poincare_{output}": (section_dims, section_values, {"units": unit[output], "long_name": f"{output} where {section} = 0"}),
            "poincare_direction": (section_dims, section_directions, {"long_name": f"+1 {section} rising, -1 falling"}),
            f"amplitude_{output}": (ratio, np.array(amp_out), {"units": unit[output]}),
            f"amplitude_{section}": (ratio, np.array(amp_sec), {"units": unit[section]}),
            "frequency": (ratio, np.array(freq), {"units": "Hz", "long_name": f"dominant frequency of {output}"}),
            "status": (ratio, np.array([r.status for r in runs], dtype=str)),
            "stop_time": (ratio, np.array([r.stop_time for r in runs]), {"units": "s"}),
            "final_state": (("mach_ratio", "state"), np.array([r.final_state for r in runs])),
            "response": (ratio, np.array(response, dtype=str), {"long_name": "classify_response (docs/dynamics.md §5)"}),
            "lyapunov_exponent": (ratio, exponents, {"units": "1/s"}),
        },
        coords={"mach_ratio": ratios, "mach": ("mach_ratio", ratios * cp.mach)},
        attrs={
            "case": case.name,
            "critical_mach": cp.mach,
            "critical_kind": cp.kind,
            "critical_frequency": cp.frequency,
            "transient": transient,
            "dt": dt,
            "t_end": t_end,
            "output": output,
            "section": section,
            "nonlinear": int(systems[0].quadratic is not None),  # 0: a linear structure, no limit cycles
        },
    )


def bifurcation_sweep(
    case: Case,
    parameters: Mapping[str, Sequence[Any]],
    mach_ratios: Sequence[float],
    t_end: float,
    dt: float | None = None,
    *,
    transient: float = 0.5,
    threads: int = 0,
    workers: int = 1,
    client: "Client | None" = None,
    progress: bool = False,
) -> xr.Dataset:
    """:func:`bifurcation` over the grid of ``parameters`` (dotted case keys → values, as
    :func:`twbrs.sweep.flutter_sweep`), e.g. ``{"flow.sweep": [0, 15, 30, 45]}`` for paper Figs. 12–18 or
    ``{"structure.fiber_angle": [-45, -60, -75, -90]}`` for Fig. 8.

    Returns the variables of :func:`bifurcation` with one leading dimension per parameter (``sweep``,
    ``fiber_angle`` or the dotted key) and ``critical_mach``, ``critical_kind``, ``critical_frequency`` (rad/s)
    per grid point; ``mach`` becomes a variable. Crossing rows are NaN-padded to the longest. A grid point whose
    case has no critical point, or whose ratios leave the aerodynamic range, keeps NaN data and the reason in
    ``status`` (the sweep goes on). Grid points run one after another (each an ensemble on ``threads`` cores),
    on ``workers`` local processes, or on the workers of a Dask distributed ``client``; ``progress`` shows each
    point's progress bar where it runs.
    """
    from .sweep import _COORD_NAMES, _UNITS, run_points

    if not parameters:
        raise TwbrsInputError("bifurcation_sweep: parameters is empty; give at least one key with values")
    keys = list(parameters)
    values = [list(parameters[k]) for k in keys]
    ratios = finite_array("mach_ratios", mach_ratios).ravel()
    grid = itertools.product(*values)
    jobs = [(case.to_dict(), dict(zip(keys, combo)), ratios, t_end, dt, transient, threads, progress) for combo in grid]
    points: list[xr.Dataset | str] = run_points(_bifurcation_point, jobs, workers, client)
    good = [p for p in points if isinstance(p, xr.Dataset)]
    if not good:
        raise TwbrsInputError(f"no grid point could be run; the first reason: {points[0]}")
    width = max(p.sizes["crossing"] for p in good)
    if len({p.sizes["state"] for p in good}) > 1:
        raise TwbrsInputError("bifurcation_sweep: the grid changes the number of states (e.g. model.modes); sweep it in separate calls")
    shape = tuple(len(v) for v in values)
    dims = [_COORD_NAMES.get(k, k) for k in keys]
    template = good[0]
    data: dict[str, Any] = {}
    per_var = {name: [] for name in list(template.data_vars) + ["mach"]}
    crit = {"critical_mach": [], "critical_kind": [], "critical_frequency": []}
    text = {name for name in per_var if template[name].dtype.kind == "U"}
    for p in points:
        if isinstance(p, str):
            for name in per_var:
                like = template[name]
                sizes = {**like.sizes, "crossing": width} if "crossing" in like.dims else dict(like.sizes)
                shape_like = tuple(sizes[d] for d in like.dims)
                if name in text:
                    per_var[name].append(np.full(shape_like, p if name == "status" else "", dtype=object))
                else:
                    per_var[name].append(np.full(shape_like, np.nan))
            crit["critical_mach"].append(np.nan)
            crit["critical_kind"].append("error")
            crit["critical_frequency"].append(np.nan)
            continue
        p = p.pad(crossing=(0, width - p.sizes["crossing"]), constant_values=np.nan)
        for name in per_var:
            per_var[name].append(p[name].values)
        for name in crit:
            crit[name].append(p.attrs[name])
    for name, arrays in per_var.items():
        like = template[name]
        stacked = np.stack([np.asarray(a, dtype=object if name in text else float) for a in arrays])
        stacked = stacked.reshape(shape + stacked.shape[1:])
        if name in text:
            stacked = stacked.astype(str)
        data[name] = (dims + list(like.dims), stacked, like.attrs)
    for name, v in crit.items():
        arr = np.array(v, dtype=str if name == "critical_kind" else float).reshape(shape)
        data[name] = (dims, arr, {"units": "rad/s"} if name == "critical_frequency" else {})
    coords = {d: (d, np.asarray(v), {"units": _UNITS.get(d, "")}) for d, v in zip(dims, values)}
    coords["mach_ratio"] = ("mach_ratio", ratios)
    attrs = {k: template.attrs[k] for k in ("case", "transient", "t_end", "output", "section")}
    attrs["dt"] = min(p.attrs["dt"] for p in good)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _window_amplitude(ds: xr.Dataset, output: str, lo: float, hi: float) -> float:
    """Half the peak-to-peak value of ``output`` between the fractions ``lo`` and ``hi`` of the run's samples."""
    v = ds[output].values
    return 0.5 * float(np.ptp(v[int(lo * v.size) : max(int(hi * v.size), int(lo * v.size) + 1)]))


def classify_response(
    run: SimulationResult, section_values: np.ndarray, exponent: float | None = None, output: str = "tip_v0"
) -> str:
    """What a run settled into, from the end of its ``output`` history, the values of ``output`` at one
    direction's crossings of the Poincaré section after the transient (in time order), and optionally its
    largest Lyapunov exponent (1/s). In order:

    - "diverged": the run stopped early;
    - "growing": the amplitude rises through each of the last five tenths of the run, by more than STATIONARY
      over them (the transient is not over; its exponent is positive too);
    - "chaotic": the exponent exceeds CHAOTIC_EXPONENT;
    - "decaying": the amplitude falls through each of the last five tenths, by more than STATIONARY;
    - "periodic": the later half of the section values spreads by at most PERIODIC_SPREAD × the amplitude;
    - "converging": the later half spreads less than half as much as the earlier half (a transient still
      settling onto a cycle: run longer);
    - "quasi-periodic" with an exponent (≤ CHAOTIC_EXPONENT), "aperiodic" without one.

    Heuristic thresholds, docs/dynamics.md §5. Without an exponent, a chaotic transient whose amplitude drifts
    down reads as "decaying".
    """
    if run.status != "completed":
        return "diverged"
    ds = run.dataset
    tenths = np.array([_window_amplitude(ds, output, k / 10, (k + 1) / 10) for k in range(5, 10)])
    change = tenths[-1] / tenths[0] - 1.0 if tenths[0] > 0 else 0.0
    if np.all(np.diff(tenths) > 0) and change > STATIONARY:
        return "growing"  # before "chaotic": a growing response has a positive exponent too
    if exponent is not None and exponent > CHAOTIC_EXPONENT:
        return "chaotic"
    if np.all(np.diff(tenths) < 0) and change < -STATIONARY:
        return "decaying"
    values = np.asarray(section_values, dtype=float)
    half = values.size // 2
    if values.size and np.ptp(values[half:]) <= PERIODIC_SPREAD * tenths[-1]:
        return "periodic"
    if half >= 4 and np.ptp(values[half:]) < 0.5 * np.ptp(values[:half]):
        return "converging"
    return "aperiodic" if exponent is None else "quasi-periodic"


def _bifurcation_point(job: tuple) -> xr.Dataset | str:
    """One grid point of :func:`bifurcation_sweep` (a module function, so that it pickles to other processes)."""
    data, overrides, ratios, t_end, dt, transient, threads, progress = job
    try:
        point = Case.from_dict(data).with_overrides(overrides)
        return bifurcation(point, ratios, t_end, dt, transient=transient, threads=threads, progress=progress)
    except TwbrsInputError as exc:
        return f"{overrides}: {exc}"


def dominant_frequency(run: SimulationResult | xr.Dataset, output: str = "tip_v0", last: float = 0.5) -> float:
    """Dominant frequency (Hz) of ``output`` over the last fraction ``last`` of the run (the peak of
    :func:`power_spectrum`); NaN for a run too short for a spectrum (fewer than 32 samples in the window)."""
    v, _ = _samples(run, output, last)  # checks output and last
    if v.size < 32:
        return math.nan
    return float(power_spectrum(run, output, last).attrs["dominant_frequency"])


@dataclass
class LyapunovResult:
    """Largest Lyapunov exponent from two nearby trajectories.

    Attributes:
        exponent: the estimate over the whole run, 1/s (negative: the attractor is a point; zero: a limit cycle
            or torus; positive: chaos); NaN when the run diverged before an interval was counted.
        times: renormalisation times, s.  estimate: the running estimate at each, 1/s.
        final_state: the reference trajectory's last good state (to continue).
        status: "completed" or "diverged".  stop_time: time the run stopped, s.
    """

    exponent: float
    times: np.ndarray
    estimate: np.ndarray
    final_state: np.ndarray
    status: str
    stop_time: float


def largest_lyapunov(
    system: System,
    t_end: float,
    dt: float | None = None,
    x0: np.ndarray | None = None,
    *,
    separation: float = 1e-8,
    interval: float | None = None,
    transient: float = 0.0,
    nonlinear: bool = True,
    progress: bool = False,
) -> LyapunovResult:
    """Largest Lyapunov exponent of the run from ``x0`` (default the paper's initial condition) by the
    two-trajectory method of Benettin et al. (docs/dynamics.md): a companion trajectory starts a distance
    d0 = ``separation`` × ‖x0‖ away along a fixed pseudo-random direction, in the energy norm of the structural
    part ‖x‖² = Σ ω_r² θ_r² + θ̇_r² (the lag states, driven by the structure, follow it); both are integrated
    by the Rust RK4 for ``interval`` (default 50 steps), the separation is measured, the logarithm of its
    growth accumulated, and the companion pulled back along the current separation direction to
    ``separation`` × the reference's current norm.

    Args:
        system: the state space.  t_end: length, s.  dt: RK4 step, s (default :func:`default_time_step`).
        separation: relative initial separation (0 < separation ≤ 1e-3).
        interval: renormalisation interval, s.
        transient: time, s, over which the separation is renormalised but not counted (it turns towards the
            most unstable direction; counting it biases a finite run by about −ln(initial projection)/t).
        nonlinear: include the structural nonlinear forces.
        progress: show a progress bar (tqdm) over the renormalisation intervals.
    """
    t_end = positive("t_end", t_end, "s")
    dt = default_time_step(system) if dt is None else positive("dt", dt, "s")
    if not 0.0 < separation <= 1e-3:
        raise TwbrsInputError(f"separation = {separation!r}; valid range: 0 < separation <= 1e-3")
    steps = 50 if interval is None else int(round(positive("interval", interval, "s") / dt))
    if steps < 1:
        raise TwbrsInputError(f"interval = {interval!r} s is shorter than dt = {dt:.6g} s")
    n_chunks = int(round(t_end / (steps * dt)))
    if not 0.0 <= transient < t_end:
        raise TwbrsInputError(f"transient = {transient!r} s; valid range: 0 <= transient < t_end = {t_end:.6g} s")
    n_skip = int(round(transient / (steps * dt)))
    if n_chunks - n_skip < 1:
        raise TwbrsInputError(f"t_end - transient is shorter than one interval of {steps * dt:.6g} s")
    x = initial_state(system) if x0 is None else finite_array("x0", x0).astype(float)
    if x.shape != (system.n_states,):
        raise TwbrsInputError(f"x0 has shape {x.shape}; expected ({system.n_states},)")
    m = system.n_modes
    omega = np.asarray(system.modes.omega, dtype=float)

    def size(z: np.ndarray) -> float:
        # energy norm of the structural part: sqrt(Σ ω_r² θ_r² + θ̇_r²) (mass-normalised modes), 1/s
        return float(np.sqrt(np.sum((omega * z[:m]) ** 2) + np.sum(z[m : 2 * m] ** 2)))

    direction = np.random.default_rng(20200).standard_normal(system.n_states)
    direction /= size(direction)
    scale = size(x) if size(x) > 0 else 1.0
    d0 = separation * scale
    y = x + d0 * direction
    a = np.ascontiguousarray(system.A, dtype=float)
    quad = system.quadratic if nonlinear else None
    cub = system.cubic if nonlinear else None
    c = np.ascontiguousarray(system.output_matrix(("tip_v0",)))
    log_growth, counted = 0.0, 0.0
    times, estimate = np.empty(n_chunks - n_skip), np.empty(n_chunks - n_skip)
    t = 0.0
    chunks = range(n_chunks)
    if progress:
        from tqdm import tqdm

        chunks = tqdm(chunks, unit="interval", desc=f"Lyapunov M={system.mach:.4f}")
    for i in chunks:
        runs = [_core.integrate(a, c, np.ascontiguousarray(z), t, dt, steps, steps, math.inf, quad, cub) for z in (x, y)]
        if any(r["status"] == "interrupted" for r in runs):
            raise KeyboardInterrupt(f"Lyapunov run interrupted at t = {runs[0]['stop_time']:.6g} s")
        stopped = [r for r in runs if r["status"] != "completed"]
        if stopped:
            # keep what was computed: the estimate so far and the last good reference state
            k = max(0, i - n_skip)
            last = float(estimate[k - 1]) if k else math.nan
            return LyapunovResult(last, times[:k], estimate[:k], np.asarray(x), "diverged", float(stopped[0]["stop_time"]))
        x, y = runs[0]["final_state"], runs[1]["final_state"]
        t = float(runs[0]["final_time"])
        gap = y - x
        d = size(gap)
        if not d > 0:
            raise TwbrsInputError(f"the two trajectories coincide at t = {t:.6g} s; increase separation")
        if i >= n_skip:
            log_growth += math.log(d / d0)
            counted += steps * dt
            times[i - n_skip], estimate[i - n_skip] = t, log_growth / counted
        # pull the companion back along the separation, to separation × the reference's current size (so
        # that the gap stays far above rounding when the reference grows or decays by orders of magnitude)
        if size(x) > 0:
            scale = size(x)
        d0 = separation * scale
        y = x + gap * (d0 / d)
    return LyapunovResult(float(estimate[-1]), times, estimate, np.asarray(x), "completed", t)
