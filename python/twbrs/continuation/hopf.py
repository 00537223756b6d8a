"""The Hopf point of the equilibrium x = 0 and its first Lyapunov coefficient (docs/continuation.md §2–§3).

At the Hopf point p_H the state matrix A has the simple pair λ = ±iω (here the one that crosses: the flutter
eigenvalue of ``twbrs.flutter``), with right and left eigenvectors A q = iω q, Aᵀ p = −iω p normalised as
⟨q, q⟩ = 1, ⟨p, q⟩ = 1 (⟨u, v⟩ = ūᵀ v; Kuznetsov 2004, §3.5 and §5.4). The first Lyapunov coefficient is
Kuznetsov's Eq. (5.39) (the n-dimensional form of Eq. (3.20)):

    l1 = 1/(2ω) Re[⟨p, C(q, q, q̄)⟩ − 2⟨p, B(q, A⁻¹ B(q, q̄))⟩ + ⟨p, B(q̄, (2iω I − A)⁻¹ B(q, q))⟩]

with B, C the symmetric bilinear and trilinear forms of the field (``fields.packed_bilinear``/``trilinear`` for
the wing). l1 < 0: supercritical (a stable cycle for p beyond p_H where Re λ > 0), l1 > 0: subcritical (an
unstable cycle on the side where the equilibrium is stable). On the centre manifold x ≈ z q + z̄ q̄ with
ż = λ(p) z + c1 z|z|², Re c1 = ω l1, so the cycle has |z|² = −Re λ′(p_H)(p − p_H)/(ω l1) and a linear output
y = c·x the amplitude a² = 4 |c·q|² |z|² (the ``amplitude_coefficient``, a² per unit p − p_H).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._blas import one_thread
from .._checks import TwbrsInputError, fmt
from .fields import Family, Problem

#: Relative step of the central difference of A in the parameter
PARAMETER_STEP = 1e-6


@dataclass(frozen=True)
class HopfPoint:
    """A Hopf point of the equilibrium and its first Lyapunov coefficient (module docstring).

    Attributes:
        parameter: the parameter's name.  value: p_H.  omega: ω, rad per unit time.  period: 2π/ω.
        eigenvalue: the critical eigenvalue at p_H (real part ~ 0).  derivative: dλ/dp at p_H (⟨p, A′ q⟩).
        l1: the first Lyapunov coefficient (Kuznetsov normalisation; its size depends on the state's units, its
            sign does not).  kind: "supercritical" (l1 < 0), "subcritical" (l1 > 0) or "degenerate".
        terms: the three brackets ⟨p, C(q,q,q̄)⟩, ⟨p, B(q, A⁻¹B(q,q̄))⟩, ⟨p, B(q̄, (2iωI − A)⁻¹B(q,q))⟩.
        amplitude_coefficient: per output name, a² / (p − p_H) of the small cycle (module docstring).
        resonance: min_j |λ_j − 2iω| / ω over the other eigenvalues (near 0: a 1:2 resonance, where the
            normal form holds only very near p_H).
        q, p: the eigenvectors.  reference: for the wing, the flutter solution's critical Mach number.
        iterations: Newton iterations of the location (Re λ(p) = 0).
    """

    parameter: str
    value: float
    omega: float
    period: float
    eigenvalue: complex
    derivative: complex
    l1: float
    kind: str
    terms: tuple[complex, complex, complex]
    amplitude_coefficient: dict[str, float]
    resonance: float
    q: np.ndarray = field(repr=False)
    p: np.ndarray = field(repr=False)
    reference: float | None = None
    iterations: int = 0

    @property
    def side(self) -> float:
        """+1 when the cycles exist for p > p_H, −1 for p < p_H (the sign of −Re λ′/l1)."""
        return float(np.sign(-self.derivative.real / self.l1)) if self.l1 != 0 else 1.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (complex numbers as [re, im])."""

        def c(z: complex) -> list[float]:
            return [float(z.real), float(z.imag)]

        return {
            "parameter": self.parameter,
            "value": self.value,
            "omega": self.omega,
            "frequency_hz": self.omega / (2 * math.pi),
            "period": self.period,
            "eigenvalue": c(self.eigenvalue),
            "derivative": c(self.derivative),
            "l1": self.l1,
            "kind": self.kind,
            "terms": [c(t) for t in self.terms],
            "amplitude_coefficient": dict(self.amplitude_coefficient),
            "resonance": self.resonance,
            "reference": self.reference,
            "iterations": self.iterations,
        }


