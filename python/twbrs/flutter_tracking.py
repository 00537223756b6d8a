"""The "tracking" flutter solution: two dense eigen-solves (the ends of the grid), the structural branches
followed between them by Newton on the m × m rational eigenproblem, divergence from the static determinant, and
the number of eigenvalues right of the imaginary axis at every grid point below the critical point from the
argument principle on det T (algorithm and what it assumes: docs/flutter.md).

Every check that fails (a Newton step that does not converge, two branches that come too close, a tracked
branch that does not land on an eigenvalue of a dense solve, a count that disagrees with the dense spectrum, an
untracked eigenvalue in the right half-plane that cannot be followed back to its crossing) returns None, and
:func:`twbrs.flutter.flutter` falls back to the dense method.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import scipy.optimize

from .aero.indicial import check_frequency_band, indicial_set
from .aero.mach_table import StructureChanged
from .eigentrack import (
    STEP,
    RationalProblem,
    batch_newton,
    in_basis,
    rhp_counts,
    row_basis,
    stacked,
    static_determinants,
)
from .flutter import CriticalPoint, FlutterResult, eigen_dataset, track_nearest
from .system import MachFamily, SystemBuilder

#: the static determinant is scanned on a grid this many times finer than the dataset's
STATIC_REFINE = 2
#: a Newton correction must stay below this fraction of the distance to the nearest other branch
AMBIGUITY = 0.3
#: halvings of a Mach step before tracking gives up
MAX_DEPTH = 8
#: Newton iterations of a continuation step before it is halved (from the predictor it takes 2–4)
NEWTON_ITERATIONS = 8
#: at most this many dense eigen-solves before the method gives up (and the dense method runs)
MAX_SOLVES = 12
#: grid points of the first tracking step, and the most of any step (docs/flutter.md §4)
COARSE = 4
MAX_COARSE = 8
#: the count just below the critical point is taken this fraction of a grid step below it
BELOW_CRITICAL = 1e-3
#: an eigenvalue of A within this relative distance of a lag rate −rate_j is that rate (an unobservable lag
#: combination, not a zero of T)
POLE_MATCH = 1e-7


class TrackingFailed(Exception):
    """A check of the tracking method failed; the caller falls back to dense eigen-solves."""


class CoarseMismatch(TrackingFailed):
    """A coarse step and the grid steps under it end on different eigenvalues: track grid step by grid step."""


@dataclass
class Point:
    """The tracked branches at one Mach number: eigenvalues (K,), right null vectors (K, m), dλ/dM (K,)."""

    mach: float
    lam: np.ndarray
    x: np.ndarray
    d: np.ndarray
    dd: np.ndarray | None = None  # d²λ/dM² estimated from the previous point (predictor)
    back: tuple[float, np.ndarray, np.ndarray] | None = None  # (M, λ, dλ/dM) of the previous point (predictor)
    reseeded: bool = False  # continued by nearest eigenvalue from a dense solve, not by Newton
    ratio: float = 0.0  # the Newton correction of the step to it, in units of AMBIGUITY × branch distance


class Tracker:
    """Follows K eigenvalues of A(M) with Newton on T(λ; M) θ = 0 (``eigentrack.RationalProblem``)."""

    def __init__(self, family: MachFamily, scale: float, grid: np.ndarray) -> None:
        self.family = family
        self.tol = 1e-7 * scale
        self.scale = scale
        self.newton_steps = 0
        # the rational problem at every grid point, from one vectorised evaluation, in the rows' own basis where
        # they have one (docs/flutter.md §3.5)
        self.grid = grid
        C, rate, dC, drate = stacked(family.blocks(grid + 1j * STEP))
        assert dC is not None and drate is not None
        basis = row_basis(C, dC)
        W = None if basis is None else in_basis(C, basis)
        dW = None if basis is None or W is None else in_basis(dC, basis)
        if W is not None and dW is not None:
            C, dC = W, dW
        else:
            basis = None
        self.C, self.rate, self.dC, self.drate, self.basis = C, rate, dC, drate, basis
        self.index = {float(M): i for i, M in enumerate(grid)}
        self.m = family.m

    def fill(self, ends: list[tuple[Point, Point]], idx: list[np.ndarray]) -> list[list[Point] | None]:
        """The branches at the grid points ``idx[j]`` between the points ``ends[j]``, all in one batched Newton
        from the cubic Hermite interpolants (an entry is None where a check fails)."""
        preds, x0s = [], []
        for (a, b), ii in zip(ends, idx):
            t = ((self.grid[ii] - a.mach) / (b.mach - a.mach))[:, None]
            h = b.mach - a.mach
            preds.append(
                (2 * t**3 - 3 * t**2 + 1) * a.lam
                + (t**3 - 2 * t**2 + t) * h * a.d
                + (-2 * t**3 + 3 * t**2) * b.lam
                + (t**3 - t**2) * h * b.d
            )
            x0s.append(np.where((t < 0.5)[:, :, None], a.x[None], b.x[None]))
        allidx = np.concatenate(idx)
        pred, x0 = np.concatenate(preds), np.concatenate(x0s)
        C, rate = self.C[allidx], self.rate[allidx]
        lam, x, ok, d = batch_newton(C, rate, pred, x0, self.tol, 12, (self.dC[allidx], self.drate[allidx]), self.basis)
        assert d is not None
        self.newton_steps += 1
        lam = np.where(lam.imag < -1e-9 * self.scale, lam.conj(), lam)
        K = lam.shape[1]
        good = np.asarray(ok.all(axis=1))
        if K > 1:
            dp = np.abs(pred[:, :, None] - pred[:, None, :]) + np.diag(np.full(K, np.inf))[None]
            good &= np.all(np.abs(lam - pred) < AMBIGUITY * dp.min(axis=2), axis=1)
        out: list[list[Point] | None] = []
        j = 0
        for ii in idx:
            sl = slice(j, j + ii.size)
            j += ii.size
            out.append(
                [Point(float(self.grid[i]), lam[k], x[k], d[k]) for k, i in zip(range(sl.start, sl.stop), ii)]
                if good[sl].all()
                else None
            )
        return out

    def problem(self, mach: float, exact: bool = False) -> RationalProblem:
        """T at ``mach`` with its Mach derivative (complex step on the table); at a grid point in the rows' basis,
        elsewhere with the full rows (for one Mach number, finding its coefficients in the basis and checking them
        costs more than the basis saves)."""
        i = None if exact else self.index.get(mach)
        if i is not None:
            p = RationalProblem(self.C[i], self.rate[i], self.m, self.dC[i], self.drate[i], self.basis)
        else:
            p = RationalProblem.from_blocks(self.family.blocks(mach + 1j * STEP))
        if exact:
            e = RationalProblem.from_blocks(self.family.blocks(mach, exact=True))
            p = e.with_derivative(p)
        return p

    def start(self, mach: float, lam: np.ndarray) -> Point:
        """Polish eigenvalues ``lam`` of A(mach) and compute their vectors and derivatives."""
        p = self.problem(mach)
        x = np.linalg.svd(p.T(lam))[2][:, -1, :].conj()
        lam, x, ok, d = p.newton_derivative(lam, x, self.tol)
        if not ok.all():
            raise TrackingFailed("start")
        return Point(mach, lam, x, d)

    def midpoint(self, m0: float, m1: float) -> float:
        """Where a step from m0 to m1 is halved: the grid point nearest to its middle if one lies strictly
        inside (its rational problem is already computed), else the middle."""
        lo, hi = min(m0, m1), max(m0, m1)
        g = self.grid
        inside = g[(g > lo + 1e-12) & (g < hi - 1e-12)]
        mid = 0.5 * (m0 + m1)
        return float(inside[np.argmin(np.abs(inside - mid))]) if inside.size else mid

    def advance(self, a: Point, mach: float, depth: int = 0, exact: bool = False) -> list[Point]:
        """Points from ``a`` to ``mach`` (the last one at ``mach``), halving the step where a check fails."""
        h = mach - a.mach
        p = self.problem(mach, exact)
        pred = _predict(a, mach)
        lam, x, ok, d = p.newton_derivative(pred, a.x, self.tol, NEWTON_ITERATIONS)
        self.newton_steps += 1
        lam = np.where(lam.imag < -1e-9 * self.scale, lam.conj(), lam)
        K = lam.size
        good = bool(ok.all())
        ratio = 0.0
        if good and K > 1:
            dp = np.abs(pred[:, None] - pred[None, :]) + np.diag(np.full(K, np.inf))
            ratio = float(np.max(np.abs(lam - pred) / (AMBIGUITY * dp.min(axis=1))))
            dl = np.abs(lam[:, None] - lam[None, :]) + np.diag(np.full(K, np.inf))
            good = ratio < 1.0 and bool(dl.min() > 1e-8 * self.scale)
        if not good:
            if depth >= MAX_DEPTH:
                raise TrackingFailed(f"tracking at M = {mach:.6g}", [])
            mid = self.advance(a, self.midpoint(a.mach, mach), depth + 1, exact)
            try:
                return mid + self.advance(mid[-1], mach, depth + 1, exact)
            except TrackingFailed as exc:
                raise TrackingFailed(exc.args[0], mid + (exc.args[1] if len(exc.args) > 1 else [])) from None
        back = (a.mach, a.lam, a.d)
        return [Point(mach, lam, x, d, (d - a.d) / h if h != 0.0 else None, back, ratio=ratio)]


def _structural_branches(omega: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """The eigenvalues (of ``candidates``, the zeros of T at the lowest Mach number) that continue the structural
    modes iω_r: nearest-eigenvalue assignment, as the dense method's."""
    return track_nearest(1j * omega, candidates)


