"""Eigenvalues of the aeroelastic state matrix followed in Mach number without dense eigen-solves, and counted
without them (docs/flutter.md §3).

The lag rows of A are diagonal (−rate_j on the diagonal, inputs only from θ and θ̇), so eliminating the lag
states and θ̇ = λθ leaves, for every eigenvalue λ ≠ −rate_j of A, the m × m rational eigenproblem

    T(λ) θ = 0,   T(λ) = λ² I − λ A22 − A21 − Σ_j (GP_j + λ GR_j) / (λ + rate_j),
    GP_j = g_j M_t⁻¹ P_j,  GR_j = g_j M_t⁻¹ R_j

(blocks of ``system.StateBlocks``). Its solutions are exactly the eigenvalues of A other than the lag rates
themselves (docs/flutter.md §3), so a Newton step on T costs an (m + 1)-square solve instead of an n-square
one. Mach derivatives: from the bordered Newton matrix, [T, T_λ x; x₀ᴴ, 0] [x'; λ'] = [−T_M x; 0] (the same number
as yᴴ (dA/dM) x / yᴴ x for A's own left and right eigenvectors), with T_M from a complex-step evaluation of the
blocks (``MachFamily.blocks(M + ih)``). :func:`rhp_counts` gives the number of eigenvalues of A right of a
vertical line from the argument principle on det T. The Newton iterations and the determinant phases run in the
Rust core (``rust/src/rational.rs``); this module stacks the coefficients and does the bookkeeping.
"""

from __future__ import annotations

import numpy as np

from . import _core
from .system import StateBlocks

#: complex step for dA/dM (the blocks are real-analytic in M)
STEP = 1e-30


#: a direction of the coefficient rows is part of their basis when its singular value exceeds this fraction of
#: the largest (the Gram matrix resolves singular values down to ≈ 1e-8 of the largest)
BASIS_CUT = 1e-7
#: C = W Q must hold to this fraction of ||C|| at every Mach number (else the rows are kept as they are): a few
#: hundred times the round-off of the rows themselves (docs/flutter.md §3.5)
BASIS_RESIDUAL = 1e-14


