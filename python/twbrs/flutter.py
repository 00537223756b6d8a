"""Linear flutter and divergence from the eigenvalues of the state matrix over a Mach sweep (paper Section 4.2).

The critical point is the lowest Mach number at which an eigenvalue of A crosses into the right half-plane,
bracketed on a Mach grid and refined by Brent's method (|ΔM| < 1e-4). It is flutter when the critical eigenvalue
is an oscillatory pair and divergence when it is real. The aeroelastic modes are tracked from point to point
(assignment of nearest eigenvalues) for the damping/frequency (V-g style) and root-locus plots; every eigenvalue
of the sweep is kept in the result.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._blas import one_thread
from ._checks import TwbrsInputError, choice, in_range, integer
from .aero.indicial import MAX_MACH, check_frequency_band, sources
from .case import Case, as_case
from .system import SystemBuilder

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr

# Lowest Mach number of a default sweep. The paper's construction is valid from M = 0.3 (paper §4.2.2).
DEFAULT_LOWEST_MACH = 0.05


@dataclass(frozen=True)
class CriticalPoint:
    """The critical (flutter or divergence) point.

    Attributes:
        kind: "flutter", "divergence" or "none" (stable over the whole range).
        mach: critical Mach number (nan when none).  speed: U = M c, m/s.
        frequency: |Im λ| at the crossing, rad/s (0 for divergence).  frequency_hz: Hz.
        reduced_frequency: k = ω b / (U cos Λ).
        eigenvalue_real, eigenvalue_imag: the critical eigenvalue, 1/s.
        below_range: True when the wing is already unstable at the lowest Mach number of the sweep.
    """

    kind: str
    mach: float
    speed: float
    frequency: float
    frequency_hz: float
    reduced_frequency: float
    eigenvalue_real: float
    eigenvalue_imag: float
    below_range: bool = False

    def as_dict(self) -> dict:
        """Plain dict (JSON-ready)."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}


@dataclass
class FlutterResult:
    """Result of :func:`flutter`: the critical point and the sweep's eigen data (``dataset``, labelled arrays)."""

    case: Case
    critical: CriticalPoint
    dataset: xr.Dataset

    def save(self, path: str) -> None:
        """Write the eigen data to a netCDF-4 file (opens with xarray/netCDF tools, no twbrs needed), with the case
        file content, the overrides and the whole checked case (``Case.provenance``), so that the sweep can be
        repeated from the file alone; the file is replaced atomically."""
        from .simulate import write_netcdf

        ds = self.dataset.copy()
        ds.attrs.update(self.case.provenance())
        write_netcdf(ds, path)


def default_mach_range(case: Case) -> tuple[float, float]:
    """Lowest Mach number the model accepts (``paper``: 0.3) to the highest (0.8; 0.95 incompressible)."""
    mdl = case.resolved_model()
    builder_max = MAX_MACH[mdl["aerodynamics"]]
    lo = DEFAULT_LOWEST_MACH
    if mdl["aerodynamics"] == "compressible" and not mdl["extrapolate"]:
        lo = max(lo, sources()[mdl["indicial"]].sweep_start)
        cos_l = math.cos(case.sweep_rad) if mdl["indicial_mach"] == "normal" else 1.0
        lo = lo / cos_l
    if lo >= builder_max:
        raise TwbrsInputError(
            f"model.indicial = {mdl['indicial']!r} starts at normal Mach {sources()[mdl['indicial']].sweep_start:g}, i.e. "
            f"M = {lo:.3g} at flow.sweep = {case.flow['sweep']:g} deg, above the highest Mach number {builder_max:g}; "
            "valid: a source or indicial_mach that covers the sweep"
        )
    return lo, builder_max