def _predict(a: Point, mach: float) -> np.ndarray:
    """The branches at ``mach`` predicted from the point ``a``: the cubic through a and the point before it
    (values and Mach derivatives at both, cubic Hermite) while the step is at most twice the last one, else
    λ + h λ' + h² λ''/2 with λ'' from the last two derivatives."""
    h = mach - a.mach
    if a.back is not None:
        m1, l1, d1 = a.back
        h1 = a.mach - m1
        if h1 != 0.0 and 0.0 < h / h1 <= 2.0:
            t = 1.0 + h / h1
            return (
                (2 * t**3 - 3 * t**2 + 1) * l1
                + (t**3 - 2 * t**2 + t) * h1 * d1
                + (-2 * t**3 + 3 * t**2) * a.lam
                + (t**3 - t**2) * h1 * a.d
            )
    return a.lam + a.d * h + (0.5 * h * h * a.dd if a.dd is not None else 0.0)


def _band_view(builder: SystemBuilder, mach: float) -> SimpleNamespace:
    """What :func:`twbrs.aero.indicial.check_frequency_band` reads of ``builder.at(mach)`` (the indicial functions
    with their band, the case, the Mach number and speed), without assembling the state space."""
    mdl = builder.model
    functions = None
    if builder.aerodynamics == "compressible":
        functions = indicial_set(mdl["indicial"], builder.indicial_mach(mach), extrapolate=mdl["extrapolate"])
    speed = mach * builder.case.flow["speed_of_sound"]
    return SimpleNamespace(aero=SimpleNamespace(indicial=functions), case=builder.case, mach=mach, speed=speed)