def _eig(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import scipy.linalg

    with one_thread():
        return scipy.linalg.eig(a, left=True, right=True)


def critical_pair(a: np.ndarray, guess: complex) -> tuple[complex, np.ndarray, np.ndarray, np.ndarray]:
    """The eigenvalue of ``a`` nearest ``guess`` (taken in the upper half-plane), its right and left eigenvectors
    q, p with ⟨q, q⟩ = 1 and ⟨p, q⟩ = 1, and all eigenvalues."""
    ev, vl, vr = _eig(a)
    target = complex(guess.real, abs(guess.imag))
    i = int(np.argmin(np.abs(ev - target)))
    lam = complex(ev[i])
    if lam.imag < 0:  # the conjugate of the pair: take the upper one
        lam = lam.conjugate()
        q, p = np.conj(vr[:, i]), np.conj(vl[:, i])
    else:
        q, p = vr[:, i], vl[:, i]
    q = q / np.linalg.norm(q)
    p = p / np.conj(np.vdot(p, q))
    return lam, q, p, ev


def first_lyapunov(
    problem: Problem, omega: float, q: np.ndarray, p: np.ndarray
) -> tuple[float, tuple[complex, complex, complex]]:
    """l1 of Kuznetsov 2004, Eq. (5.39) (module docstring) and its three brackets."""
    import scipy.linalg

    A = problem.A
    n = A.shape[0]
    qb = np.conj(q)
    t1 = complex(np.vdot(p, problem.trilinear(q, q, qb)))
    h11 = scipy.linalg.solve(A, problem.bilinear(q, qb))
    t2 = complex(np.vdot(p, problem.bilinear(q, h11)))
    h20 = scipy.linalg.solve(2j * omega * np.eye(n) - A, problem.bilinear(q, q))
    t3 = complex(np.vdot(p, problem.bilinear(qb, h20)))
    return float((t1 - 2.0 * t2 + t3).real / (2.0 * omega)), (t1, t2, t3)


def _parameter_step(value: float) -> float:
    return PARAMETER_STEP * max(abs(value), 1e-3)


def eigen_derivative(family: Family, value: float, q: np.ndarray, p: np.ndarray) -> complex:
    """dλ/dp = ⟨p, (∂A/∂p) q⟩ / ⟨p, q⟩ (first-order perturbation of a simple eigenvalue), ∂A/∂p by central
    differences of the assembled A."""
    h = _parameter_step(value)
    da = (family.at(value + h).A - family.at(value - h).A) / (2.0 * h)
    return complex(np.vdot(p, da @ q) / np.vdot(p, q))


def find_hopf(
    family: Family,
    guess: float,
    eigenvalue_guess: complex,
    *,
    tolerance: float = 1e-11,
    max_iterations: int = 20,
    reference: float | None = None,
) -> HopfPoint:
    """Locate Re λ(p) = 0 for the eigenvalue that continues ``eigenvalue_guess`` at ``guess`` (Newton with
    dλ/dp, :func:`eigen_derivative`), and compute l1 there (:func:`first_lyapunov`)."""
    value = float(guess)
    lam_prev = complex(eigenvalue_guess)
    it = 0
    for it in range(1, max_iterations + 1):  # noqa: B007 - the count is reported
        lam, q, p, _ = critical_pair(family.at(value).A, lam_prev)
        d = eigen_derivative(family, value, q, p)
        if d.real == 0.0:
            raise TwbrsInputError(
                f"Hopf point near {family.parameter} = {fmt(value)}: the critical eigenvalue {lam:.6g} does not cross "
                "the imaginary axis (d Re λ / dp = 0): no Hopf bifurcation to start from"
            )
        step = -lam.real / d.real
        value += step
        lam_prev = lam + d * step
        if abs(step) <= tolerance * max(1.0, abs(value)):
            break
    else:
        raise TwbrsInputError(
            f"Hopf point: Newton on Re λ({family.parameter}) = 0 did not converge from {family.parameter} = "
            f"{fmt(guess)} in {max_iterations} iterations (last {fmt(value)})"
        )
    prob = family.at(value)
    lam, q, p, ev = critical_pair(prob.A, lam_prev)
    d = eigen_derivative(family, value, q, p)
    omega = lam.imag
    if not omega > 0:
        raise TwbrsInputError(
            f"{family.parameter} = {fmt(value)}: the critical eigenvalue {lam:.6g} is real (a static divergence), "
            "not a Hopf point: there is no periodic orbit to continue"
        )
    others = np.delete(ev, np.argmin(np.abs(ev - lam)))
    resonance = float(np.min(np.abs(others - 2j * omega)) / omega) if others.size else math.inf
    if resonance < 1e-9 or float(np.min(np.abs(ev))) < 1e-12 * omega:
        raise TwbrsInputError(
            f"Hopf point at {family.parameter} = {fmt(value)}: A has an eigenvalue at 0 or at 2iω = {2 * omega:.6g}i "
            "(a resonant Hopf point); the first Lyapunov coefficient is not defined"
        )
    l1, terms = first_lyapunov(prob, omega, q, p)
    scale = (abs(terms[0]) + 2 * abs(terms[1]) + abs(terms[2])) / (2 * omega)
    if not math.isfinite(l1):
        raise TwbrsInputError(f"Hopf point at {family.parameter} = {fmt(value)}: l1 is not finite")
    kind = "degenerate" if abs(l1) <= 1e-9 * scale or scale == 0.0 else ("supercritical" if l1 < 0 else "subcritical")
    cq = family.output_matrix @ q
    coef = {
        name: (4.0 * abs(cq[i]) ** 2 * (-d.real) / (omega * l1) if l1 != 0 else math.inf)
        for i, name in enumerate(family.output_names)
    }
    return HopfPoint(
        parameter=family.parameter,
        value=value,
        omega=float(omega),
        period=float(2 * math.pi / omega),
        eigenvalue=lam,
        derivative=d,
        l1=l1,
        kind=kind,
        terms=terms,
        amplitude_coefficient=coef,
        resonance=resonance,
        q=q,
        p=p,
        reference=reference,
        iterations=it,
    )
