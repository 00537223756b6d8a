"""The tracking flutter solution (docs/flutter.md) against a brute-force reference computed here: dense eigenvalues
of A on a fine Mach grid and bisection of the first sign change of the largest real part. The reference uses only
``SystemBuilder.at`` (the per-Mach assembly) and ``numpy.linalg.eigvals``: neither the vectorised assembly, the
coefficient table nor the tracking code."""

import math
import warnings

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from twbrs import TwbrsInputError, cases, flutter
from twbrs.flutter import default_mach_range
from twbrs.system import SystemBuilder

N_REFERENCE = 400


def reference(case, n=N_REFERENCE):
    """(kind, mach, below_range) by dense eigenvalues at n Mach numbers and bisection to 1e-8."""
    builder = SystemBuilder(case)
    lo, hi = default_mach_range(case)
    scale = float(builder.modes.omega.max())

    def margin(M):
        ev = np.linalg.eigvals(builder.at(M).A)
        return float(ev.real.max() - 1e-9 * scale), ev

    machs = np.linspace(lo, hi, n)
    g = [margin(M)[0] for M in machs]
    if g[0] > 0.0:
        return "below", lo, True
    hit = [j for j in range(n) if g[j] > 0.0]
    if not hit:
        return "none", math.nan, False
    a, b = machs[hit[0] - 1], machs[hit[0]]
    while b - a > 1e-8:
        c = 0.5 * (a + b)
        if margin(c)[0] > 0.0:
            b = c
        else:
            a = c
    ev = margin(b)[1]
    lam = ev[np.argmax(ev.real)]
    return ("divergence" if abs(lam.imag) < 1e-6 * scale else "flutter"), 0.5 * (a + b), False


OVERRIDES = [(name, {}) for name in cases.names()] + [
    ("goland", {"model.aerodynamics": "incompressible"}),
    ("composite-cas", {"model.aerodynamics": "incompressible"}),
    ("barmby-13", {"model.indicial": "paper"}),
    ("composite-cas", {"model.indicial": "paper"}),
    ("goland", {"flow.sweep": 30.0}),
    ("goland", {"flow.sweep": -30.0}),
    ("barmby-40A-1", {"flow.sweep": -30.0}),
    ("composite-cas", {"flow.sweep": 30.0}),
    ("composite-cas", {"flow.sweep": -30.0}),
    ("composite-cas", {"structure.fiber_angle": -45.0}),
    ("composite-cas", {"structure.fiber_angle": -60.0}),
    ("composite-cas", {"structure.fiber_angle": -90.0}),
]


@pytest.mark.parametrize(
    "name, over",
    OVERRIDES,
    ids=[
        f"{n}{'-' + '-'.join(f'{k.split(chr(46))[-1]}={v}' for k, v in o.items()) if o else ''}" for n, o in OVERRIDES
    ],
)
def test_tracking_matches_brute_force(name, over):
    with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="blas"):
        warnings.simplefilter("ignore")
        case = cases.load(name, over)
        kind, mach, below = reference(case)
        res = flutter(case, method="tracking")
    cp = res.critical
    assert cp.below_range == below
    if below:
        assert cp.mach == pytest.approx(mach, abs=1e-12)
    elif kind == "none":
        assert cp.kind == "none"
    else:
        assert cp.kind == kind
        assert abs(cp.mach - mach) < 1e-4
    assert res.dataset.attrs["method"] == "tracking"  # no fall-back to the dense method
    assert res.dataset.attrs["eigen_solves"] <= 12


@pytest.mark.parametrize("name", ["barmby-13", "goland", "composite-cas"])
def test_few_dense_eigen_solves(name):
    ds = flutter(cases.load(name)).dataset
    assert ds.attrs["method"] == "tracking"
    assert ds.attrs["eigen_solves"] <= 10


@pytest.mark.parametrize(
    "name, over",
    [
        ("goland", {}),
        ("barmby-13", {"model.indicial": "paper"}),
        ("goland", {"model.aerodynamics": "incompressible"}),
        ("goland", {"model.indicial": "leishman"}),
        ("goland", {"model.indicial": "paper", "model.lag_layout": "combined"}),
    ],
)
def test_vectorised_state_matrix_equals_assembly(name, over):
    # same eigenvalues as SystemBuilder.at (the lag blocks may come in another order where exponents cross);
    # the analytic sources are interpolated in M (to round-off), the exact source is evaluated at every Mach number
    # (docs/flutter.md §2), so every model agrees to round-off
    case = cases.load(name, over)
    b = SystemBuilder(case)
    lo, hi = default_mach_range(case)
    fam = b.family(lo, hi)
    tol = 1e-9
    for M in np.linspace(lo, hi, 5):
        A0, A1 = b.at(M).A, fam.state_matrix(M)
        assert A0.shape == A1.shape
        m = b.modes.n_modes
        assert np.allclose(A1[: 2 * m, : 2 * m], A0[: 2 * m, : 2 * m], rtol=tol, atol=tol * np.abs(A0).max())
        s0 = np.sort(np.linalg.eigvals(A0)[np.abs(np.linalg.eigvals(A0).imag) > 1.0].imag)
        s1 = np.sort(np.linalg.eigvals(A1)[np.abs(np.linalg.eigvals(A1).imag) > 1.0].imag)
        if s0.size == s1.size:
            assert np.allclose(s0, s1, rtol=max(tol, 1e-7) * 10)