def track_nearest(prev: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """Order ``cand`` to continue the modes ``prev`` (nearest-eigenvalue assignment)."""
    import scipy.optimize

    cost = np.abs(prev[:, None] - cand[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return cand[cols[np.argsort(rows)]]


METHODS = ("auto", "tracking", "dense")


def flutter(
    case: Case,
    mach_range: tuple[float, float] | None = None,
    n_points: int = 41,
    tolerance: float = 1e-5,
    *,
    method: str = "auto",
) -> FlutterResult:
    """Flutter/divergence of ``case`` over a Mach sweep.

    Args:
        case: the case (its flow gives density and speed of sound; U = M c): a :class:`~twbrs.Case`, a built-in
            case name or the path of a case file.
        mach_range: (lowest, highest) Mach number; default :func:`default_mach_range`.
        n_points: points of the Mach grid of the result's dataset (≥ 3).
        tolerance: tolerance on the critical Mach number (the "dense" method's Brent tolerance; "tracking"
            converges its Newton iteration well below it).
        method: "tracking" (docs/flutter.md: two dense eigen-solves, the structural branches followed by Newton
            on the m × m rational eigenproblem, divergence from the static determinant, the other eigenvalues
            counted by the argument principle), "dense" (dense eigenvalues at every grid point and every Brent
            iterate; every eigenvalue of every grid point in the dataset), or
            "auto" (default): "tracking" for the compressible models (56–182 states), "dense" for the
            incompressible one (4m = 28 states, where a dense solve costs 0.07 ms and the dense method is the
            faster, docs/performance.md).
    """
    case = as_case(case)
    method = choice("method", method, METHODS)
    # The eigenproblems are small: threaded BLAS only adds contention (docs/performance.md).
    with one_thread():
        builder = SystemBuilder(case)
        lo, hi = mach_range if mach_range is not None else default_mach_range(case)
        lo = in_range("mach_range lower end", lo, 0.0, builder.max_mach, lo_open=True)
        hi = in_range("mach_range upper end", hi, lo, builder.max_mach, lo_open=True)
        n_points = integer("n_points", n_points, 3, 100000)
        tolerance = in_range("tolerance", tolerance, 0.0, 0.1, lo_open=True)
        if method == "auto":
            method = "dense" if builder.aerodynamics == "incompressible" else "tracking"
        if method == "tracking":
            from .flutter_tracking import tracking_flutter

            out = tracking_flutter(builder, lo, hi, n_points, tolerance)
            if not isinstance(out, str):
                return out
            res = _flutter_dense(builder, lo, hi, n_points, tolerance)
            res.dataset.attrs["tracking_fallback"] = out  # why the tracking method did not finish
            return res
        return _flutter_dense(builder, lo, hi, n_points, tolerance)


def _flutter_dense(builder: SystemBuilder, lo: float, hi: float, n_points: int, tolerance: float) -> FlutterResult:
    """The dense method: eigenvalues of A at every grid point, Brent on the largest real part."""
    import scipy.optimize

    case = builder.case
    machs = np.linspace(lo, hi, n_points)
    solves = 0

    def eigvals(M: float) -> np.ndarray:
        nonlocal solves
        solves += 1
        return np.linalg.eigvals(builder.at(M).A)

    m = builder.modes.n_modes
    omega = builder.modes.omega
    eigs = []
    for M in machs:
        eigs.append(eigvals(M))
        check_frequency_band(builder.at(M), eigs[-1])  # points outside the fitted functions' band: docs/possio.md §8.4
    n_eig = max(ev.size for ev in eigs)
    scale = float(omega.max())

    def margin(ev: np.ndarray) -> float:
        # Modes without aerodynamic load keep Re λ = 0 to round-off; do not read that as instability.
        return float(ev.real.max() - 1e-9 * scale)

    g = np.array([margin(ev) for ev in eigs])
    tracked = np.empty((n_points, m), dtype=complex)
    upper = [ev[ev.imag >= 0.0] for ev in eigs]
    start = np.array([1j * w for w in omega])
    prev = start
    for i, cand in enumerate(upper):
        if cand.size < m:  # pragma: no cover - needs more real roots than states allow
            raise TwbrsInputError("flutter: fewer candidate eigenvalues than modes")
        tracked[i] = track_nearest(prev, cand)
        prev = tracked[i]

    def crit_at(M: float, below: bool = False) -> CriticalPoint:
        ev = eigvals(M)
        lam = ev[np.argmax(ev.real)]
        freq = abs(lam.imag)
        kind = "divergence" if freq < 1e-6 * scale else "flutter"
        freq = 0.0 if kind == "divergence" else freq
        speed = M * case.flow["speed_of_sound"]
        un = speed * math.cos(case.sweep_rad)
        k = freq * case.structure["semi_chord"] / un
        return CriticalPoint(
            kind,
            float(M),
            float(speed),
            float(freq),
            float(freq / (2 * math.pi)),
            float(k),
            float(lam.real),
            float(lam.imag),
            below,
        )

    if g[0] > 0.0:
        critical = crit_at(machs[0], below=True)
    else:
        hits = np.nonzero(g > 0.0)[0]
        if hits.size == 0:
            nan = math.nan
            critical = CriticalPoint("none", nan, nan, nan, nan, nan, nan, nan)
        else:
            j = hits[0]
            root = scipy.optimize.brentq(lambda M: margin(eigvals(M)), machs[j - 1], machs[j], xtol=tolerance)
            # brentq may land a hair on the stable side: report the first unstable eigenvalue just above it.
            critical = crit_at(min(root + tolerance, machs[j]))
            critical = CriticalPoint(
                **{**asdict(critical), "mach": float(root), "speed": root * case.flow["speed_of_sound"]}
            )
    ds = eigen_dataset(
        case,
        machs,
        eigs,
        tracked,
        g,
        critical,
        omega,
        n_eig,
        np.ones(n_points, dtype=bool),
        {"method": "dense", "eigen_solves": solves},
    )
    return FlutterResult(case, critical, ds)


def eigen_dataset(case, machs, eigs, tracked, g, critical, omega, n_eig, full, stats) -> xr.Dataset:
    """The result's eigen data (docs/flutter.md §5). ``eigs``: the eigenvalues known at each grid point (all of
    them where ``full``); ``stats``: method and counts, kept as attributes."""
    import xarray as xr

    # The number of lag states may change along the sweep (exponents that coincide at some Mach numbers merge);
    # missing entries are NaN.
    all_ev = np.full((len(eigs), n_eig), np.nan + 1j * np.nan)
    for i, ev in enumerate(eigs):
        all_ev[i, : ev.size] = ev[np.argsort(-ev.real)]
    speed = machs * case.flow["speed_of_sound"]
    absl = np.abs(tracked)
    ds = xr.Dataset(
        {
            "eigenvalue_real": (("mach", "mode"), tracked.real, {"units": "1/s", "long_name": "Re λ, tracked mode"}),
            "eigenvalue_imag": (("mach", "mode"), tracked.imag, {"units": "rad/s", "long_name": "Im λ, tracked mode"}),
            "damping_ratio": (("mach", "mode"), -tracked.real / np.where(absl > 0, absl, 1.0), {"units": "1"}),
            "frequency": (("mach", "mode"), np.abs(tracked.imag), {"units": "rad/s"}),
            "all_eigenvalues_real": (("mach", "eigenvalue"), all_ev.real, {"units": "1/s"}),
            "all_eigenvalues_imag": (("mach", "eigenvalue"), all_ev.imag, {"units": "rad/s"}),
            "stability_margin": (("mach",), g, {"units": "1/s", "long_name": "largest Re λ"}),
            "full_spectrum": (("mach",), full, {"long_name": "all eigenvalues of A computed at this point"}),
            "speed": (("mach",), speed, {"units": "m/s"}),
            "structural_frequency": (("mode",), omega, {"units": "rad/s"}),
        },
        coords={"mach": machs, "mode": np.arange(1, omega.size + 1), "eigenvalue": np.arange(n_eig)},
        attrs={
            "case": case.name,
            "critical_kind": critical.kind,
            "critical_mach": critical.mach,
            "critical_speed": critical.speed,
            "critical_frequency": critical.frequency,
            "critical_reduced_frequency": critical.reduced_frequency,
            "critical_below_range": int(critical.below_range),
            "model": json.dumps(case.resolved_model()),
            "title": f"twbrs flutter sweep of {case.name}",
            **stats,
        },
    )
    return ds