def row_basis(*arrays: np.ndarray) -> np.ndarray | None:
    """An orthonormal basis Q (w, m²) of the rows of stacked coefficient arrays (B, 2 + 2L, m²) — C and its Mach
    derivative — each scaled by its own norm (docs/flutter.md §3.5); None where it would not make the rows at
    least twice shorter. The directions are the eigenvectors of the Gram matrix above ``BASIS_CUT``, refined by
    one step of subspace iteration (which removes what round-off in the Gram matrix mixed in from the null
    space); whether C = W Q holds is for :func:`in_basis` to check."""
    # three Mach numbers (the ends and the middle) span the rows here; in_basis checks them all
    rows = [a[[0, a.shape[0] // 2, -1]].reshape(-1, a.shape[-1]) for a in arrays]
    S = np.concatenate([r / max(float(np.linalg.norm(r)), 1e-300) for r in rows])
    ev, V = np.linalg.eigh(S.T @ S)
    keep = ev > BASIS_CUT**2 * ev[-1]
    if 2 * int(keep.sum()) > S.shape[1]:
        return None
    Q, _ = np.linalg.qr(S.T @ (S @ V[:, keep]))
    return np.ascontiguousarray(Q.T)


def in_basis(C: np.ndarray, basis: np.ndarray) -> np.ndarray | None:
    """The coefficients W (B, 2 + 2L, w) of C (B, 2 + 2L, m²) in the rows of ``basis``, C = W Q, or None where
    that leaves more than ``BASIS_RESIDUAL`` ||C_b|| at some Mach number b."""
    W = C @ basis.T
    res = np.linalg.norm(C - W @ basis, axis=(1, 2))
    return W if bool(np.all(res <= BASIS_RESIDUAL * np.linalg.norm(C, axis=(1, 2)))) else None


class RationalProblem:
    """T(λ) and its derivatives at one Mach number, each as one matrix product with the stacked coefficients

        C = [A21; A22; GP_1 … GP_L; GR_1 … GR_L]  (2 + 2L rows of m² entries):
        T(λ)   = λ² I + [−1, −λ, −c_j, −λ c_j] · C,                       c_j = 1 / (λ + rate_j)
        T_λ(λ) = 2λ I + [0, −1, c_j², −rate_j c_j²] · C
        T_M(λ) = [−1, −λ, −c_j, −λ c_j] · C_M + [0, 0, c_j² rate_j', λ c_j² rate_j'] · C

    With a row basis Q (w, m², :func:`row_basis`), C and C_M are held as their coefficients in it (2 + 2L rows of w
    entries, C = W Q), and each product is followed by one with Q.

    Attributes:
        C: (2 + 2L, w).  rate: (L,), 1/s.  dC, drate: their Mach derivatives (None without the complex step).
        basis: Q (w, m²) or None (then w = m²).
    """

    def __init__(
        self,
        C: np.ndarray,
        rate: np.ndarray,
        m: int,
        dC: np.ndarray | None = None,
        drate: np.ndarray | None = None,
        basis: np.ndarray | None = None,
    ) -> None:
        self.C, self.rate, self.m, self.dC, self.drate, self.basis = C, rate, m, dC, drate, basis
        self._diag = np.arange(m) * (m + 1)

    @classmethod
    def from_blocks(cls, blocks: StateBlocks, i: int = 0) -> RationalProblem:
        """From the blocks of A (batch entry ``i``); complex blocks carry the complex-step derivative."""
        C, rate, dC, drate = stacked(blocks)
        m = blocks.A21.shape[1]
        return cls(C[i], rate[i], m, None if dC is None else dC[i], None if drate is None else drate[i])

    def full(self) -> RationalProblem:
        """The same problem with the rows as m × m matrices (no basis)."""
        if self.basis is None:
            return self
        dC = None if self.dC is None else self.dC @ self.basis
        return RationalProblem(self.C @ self.basis, self.rate, self.m, dC, self.drate)

    def with_derivative(self, other: RationalProblem) -> RationalProblem:
        """This problem's coefficients with the Mach derivatives of ``other``, both as full rows."""
        a, b = self.full(), other.full()
        return RationalProblem(a.C, a.rate, a.m, b.dC, b.drate)

    def _coef(self, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = 1.0 / (lam[:, None] + self.rate[None, :])
        K = lam.size
        coef = np.empty((K, self.C.shape[0]), dtype=complex)
        coef[:, 0] = -1.0
        coef[:, 1] = -lam
        L = self.rate.size
        coef[:, 2 : 2 + L] = -c
        coef[:, 2 + L :] = -lam[:, None] * c
        return coef, c

    def T(self, lam: np.ndarray) -> np.ndarray:
        """T(λ) for each λ of ``lam`` (K,), shape (K, m, m)."""
        coef, _ = self._coef(lam)
        out = coef @ self.C
        if self.basis is not None:
            out = out @ self.basis
        out[:, self._diag] += (lam * lam)[:, None]
        return out.reshape(-1, self.m, self.m)

    def newton_derivative(
        self, lam: np.ndarray, x: np.ndarray, tol: float, max_iter: int = 12
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Newton for K eigenvalues at this Mach number (:func:`batch_newton` with one point) and dλ/dM at the
        solution (needs the complex-step blocks)."""
        assert self.dC is not None and self.drate is not None
        lam, x, ok, d = batch_newton(
            self.C[None],
            self.rate[None],
            np.asarray(lam)[None],
            np.asarray(x)[None],
            tol,
            max_iter,
            (self.dC[None], self.drate[None]),
            self.basis,
        )
        assert d is not None
        return lam[0], x[0], ok[0], d[0]


def batch_newton(
    C: np.ndarray,
    rate: np.ndarray,
    lam: np.ndarray,
    x: np.ndarray,
    tol: float,
    max_iter: int = 12,
    derivative: tuple[np.ndarray, np.ndarray] | None = None,
    basis: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Newton on the bordered systems [T(λ) x = 0, x₀ᴴx = 1] (x₀ the normalised starting vector) for K eigenvalues
    at each of B Mach numbers, every
    branch on its own (Rust core, ``rust/src/rational.rs``; docs/flutter.md §3.2).

    Args:
        C: stacked coefficients (B, 2 + 2L, m²).  rate: (B, L), 1/s.  lam: starting eigenvalues (B, K), 1/s.
        x: starting vectors (B, K, m).  tol: |Δλ| (1/s) below which, while contracting by 10, an eigenvalue has
            converged (quadratic convergence: λ is then far more accurate than ``tol``).
        max_iter: iterations before a branch is given up (a singular Newton matrix gives up at once).
        derivative: (dC, drate), the Mach derivatives of C and rate: then dλ/dM is returned as well, from the
            bordered system [T, T_λ x; x₀ᴴ, 0] [x'; λ'] = [−T_M x; 0] (T x = 0 and x₀ᴴx = 1 differentiated), T_M at
            the solution, the matrix of the last iteration (one correction of at most ``tol`` from it).
        basis: the row basis Q (w, m²) in which C and dC are given (shape (B, 2 + 2L, w)), or None.
    Returns:
        (λ, x, converged, dλ/dM or None), shapes (B, K), (B, K, m) with unit-norm vectors, (B, K), (B, K).
    """
    dC, drate = derivative if derivative is not None else (None, None)
    return _core.rational_newton(
        np.ascontiguousarray(C, dtype=float),
        np.ascontiguousarray(rate, dtype=float),
        np.ascontiguousarray(lam, dtype=complex),
        np.ascontiguousarray(x, dtype=complex),
        float(tol),
        int(max_iter),
        None if dC is None else np.ascontiguousarray(dC, dtype=float),
        None if drate is None else np.ascontiguousarray(drate, dtype=float),
        None if basis is None else np.ascontiguousarray(basis, dtype=float),
    )


def stacked(blocks: StateBlocks) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The stacked coefficients C (B, 2 + 2L, m²) and rates (B, L) of the rational problem at every Mach number
    of a batch of blocks, and for complex (complex-step) blocks their Mach derivatives (else None)."""
    B, L, m, _ = blocks.P.shape
    mi, g = blocks.mass_inverse, blocks.gain[:, :, None, None]
    P, R = blocks.P, blocks.R
    C = np.empty((B, 2 + 2 * L, m * m), dtype=np.result_type(blocks.A21, blocks.A22, P, R, g))
    C[:, 0] = blocks.A21.reshape(B, m * m)
    C[:, 1] = blocks.A22.reshape(B, m * m)
    for rows, X in ((slice(2, 2 + L), P), (slice(2 + L, None), R)):
        # g_j M_t⁻¹ X_j for every Mach number and lag as one (m × m)·(m × B·L·m) product
        MX = (mi @ X.transpose(2, 0, 1, 3).reshape(m, -1)).reshape(m, B, L, m).transpose(1, 2, 0, 3)
        C[:, rows] = (g * MX).reshape(B, L, m * m)
    if np.iscomplexobj(C):
        return C.real.copy(), blocks.rate.real.copy(), C.imag / STEP, blocks.rate.imag / STEP
    return C, blocks.rate, None, None


def static_determinants(blocks: StateBlocks) -> np.ndarray:
    """det T(0) at every Mach number of a batch of blocks, shape (B,): T(0) = −A21 − Σ_j g_j M_t⁻¹ P_j / rate_j."""
    mi = blocks.mass_inverse
    w = blocks.gain / blocks.rate  # (B, L)
    lag = np.einsum("bl,blij->bij", w, blocks.P)
    T0 = -blocks.A21 - np.einsum("ij,bjk->bik", mi, lag)
    return np.linalg.det(T0.real)


# --------------------------------------------------------------------------------------------------------------
# How many eigenvalues of A lie right of Re λ = off: the argument principle on det T (docs/flutter.md §3.4)
# --------------------------------------------------------------------------------------------------------------

#: log-spaced and linearly spaced frequencies of the first pass along the contour
COUNT_LOG, COUNT_LIN = 16, 32
#: a phase step larger than this (rad) between two samples is resolved by subdivision
PHASE_STEP = np.pi / 3
#: subdivision rounds (each splits the unresolved steps eight-fold)
COUNT_ROUNDS = 6
#: samples of ||S(iω)|| over the whole imaginary axis (log-spaced, 0.05 r_min … 50 r_max)
SUP_SAMPLES = 32


def _t_values(C: np.ndarray, rate: np.ndarray, lam: np.ndarray, basis: np.ndarray | None) -> np.ndarray:
    """T(λ) at λ (B, P) for batch entry b of C (B, 2 + 2L, w) in the rows of ``basis`` (w = m² without one),
    shape (B, P, m, m): one real matrix product with the real and imaginary parts of the coefficient rows stacked
    (C is real)."""
    B, P = lam.shape
    L = rate.shape[1]
    m = round((C.shape[2] if basis is None else basis.shape[1]) ** 0.5)
    c = 1.0 / (lam[:, :, None] + rate[:, None, :])
    lc = lam[:, :, None] * c
    coef = np.empty((B, 2, P, 2 + 2 * L))
    coef[:, 0, :, 0] = -1.0
    coef[:, 1, :, 0] = 0.0
    coef[:, 0, :, 1] = -lam.real
    coef[:, 1, :, 1] = -lam.imag
    coef[:, 0, :, 2 : 2 + L] = -c.real
    coef[:, 1, :, 2 : 2 + L] = -c.imag
    coef[:, 0, :, 2 + L :] = -lc.real
    coef[:, 1, :, 2 + L :] = -lc.imag
    TT = coef.reshape(B, 2 * P, -1) @ C
    TT = (TT if basis is None else TT @ basis).reshape(B, 2, P, m, m)
    T = TT[:, 0] + 1j * TT[:, 1]
    T[:, :, np.arange(m), np.arange(m)] += (lam * lam)[:, :, None]
    return T


def _phase(
    C: np.ndarray,
    rate: np.ndarray,
    entry: np.ndarray,
    lam: np.ndarray,
    zeros: np.ndarray,
    weight: np.ndarray,
    basis: np.ndarray | None,
) -> np.ndarray:
    """arg det T(λ) − Σ_k weight_k arg(λ − z_k) at λ (Q, P) (mod 2π), row q at batch entry ``entry[q]``: the phase
    of det T with the known zeros z (Q, Z) divided out, which is smooth near them (det T's phase from the LU
    factors in the Rust core)."""
    det = _core.rational_det_phase(
        C, rate, np.ascontiguousarray(entry, dtype=np.int64), np.ascontiguousarray(lam), basis
    )
    return det - (weight[:, None, :] * np.angle(lam[:, :, None] - zeros[:, None, :])).sum(axis=2)


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2.0 * np.pi) - np.pi


def rhp_counts(
    C: np.ndarray, rate: np.ndarray, known: np.ndarray, off: float, tol: float, basis: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The number of eigenvalues of A with Re λ > off at each of B Mach numbers, from the argument principle on
    det T (docs/flutter.md §3.4), without an eigen-solve of A.

    det(λI − A) = det T(λ) Π_j (λ + rate_j)^m, and every rate_j > 0, so the eigenvalues of A right of the line
    Re λ = off are the zeros of det T there. With T = λ²I − λA22 − B − S(λ), B = A21 + Σ GR_j,
    S(λ) = Σ_j (GP_j − rate_j GR_j)/(λ + rate_j), every such zero has |λ − off| < Ω when
    (Ω ||A22|| + ||B|| + sup_{Re λ ≥ 0} ||S||)/Ω² ≤ ½ (Frobenius norms; the sup of the analytic S over the
    half-plane is its sup on the imaginary axis, sampled at ``SUP_SAMPLES`` frequencies and doubled). On the half
    circle |λ − off| = Ω, T/λ² = I − E with ||E|| ≤ ½, so arg det(T/λ²) = Σ arg μ_i (μ_i its eigenvalues, all in
    |μ − 1| ≤ ½) changes continuously there; the count is

        N = m − [Δ_seg arg det T − Σ_i arg μ_i(off + iΩ)] / π,

    Δ_seg the change of arg det T along the segment off + iω, 0 ≤ ω ≤ Ω (T is real: the lower half mirrors it).
    The phase is sampled at ``COUNT_LOG`` + ``COUNT_LIN`` frequencies and every step larger than ``PHASE_STEP`` is
    subdivided; the ``known`` zeros (the tracked branches, which lie close to the axis) are divided out of det T
    and their phase added back exactly, so that only the untracked zeros, which are far from the axis, shape the
    sampled phase.

    Args:
        C: stacked coefficients (B, 2 + 2L, m²).  rate: (B, L).  known: zeros of det T (B, K) in the upper
            half-plane or on the real axis (their conjugates are implied), nan for none.
        off: the line Re λ = off (1/s).  tol: two known zeros closer than this are one.
        basis: the row basis Q (w, m²) in which C is given (B, 2 + 2L, w), or None. Q's rows are orthonormal,
            so the norms below are those of the rows' coefficients.

    Returns:
        (counts (B,) int, resolved (B,) bool): where ``resolved`` is false (a phase step that subdivision did not
        resolve, a count that is not an integer) the count is not to be trusted.
    """
    B = C.shape[0]
    m = round((C.shape[2] if basis is None else basis.shape[1]) ** 0.5)
    L = rate.shape[1]
    # the known zeros with their conjugates, each distinct zero once
    up = np.where(np.isfinite(known), known, np.nan + 0j)
    K = up.shape[1]
    wk = np.isfinite(up).astype(float)
    for a in range(1, K):
        dup = (np.abs(up[:, :a] - up[:, a : a + 1]) < tol).any(axis=1)
        wk[dup, a] = 0.0
    zeros = np.concatenate([up, up.conj()], axis=1)
    weight = np.concatenate([wk, wk * (np.abs(up.imag) > tol)], axis=1)
    zeros = np.where(weight > 0.0, zeros, 0.0)
    # radius Ω of the half disc that holds every zero right of the line
    A22, GP, GR = C[:, 1], C[:, 2 : 2 + L], C[:, 2 + L :]
    b_norm = np.linalg.norm(C[:, 0] + GR.sum(axis=1), axis=1)
    a_norm = np.linalg.norm(A22, axis=1)
    ws = np.geomspace(0.05 * rate.min(axis=1), 50.0 * rate.max(axis=1), SUP_SAMPLES, axis=1)
    den = ws[:, :, None] ** 2 + rate[:, None, :] ** 2  # 1/(iω + r) = (r − iω)/(ω² + r²)
    c = np.concatenate([rate[:, None, :] / den, -ws[:, :, None] / den], axis=1)
    S = c @ (GP - rate[:, :, None] * GR)  # real parts, then imaginary parts, of S(iω)
    s_sup = np.sqrt((S[:, :SUP_SAMPLES] ** 2 + S[:, SUP_SAMPLES:] ** 2).sum(axis=2)).max(axis=1)
    omega = a_norm + np.sqrt(a_norm**2 + 2.0 * (b_norm + 2.0 * s_sup))
    # the phase along the segment: first pass, then subdivision of the large steps
    w = np.concatenate(
        [
            np.zeros((B, 1)),
            np.geomspace(0.02 * rate.min(axis=1), 0.05 * omega, COUNT_LOG, axis=1),
            np.linspace(0.05 * omega, omega, COUNT_LIN + 1, axis=1)[:, 1:],
        ],
        axis=1,
    )
    C, rate = np.ascontiguousarray(C, dtype=float), np.ascontiguousarray(rate, dtype=float)
    ph = _phase(C, rate, np.arange(B), off + 1j * w, zeros, weight, basis)
    step = _wrap(np.diff(ph, axis=1))
    big = np.abs(step) > PHASE_STEP
    turn = np.where(big, 0.0, step).sum(axis=1)
    resolved = np.ones(B, dtype=bool)
    bi, ii = np.nonzero(big)
    lo_w, hi_w = w[bi, ii], w[bi, ii + 1]
    t = np.linspace(0.0, 1.0, 9)
    for k in range(COUNT_ROUNDS):
        if bi.size == 0:
            break
        sub = lo_w[:, None] + (hi_w - lo_w)[:, None] * t[None, :]  # (Q, 9)
        st = _wrap(np.diff(_phase(C, rate, bi, off + 1j * sub, zeros[bi], weight[bi], basis), axis=1))  # (Q, 8)
        ok = np.abs(st) <= PHASE_STEP
        if k == COUNT_ROUNDS - 1:
            # a single zero next to the segment turns the phase by less than π across a step; more is unresolved
            ok |= np.abs(st) < 2.0 * PHASE_STEP
            resolved[bi[(~ok).any(axis=1)]] = False
            ok[:] = True
        np.add.at(turn, bi, np.where(ok, st, 0.0).sum(axis=1))
        q, j = np.nonzero(~ok)
        bi, lo_w, hi_w = bi[q], sub[q, j], sub[q, j + 1]
    # the known zeros' phase along the segment, exactly (arg(λ − z) turns by less than π along a straight line)
    top = off + 1j * omega
    turn += (weight * np.angle((top[:, None] - zeros) / (off - zeros + 0j))).sum(axis=1)
    # the half circle: eigenvalues of T/λ² at its upper end, all within ½ of 1
    mu = np.linalg.eigvals(_t_values(C, rate, top[:, None], basis)[:, 0] / (top * top)[:, None, None])
    resolved &= np.all(np.abs(mu - 1.0) < 1.0, axis=1)
    n = m - (turn - np.angle(mu).sum(axis=1)) / np.pi
    counts = np.round(np.where(np.isfinite(n), n, 0.0)).astype(int)  # a singular T on the line gives NaN
    resolved &= np.abs(n - counts) < 0.1
    return counts, resolved