def test_dataset_layout_and_methods():
    case = cases.load("goland", {"model.indicial": "paper"})
    assert flutter(cases.load("goland", {"model.aerodynamics": "incompressible"})).dataset.attrs["method"] == "dense"
    fast = flutter(case, n_points=21)
    dense = flutter(case, n_points=21, method="dense")
    for ds in (fast.dataset, dense.dataset):
        assert ds.sizes == {"mach": 21, "mode": 7, "eigenvalue": 98}
        for v in (
            "eigenvalue_real",
            "eigenvalue_imag",
            "damping_ratio",
            "frequency",
            "all_eigenvalues_real",
            "all_eigenvalues_imag",
            "stability_margin",
            "speed",
            "structural_frequency",
            "full_spectrum",
        ):
            assert v in ds
    assert dense.dataset.attrs["method"] == "dense" and bool(dense.dataset.full_spectrum.all())
    assert fast.dataset.attrs["method"] == "tracking" and bool(fast.dataset.full_spectrum[[0, -1]].all())
    # the tracked branches agree with the dense method's (nearest-eigenvalue assignment) where both are defined
    assert np.allclose(
        fast.dataset.eigenvalue_imag.values[:10], dense.dataset.eigenvalue_imag.values[:10], rtol=1e-6, atol=1e-6
    )
    assert fast.critical.mach == pytest.approx(dense.critical.mach, abs=2e-5)


def test_bad_method():
    with pytest.raises(TwbrsInputError, match="method"):
        flutter(cases.load("goland"), method="fast")


def test_failed_check_falls_back_to_the_dense_method(monkeypatch):
    import twbrs.flutter_tracking as ft

    monkeypatch.setattr(ft, "MAX_SOLVES", 1)  # the second dense solve (the upper end of the grid) is refused
    case = cases.load("goland", {"model.indicial": "paper"})
    res = flutter(case, n_points=11)
    assert res.dataset.attrs["method"] == "dense"
    assert "too many dense solves" in res.dataset.attrs["tracking_fallback"]
    assert res.critical.kind == "flutter"


def test_exact_coefficients_are_the_sources_own():
    # the vectorised exact fit gives exact_set's numbers, and the flutter solver's Mach derivative of them (forward
    # differences) agrees with central differences
    from twbrs.aero import exact_source
    from twbrs.aero.mach_table import indicial_table

    machs = np.array([0.01, 0.0337, 0.2375, 0.4411, 0.7931, 0.85])
    a0, amp, expo = exact_source.exact_coefficients(machs)
    for i, M in enumerate(machs):
        s = exact_source.exact_set(float(M))
        fs = list(s.functions().values())
        assert np.array_equal(amp[i], [f.amplitudes for f in fs])
        assert np.array_equal(expo[i], fs[0].exponents)
        assert np.array_equal(a0[i], [f.asymptote for f in fs])
    table = indicial_table("exact")
    m = machs[1:-1]
    d = table(m + 1e-30j).imag / 1e-30
    h = 1e-5 * m[:, None]
    central = (table(m * (1 + 1e-5)) - table(m * (1 - 1e-5))) / (2 * h)
    assert np.allclose(d, central, rtol=0, atol=1e-4 * np.abs(central).max())