def _zeros_of_t(ev: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """The eigenvalues of A that are zeros of T: all but the lag rates −rate_j themselves (docs/flutter.md §3.1),
    which a Newton iteration on T cannot start from (T has its poles there)."""
    d = np.abs(ev[:, None] + rates[None, :]) <= POLE_MATCH * rates[None, :]
    return ev[~d.any(axis=1)]


def _in_spectrum(lam: np.ndarray, ev: np.ndarray, scale: float) -> None:
    """Raise unless every branch of ``lam`` (and its conjugate) is an eigenvalue of the dense spectrum ``ev``."""
    rest = list(ev)
    for t in lam:
        for z in (t,) if abs(t.imag) <= 1e-6 * scale else (t, t.conjugate()):
            i = int(np.argmin(np.abs(np.array(rest) - z)))
            if abs(rest[i] - z) > 1e-7 * scale * max(1.0, abs(z) / scale):
                raise TrackingFailed(f"branch {t} not in the dense spectrum")
            rest.pop(i)


def tracking_flutter(
    builder: SystemBuilder, lo: float, hi: float, n_points: int, tolerance: float
) -> FlutterResult | str:
    """The tracking solution on the grid linspace(lo, hi, n_points), or, where a check fails, the reason (str)."""
    try:
        try:
            return _tracking(builder, lo, hi, n_points, tolerance, COARSE)
        except CoarseMismatch:
            return _tracking(builder, lo, hi, n_points, tolerance, 1)
    except (TrackingFailed, StructureChanged, np.linalg.LinAlgError) as exc:
        return f"{type(exc).__name__}: {exc.args[0] if exc.args else ''}"


def _tracking(
    builder: SystemBuilder, lo: float, hi: float, n_points: int, tolerance: float, step: int
) -> FlutterResult:
    case = builder.case
    fam = builder.family(lo, hi)
    machs = np.linspace(lo, hi, n_points)
    omega = builder.modes.omega
    scale = float(omega.max())
    off = 1e-9 * scale  # modes without aerodynamic load keep Re λ = 0 to round-off: not an instability
    tr = Tracker(fam, scale, machs)
    solves = 0
    spectra: dict[int, np.ndarray] = {}

    def dense(i: int | float) -> np.ndarray:
        """All eigenvalues of A at grid point i (int) or at the Mach number i (float)."""
        nonlocal solves
        grid_point = isinstance(i, (int, np.integer))
        if grid_point and int(i) in spectra:
            return spectra[int(i)]
        solves += 1
        if solves > MAX_SOLVES:
            raise TrackingFailed("too many dense solves")
        M = float(machs[int(i)]) if grid_point else float(i)
        ev = np.linalg.eigvals(fam.state_matrix(M))
        if grid_point:
            spectra[int(i)] = ev
            # points outside the fitted functions' band are refused (docs/possio.md §8.4): the reduced frequency of
            # the fastest eigenvalue is highest at the lowest Mach number, which is always one of the dense solves
            check_frequency_band(_band_view(builder, M), ev)
        return ev

    def candidates(i: int) -> np.ndarray:
        """The upper-half-plane zeros of T in the dense spectrum at grid point i."""
        ev = dense(i)
        z = _zeros_of_t(ev, tr.rate[i])
        return z[z.imag >= -1e-9 * scale]

    # divergence: real eigenvalues cross only through 0, where det(−A) = Π rate^m · det T(0) changes sign
    div = _first_static_root(fam, lo, hi, (n_points - 1) * STATIC_REFINE + 1)

    ev0 = dense(0)
    g0 = float(ev0.real.max() - off)
    # the structural branches: the eigenvalues nearest to iω_r (the dense method's assignment); every other
    # eigenvalue is accounted for by the counts below
    first = tr.start(float(machs[0]), _structural_branches(omega, candidates(0)))
    points = [first]  # every accepted point, grid points and sub-steps, in Mach order
    flut: tuple[float, complex] | None = None

    def critical_so_far() -> float:
        return min(flut[0] if flut else math.inf, div if div is not None else math.inf)

    def walk(i: int) -> list[Point]:
        """One grid step to grid point i (sub-steps where needed; a dense solve where tracking is ambiguous)."""
        nonlocal flut
        M = float(machs[i])
        last = points[-1]
        try:
            return tr.advance(last, M)
        except TrackingFailed:
            # ambiguous (branches too close): a dense solve here, and the branches continued by nearest eigenvalue
            cand = candidates(i)
            new = tr.start(M, track_nearest(last.lam, cand))
            new.reseeded = True
            k = int(np.argmax(new.lam.real))
            if g0 <= 0.0 and flut is None and last.mach < critical_so_far() and new.lam.real[k] - off > 0.0:
                if last.lam.real[k] - off <= 0.0:  # else it crossed before, where the scan below finds it
                    flut = _refine(tr, last, new, k, off, tolerance)
            return [new]

    # continuation over the grid in steps of s grid points (COARSE first): the next step is the last accepted one
    # scaled by (½ / its correction ratio)^⅓, between ½ and 2 times, at most MAX_COARSE grid points; where a step
    # fails, grid step by grid step (with a dense solve where tracking is ambiguous). Every accepted point is kept;
    # the grid points that no step landed on are then computed all at once from the cubic Hermite interpolants of
    # their neighbours.
    index = {float(M): i for i, M in enumerate(machs)}
    at: dict[int, Point] = {0: first}
    i, s = 0, step
    while i < n_points - 1:
        j = min(i + s, n_points - 1)
        try:
            seg = tr.advance(points[-1], float(machs[j])) if j - i > 1 else walk(j)
        except TrackingFailed:
            for k in range(i + 1, j + 1):
                new = walk(k)
                points += new
                at[k] = new[-1]
            i, s = j, 1
            continue
        points += seg
        for q in seg:
            if q.mach in index:
                at[index[q.mach]] = q
        if step > 1:
            # the predictor's error grows as h³: the next step aims at half the accepted correction
            last = seg[-1].mach - (seg[-2].mach if len(seg) > 1 else points[-len(seg) - 1].mach)
            grow = min(2.0, max(0.5, (0.5 / max(seg[-1].ratio, 1e-3)) ** (1.0 / 3.0)))
            s = min(MAX_COARSE, max(1, math.floor(grow * last / (machs[1] - machs[0]) + 1e-9)))
        i = j
    points.sort(key=lambda q: q.mach)
    missing = [k for k in range(n_points) if k not in at]
    if missing:
        ms = [q.mach for q in points]
        groups: dict[int, list[int]] = {}
        for k in missing:
            groups.setdefault(int(np.searchsorted(ms, machs[k])), []).append(k)
        ends = [(points[g - 1], points[g]) for g in groups]
        filled = tr.fill(ends, [np.array(ks) for ks in groups.values()])
        for (a, b), ks, pts in zip(ends, groups.values(), filled):
            if pts is None:  # grid step by grid step from a; it must end on b
                q, pts = a, []
                for k in ks:
                    new = tr.advance(q, float(machs[k]))
                    pts += new
                    q = new[-1]
                end_b = tr.advance(q, b.mach)[-1]
                if np.abs(end_b.lam - b.lam).max() > 1e-6 * scale:
                    raise CoarseMismatch("fill does not close on the next point")
            for q in pts:
                if q.mach in index:
                    at[index[q.mach]] = q
            points += pts
    points.sort(key=lambda q: q.mach)
    grid = [at[i] for i in range(n_points)]
    if g0 <= 0.0:
        seq = [q for q in points if q.mach < critical_so_far()] + [q for q in points if q.mach >= critical_so_far()][:1]
        found = _first_crossing(tr, seq, off, tolerance)
        if found is not None and (flut is None or found[0] < flut[0]):
            flut = found

    # the closing check at the upper end: every tracked branch is an eigenvalue of the dense spectrum there
    ev_hi = dense(n_points - 1)
    _in_spectrum(grid[-1].lam, ev_hi, scale)

    # the other eigenvalues: at every grid point below the critical point, and just below it, no eigenvalue of A
    # lies right of Re λ = off (argument principle on det T, docs/flutter.md §3.4); the count at the upper end
    # must equal the dense spectrum's
    crit = critical_so_far() if g0 <= 0.0 else -math.inf
    need = [i for i in range(n_points - 1) if machs[i] < crit] + [n_points - 1]
    cnt, ok = np.zeros(n_points, dtype=int), np.zeros(n_points, dtype=bool)
    cnt[need], ok[need] = rhp_counts(
        tr.C[need], tr.rate[need], np.array([grid[i].lam for i in need]), off, 1e-7 * scale, tr.basis
    )
    if not ok[-1] or cnt[-1] != int(np.count_nonzero(ev_hi.real > off)):
        raise TrackingFailed(f"argument-principle count {cnt[-1]} at M = {machs[-1]:.4g} against the dense spectrum")
    if g0 <= 0.0:
        flut = _untracked_check(tr, grid, machs, cnt, ok, flut, div, dense, off, tolerance)

    critical: CriticalPoint
    real_root: list[tuple[float, float]] = []
    if g0 > 0.0:
        critical = _critical(case, float(machs[0]), complex(ev0[np.argmax(ev0.real)]), scale, below=True)
    elif flut is None and div is None:
        nan = math.nan
        critical = CriticalPoint("none", nan, nan, nan, nan, nan, nan, nan)
    elif div is not None and (flut is None or div <= flut[0]):
        critical = _critical(case, div, 0.0 + 0.0j, scale)
    else:
        assert flut is not None
        critical = _critical(case, flut[0], flut[1], scale)
    if div is not None:
        real_root = _real_root(tr, div, machs)

    tracked = np.array([p.lam[: omega.size] for p in grid])
    roots = dict(real_root)
    eigs, g, full = [], np.empty(n_points), np.zeros(n_points, dtype=bool)
    for i, p in enumerate(grid):
        if i in spectra:
            ev = spectra[i]
            full[i] = True
        else:
            cplx = p.lam[np.abs(p.lam.imag) > 1e-6 * scale]
            extra = [roots[float(machs[i])]] if float(machs[i]) in roots else []
            ev = np.concatenate([p.lam, cplx.conj(), extra])
        eigs.append(ev)
        g[i] = float(ev.real.max() - off)
    ds = eigen_dataset(
        case,
        machs,
        eigs,
        tracked,
        g,
        critical,
        omega,
        fam.blocks(float(machs[0])).n_states,
        full,
        {"method": "tracking", "eigen_solves": solves, "newton_solves": tr.newton_steps},
    )
    return FlutterResult(case, critical, ds)


def _untracked_check(tr, grid, machs, cnt, ok, flut, div, dense, off, tolerance):
    """No eigenvalue of A right of Re λ = off at the grid points below the critical point and just below it
    (counts ``cnt`` and their ``ok`` at the grid points, from :func:`rhp_counts`). Where a count finds one, the
    dense spectrum there names it and it is followed back by Newton to the previous point and its crossing
    refined: that crossing becomes the flutter point (or divergence, if the eigenvalue is real). Returns the
    flutter point (or None)."""
    scale, n = tr.scale, machs.size
    h = float(machs[1] - machs[0])
    cleared: set[int] = set()
    for _ in range(MAX_SOLVES):
        crit = min(flut[0] if flut else math.inf, div if div is not None else math.inf)
        below = [i for i in range(n) if machs[i] < crit]
        bad = next((i for i in below if i not in cleared and (not ok[i] or cnt[i] != 0)), None)
        if bad is None:
            if not math.isfinite(crit) or not below:
                return flut
            # just below the critical point: the last partial grid step
            j = below[-1]
            Mc = max(crit - BELOW_CRITICAL * h, 0.5 * (crit + float(machs[j])))
            here = tr.advance(grid[j], Mc)[-1]
            prob = tr.problem(Mc)
            c, o = rhp_counts(prob.C[None], prob.rate[None], here.lam[None], off, 1e-7 * scale, prob.basis)
            if o[0] and c[0] == 0:
                return flut
            resolved, at_m, ev, lam, prev = bool(o[0]), Mc, dense(float(Mc)), here.lam, grid[j]
        else:
            cleared.add(bad)
            resolved, at_m, ev, lam = bool(ok[bad]), float(machs[bad]), dense(bad), grid[bad].lam
            prev = grid[bad - 1] if bad > 0 else None
        last = bad is None
        near = 1e-7 * scale * np.maximum(1.0, np.abs(ev) / scale)
        extra = [
            z
            for z, t in zip(ev, near)
            if z.real - off > 0.0 and z.imag >= -1e-9 * scale and np.min(np.abs(lam - z)) > t
        ]
        if not extra:
            if resolved:
                raise TrackingFailed(f"argument-principle count at M = {at_m:.4g} disagrees with the dense spectrum")
            if last:  # a count that was not resolved: the dense spectrum has nothing right of the line there
                return flut
            continue
        if prev is None:
            raise TrackingFailed(f"untracked eigenvalue {extra[0]} right of the axis at M = {at_m:.4g}")
        z = np.array([max(extra, key=lambda v: v.real)])
        b = tr.start(at_m, z)
        try:
            a = tr.advance(b, prev.mach)[-1]
        except TrackingFailed:
            raise TrackingFailed(f"untracked eigenvalue {z[0]} at M = {at_m:.4g} not followed back") from None
        if a.lam.real[0] - off > 0.0:
            raise TrackingFailed(f"untracked eigenvalue {z[0]} right of the axis at M = {prev.mach:.4g}")
        found = _refine(tr, a, b, 0, off, tolerance)
        if flut is None or found[0] < flut[0]:
            flut = found
    raise TrackingFailed("too many untracked crossings")


def _critical(case, M: float, lam: complex, scale: float, below: bool = False) -> CriticalPoint:
    freq = abs(lam.imag)
    kind = "divergence" if freq < 1e-6 * scale else "flutter"
    freq = 0.0 if kind == "divergence" else freq
    speed = M * case.flow["speed_of_sound"]
    k = freq * case.structure["semi_chord"] / (speed * math.cos(case.sweep_rad))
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


_T = np.linspace(0.0, 1.0, 17)[1:-1]
_H = np.array([2 * _T**3 - 3 * _T**2 + 1, _T**3 - 2 * _T**2 + _T, -2 * _T**3 + 3 * _T**2, _T**3 - _T**2])


def _hermite_max(f0, f1, d0, d1, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Largest value of the cubic Hermite interpolant of each branch on a step of length h, and where
    (fraction of the step); arrays of the branches' values and Mach derivatives at the step's ends."""
    p = (
        np.outer(f0, _H[0])
        + np.outer(h * np.asarray(d0), _H[1])
        + np.outer(f1, _H[2])
        + np.outer(h * np.asarray(d1), _H[3])
    )
    j = np.argmax(p, axis=1)
    return p[np.arange(p.shape[0]), j], _T[j]


def _first_crossing(tr: Tracker, points: list[Point], off: float, tolerance: float) -> tuple[float, complex] | None:
    """The first Mach number where a tracked branch reaches Re λ = off, refined by safeguarded Newton."""
    for a, b in itertools.pairwise(points):
        if b.reseeded:  # the dense solve there has checked this step
            continue
        fa, fb = a.lam.real - off, b.lam.real - off
        h = b.mach - a.mach
        cand = np.nonzero((fa <= 0.0) & (fb > 0.0))[0]
        if cand.size == 0:
            top, t = _hermite_max(fa, fb, a.d.real, b.d.real, h)
            hidden = np.nonzero((fa <= 0.0) & (fb <= 0.0) & (top > 0.0))[0]
            if hidden.size:
                k = int(hidden[0])
                mid = tr.advance(a, a.mach + float(t[k]) * h)
                found = _first_crossing(tr, [a, *mid, *tr.advance(mid[-1], b.mach)], off, tolerance)
                if found is not None:
                    return found
            continue
        best = None
        for kk in cand:
            r = _refine(tr, a, b, int(kk), off, tolerance)
            if best is None or r[0] < best[0]:
                best = r
        return best
    return None


def _refine(tr: Tracker, a: Point, b: Point, k: int, off: float, tolerance: float) -> tuple[float, complex]:
    """Newton on Re λ_k(M) = off in [a, b] (bisection where Newton leaves the bracket) until its step, or the next
    step it predicts from λ_k and dλ_k/dM at the last point, is below 1e-3 ``tolerance``; then two Newton steps on
    the coefficient source itself for a source interpolated in M (``MachFamily.interpolated``)."""
    lo, hi = a, b
    cur = a if abs(a.lam.real[k] - off) < abs(b.lam.real[k] - off) else b
    for _ in range(60):
        f, fp = cur.lam.real[k] - off, cur.d.real[k]
        M = cur.mach - f / fp if fp != 0.0 else 0.5 * (lo.mach + hi.mach)
        if lo.mach <= M <= hi.mach and abs(M - cur.mach) < 1e-3 * tolerance:
            break  # the next Newton correction is below the tolerance: cur is the crossing to within it
        if not lo.mach < M < hi.mach:
            M = 0.5 * (lo.mach + hi.mach)
        new = tr.advance(cur, M)[-1]
        if new.lam.real[k] - off > 0.0:
            hi = new
        else:
            lo = new
        step = abs(new.mach - cur.mach)
        cur = new
        if step < 1e-3 * tolerance or hi.mach - lo.mach < 1e-3 * tolerance:
            break
    if tr.family.interpolated:
        for _ in range(2):
            f, fp = cur.lam.real[k] - off, cur.d.real[k]
            cur = tr.advance(cur, cur.mach - f / fp, exact=True)[-1]
    return cur.mach, complex(cur.lam[k])


def _first_static_root(fam: MachFamily, lo: float, hi: float, n: int) -> float | None:
    """First Mach number where det T(0) (the sign of det(−A)) changes sign, by Brent on a fine grid."""
    ms = np.linspace(lo, hi, n)
    det = static_determinants(fam.blocks(ms))
    if det[0] <= 0.0:
        return None  # already an odd number of positive real eigenvalues: the dense solve at lo reports it
    hit = np.nonzero(det <= 0.0)[0]
    if hit.size == 0:
        return None
    j = int(hit[0])

    def f(M: float) -> float:
        return float(static_determinants(fam.blocks(M))[0])

    return float(scipy.optimize.brentq(f, ms[j - 1], ms[j], xtol=1e-10))


def _real_root(tr: Tracker, div: float, machs: np.ndarray) -> list[tuple[float, float]]:
    """The real eigenvalue that crosses 0 at the divergence point, at the grid points above it (for the dataset):
    one batched Newton from λ = 0 at all of them."""
    idx = np.nonzero(machs > div)[0]
    if idx.size == 0:
        return []
    C, rate = tr.C[idx], tr.rate[idx]
    lam0 = np.zeros((idx.size, 1), dtype=complex)
    T = np.array([RationalProblem(C[j], rate[j], tr.m, basis=tr.basis).T(lam0[j]) for j in range(idx.size)])[:, 0]
    x0 = np.linalg.svd(T)[2][:, -1, :].conj()[:, None, :]
    lam, _, ok, _ = batch_newton(C, rate, lam0, x0, tr.tol, basis=tr.basis)
    return [
        (float(machs[i]), float(lam[j, 0].real))
        for j, i in enumerate(idx)
        if ok[j, 0] and abs(lam[j, 0].imag) < 1e-9 * tr.scale
    ]