@pytest.mark.parametrize("name", ["goland", "composite-cas", "barmby-40A-1", "barmby-13"])
def test_right_half_plane_counts_match_the_dense_spectra(name):
    # the argument principle on det T (docs/flutter.md §3.4) against dense eigenvalues of A, below and above the
    # critical point, with the structural branches divided out; without them, two lightly damped modes within one
    # frequency step (composite-cas: a mode without aerodynamic load on the axis next to a loaded one) hide their
    # phase turns and the count comes out too high (a false alarm that a dense solve clears), never too low
    from twbrs.eigentrack import rhp_counts, stacked
    from twbrs.flutter import track_nearest

    b = SystemBuilder(cases.load(name))
    lo, hi = default_mach_range(b.case)
    fam = b.family(lo, hi)
    omega = b.modes.omega
    scale = float(omega.max())
    machs = np.linspace(lo, hi, 9)
    blocks = fam.blocks(machs)
    C, rate, _, _ = stacked(blocks)
    dense, known, prev = [], [], 1j * omega
    for i in range(machs.size):
        ev = np.linalg.eigvals(blocks.matrix(i))
        dense.append(int(np.count_nonzero(ev.real > 1e-9 * scale)))
        z = ev[(ev.imag >= 0) & (np.abs(ev[:, None] + rate[i][None]).min(axis=1) > 1e-7 * rate[i].min())]
        prev = track_nearest(prev, z)
        known.append(prev)
    counts, ok = rhp_counts(C, rate, np.array(known), 1e-9 * scale, 1e-7 * scale)
    assert ok.all()
    assert counts.tolist() == dense
    assert max(dense) > 0  # the check sees an unstable point
    bare, ok = rhp_counts(C, rate, np.full((machs.size, 1), np.nan + 0j), 1e-9 * scale, 1e-7 * scale)
    assert (bare[ok] >= np.array(dense)[ok]).all()
    # the same counts from the coefficients in the rows' own basis (docs/flutter.md §3.5)
    from twbrs.eigentrack import in_basis, row_basis

    Q = row_basis(C)
    W = in_basis(C, Q)
    assert W is not None and W.shape[2] < C.shape[2]
    counts_w, ok_w = rhp_counts(W, rate, np.array(known), 1e-9 * scale, 1e-7 * scale, Q)
    assert ok_w.all() and counts_w.tolist() == dense


def _rational_at(name, M):
    """(stacked C, rate, dC, drate) at Mach M (complex step) and the dense eigenvalues of A there."""
    from twbrs.eigentrack import STEP, stacked

    b = SystemBuilder(cases.load(name))
    lo, hi = default_mach_range(b.case)
    fam = b.family(lo, hi)
    C, rate, dC, drate = stacked(fam.blocks(np.array([M]) + 1j * STEP))
    return b, fam, (C, rate, dC, drate)


@pytest.mark.parametrize("name", ["goland", "barmby-13"])
def test_newton_in_the_core_lands_on_dense_eigenvalues_with_their_mach_derivative(name):
    # the Rust Newton on T (docs/flutter.md §3.2) against numpy's dense eigenvalues of A: the eigenvalues to 1e-10
    # of the largest frequency, dλ/dM against a central difference of the dense eigenvalues (h = 1e-5, error
    # O(h²) ≈ 1e-8 relative); with and without the row basis (§3.5)
    from twbrs.eigentrack import RationalProblem, batch_newton, in_basis, row_basis

    M, h = 0.4, 1e-5
    b, fam, (C, rate, dC, drate) = _rational_at(name, M)
    scale = float(b.modes.omega.max())

    def dense(mach):
        return np.linalg.eigvals(fam.state_matrix(mach))

    ev = dense(M)
    targets = np.array([ev[np.argmin(np.abs(ev - 1j * w))] for w in b.modes.omega])
    start = targets + 1e-3 * scale * (1 - 1j)
    T = RationalProblem(C[0], rate[0], b.modes.omega.size).T(start)
    x0 = np.linalg.svd(T)[2][:, -1, :].conj()
    Q = row_basis(C, dC)
    W, dW = in_basis(C, Q), in_basis(dC, Q)
    runs = [
        batch_newton(C, rate, start[None], x0[None], 1e-7 * scale, 20, (dC, drate)),
        batch_newton(W, rate, start[None], x0[None], 1e-7 * scale, 20, (dW, drate), Q),
    ]
    up, down = dense(M + h), dense(M - h)
    for lam, x, ok, d in runs:
        assert ok.all()
        assert np.abs(lam[0] - targets).max() < 1e-10 * scale
        assert np.allclose(np.linalg.norm(x[0], axis=1), 1.0)
        fd = np.array([(up[np.argmin(np.abs(up - t))] - down[np.argmin(np.abs(down - t))]) / (2 * h) for t in targets])
        assert np.abs(d[0] - fd).max() < 1e-6 * np.abs(fd).max()
    assert np.abs(runs[0][0] - runs[1][0]).max() < 1e-10 * scale


def test_row_basis_holds_the_rows_or_is_refused():
    # docs/flutter.md §3.5: the stacked rows of goland's C and C_M over its Mach range in 5 directions, to round-off;
    # rows that span every direction give no basis; a row outside the basis is refused by in_basis
    from twbrs.eigentrack import STEP, in_basis, row_basis, stacked

    b = SystemBuilder(cases.load("goland"))
    lo, hi = default_mach_range(b.case)
    C, _, dC, _ = stacked(b.family(lo, hi).blocks(np.linspace(lo, hi, 41) + 1j * STEP))
    Q = row_basis(C, dC)
    assert Q.shape == (5, 49)
    assert np.allclose(Q @ Q.T, np.eye(5), atol=1e-14)
    for A in (C, dC):
        W = in_basis(A, Q)
        assert W is not None
        assert (np.linalg.norm(A - W @ Q, axis=(1, 2)) / np.linalg.norm(A, axis=(1, 2))).max() < 1e-14
    rng = np.random.default_rng(5)
    assert row_basis(rng.standard_normal((3, 50, 49))) is None
    other = C.copy()
    other[7, 3] += 1e-6 * np.linalg.norm(C[7]) * rng.standard_normal(49)
    assert in_basis(other, Q) is None


def test_the_core_refuses_bad_rational_input():
    from twbrs import _core

    C, rate = np.zeros((2, 6, 4)), np.ones((2, 2))
    lam, x = np.zeros((2, 1), complex), np.ones((2, 1, 2), complex)
    with pytest.raises(ValueError, match="tol"):
        _core.rational_newton(C, rate, lam, x, 0.0)
    with pytest.raises(ValueError, match="max_iter"):
        _core.rational_newton(C, rate, lam, x, 1e-8, 0)
    with pytest.raises(ValueError, match="C must have shape"):
        _core.rational_newton(np.zeros((2, 5, 4)), rate, lam, x, 1e-8)
    with pytest.raises(ValueError, match="lam, x"):
        _core.rational_newton(C, rate, lam, np.ones((2, 1, 3), complex), 1e-8)
    with pytest.raises(ValueError, match="dc"):
        _core.rational_newton(C, rate, lam, x, 1e-8, 12, None, rate)
    with pytest.raises(ValueError, match="entry"):
        _core.rational_det_phase(C, rate, np.array([2]), np.zeros((1, 3), complex))
    with pytest.raises(ValueError, match="basis"):
        _core.rational_det_phase(C, rate, np.array([0]), np.zeros((1, 3), complex), np.zeros((4, 5)))


@pytest.mark.parametrize("name, over", [("goland", {}), ("goland", {"model.indicial": "paper"}), ("barmby-13", {})])
def test_an_untracked_crossing_is_found(monkeypatch, name, over):
    # the flutter mode is replaced by an aerodynamic root at the start: the counts below the (later) critical point
    # find the unstable untracked eigenvalue, which is followed back and refined (docs/flutter.md §4)
    import twbrs.flutter_tracking as ft

    case = cases.load(name, over)
    ref = flutter(case)
    i = int(np.searchsorted(ref.dataset.mach.values, ref.critical.mach))
    k = int(np.argmax(ref.dataset.eigenvalue_real.values[i]))
    branches = ft._structural_branches

    def without_the_flutter_mode(omega, cand):
        br = branches(omega, cand).copy()
        others = np.array([z for z in cand if np.min(np.abs(br - z)) > 1e-6 and z.imag > 1.0])
        br[k] = others[np.argmin(np.abs(others - br[k]))]
        return br

    monkeypatch.setattr(ft, "_structural_branches", without_the_flutter_mode)
    res = flutter(case)
    assert res.dataset.attrs["method"] == "tracking"
    assert res.dataset.attrs["eigen_solves"] > ref.dataset.attrs["eigen_solves"]
    assert res.critical.kind == ref.critical.kind == "flutter"
    assert res.critical.mach == pytest.approx(ref.critical.mach, abs=1e-9)


def test_unresolved_counts_are_settled_by_dense_solves(monkeypatch):
    # counts the argument principle could not resolve (docs/flutter.md §3.4) are decided by the dense spectrum there:
    # the same critical point, one dense solve more for each
    import twbrs.flutter_tracking as ft

    case = cases.load("goland", {"model.indicial": "paper"})
    ref = flutter(case)
    counts = ft.rhp_counts

    def unresolved_here_and_there(C, rate, known, off, tol, basis=None):
        cnt, ok = counts(C, rate, known, off, tol, basis)
        ok = ok.copy()
        if ok.size > 1:
            ok[[3, 5]] = False  # two grid points below the critical point
        else:
            ok[:] = False  # just below the critical point
        return cnt, ok

    monkeypatch.setattr(ft, "rhp_counts", unresolved_here_and_there)
    res = flutter(case)
    assert res.dataset.attrs["method"] == "tracking"
    assert res.dataset.attrs["eigen_solves"] == ref.dataset.attrs["eigen_solves"] + 3
    assert res.critical.mach == pytest.approx(ref.critical.mach, abs=1e-12)
    assert bool(res.dataset.full_spectrum[[3, 5]].all())
