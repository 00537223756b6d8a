"""Floquet multipliers of a computed cycle and their classification (docs/continuation.md §5–§6).

The multipliers are the eigenvalues of the monodromy matrix of the discrete map (N RK4 steps of T/N, the exact
tangent-linear derivative), computed once per converged point with ``scipy.linalg.eig``. Each is labelled:

* ``trivial`` — the multiplier 1 of the phase direction: among those within ``TRIVIAL_WINDOW`` of 1, the one whose
  Floquet vector is closest in direction (metric W) to f(x₀); its distance from 1 is reported.
* ``in-plane`` (the wing; ``neutral`` for a :class:`~twbrs.continuation.VectorField` with ``neutral`` states) —
  more than half of the Floquet vector's structural energy in the modes the air does not load. Without
  structural damping they lie on or within ~1e-3 of the unit circle whatever the flutter cycle does; they are
  reported apart (their largest modulus per point) and take no part in the stability or bifurcation tests.
* ``regular`` — every other multiplier.

What decides the stability and the test functions (``counted``): every regular multiplier, and every *real*
in-plane multiplier. An undamped in-plane mode that only rides along keeps its oscillation: a complex pair
e^{±iω T} on (or within the coupling's ~1e-3 of) the circle, left out. A real multiplier is no such oscillation:
the in-plane motion is locked to the cycle (near the 2:1 resonance of mode 3 with the flutter frequency a pair
meets on the real axis, or a regular multiplier's Floquet vector turns into the in-plane modes as the cycle hands
them its energy), and its modulus is a true growth or decay per period. Leaving it out made the saddle part of the
default wing's branch between its folds (1.005–1.073 M_cr, docs/dynamics.md §6) "stable" over 1.005–1.009 and
reported a spurious Neimark–Sacker point where the unstable multiplier (1.0035, real) changed label
(docs/continuation.md §6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._blas import one_thread

#: The trivial multiplier is looked for within this distance of 1
TRIVIAL_WINDOW = 1e-2

#: Share of the structural energy in the neutral (in-plane) modes above which a Floquet vector is one of theirs
NEUTRAL_SHARE = 0.5


@dataclass(frozen=True)
class Floquet:
    """The multipliers of one cycle, sorted by modulus (largest first), with their labels.

    Attributes:
        multipliers: complex (n,).  kinds: "trivial", the family's neutral label, or "regular" (n,).
        neutral_fraction: share of each Floquet vector's structural energy in the neutral modes (n,).
        trivial_error: |μ_trivial − 1|.  alignment: |cos| between the trivial vector and f(x₀) (metric W).
    """

    multipliers: np.ndarray
    kinds: np.ndarray
    neutral_fraction: np.ndarray
    trivial_error: float
    alignment: float

    @property
    def regular(self) -> np.ndarray:
        return self.multipliers[self.kinds == "regular"]

    @property
    def counted_mask(self) -> np.ndarray:
        """The multipliers that decide stability (module docstring): regular ones and real neutral ones."""
        neutral = (self.kinds != "regular") & (self.kinds != "trivial")
        return (self.kinds == "regular") | (neutral & (self.multipliers.imag == 0.0))

    @property
    def counted(self) -> np.ndarray:
        return self.multipliers[self.counted_mask]

    @property
    def outside(self) -> int:
        """Counted multipliers outside the unit circle (the unstable directions of the cycle)."""
        return int(np.sum(np.abs(self.counted) > 1.0))

    @property
    def stable(self) -> bool:
        return self.outside == 0

    @property
    def neutral(self) -> np.ndarray:
        """The neutral (in-plane) multipliers left out of the stability: the complex ones."""
        return self.multipliers[(self.kinds != "regular") & (self.kinds != "trivial") & ~self.counted_mask]

    @property
    def neutral_max_modulus(self) -> float:
        nm = self.neutral
        return float(np.max(np.abs(nm))) if nm.size else float("nan")

    def regular_modulus(self, index: int) -> float:
        """The ``index``-th largest modulus of the counted multipliers (0 if there are not that many): the test
        function of a multiplier crossing the unit circle."""
        mod = np.sort(np.abs(self.counted))[::-1]
        return float(mod[index]) if 0 <= index < mod.size else 0.0


def _weighted_cos(v: np.ndarray, f: np.ndarray, w: np.ndarray) -> float:
    num = abs(np.sum(w * np.conj(v) * f))
    den = np.sqrt(np.sum(w * np.abs(v) ** 2) * np.sum(w * f * f))
    return float(num / den) if den > 0 else 0.0


def analyse(
    monodromy: np.ndarray,
    flow_vector: np.ndarray | None,
    weights: np.ndarray,
    neutral_fraction,
    neutral_label: str,
    critical: int = 1,
) -> Floquet:
    """Eigen-decompose the monodromy and label the multipliers (module docstring).

    ``flow_vector``: f(x₀) (None at a Hopf point, where the ``critical`` = 2 multipliers nearest 1 — the pair
    e^{±iωT} — are the trivial ones).  ``neutral_fraction``: the family's function of the Floquet vectors.
    """
    import scipy.linalg

    with one_thread():
        mu, vec = scipy.linalg.eig(monodromy)
    order = np.argsort(-np.abs(mu), kind="stable")
    mu, vec = mu[order], vec[:, order]
    frac = np.asarray(neutral_fraction(vec), dtype=float)
    kinds = np.where(frac > NEUTRAL_SHARE, neutral_label, "regular").astype(object)
    dist = np.abs(mu - 1.0)
    if flow_vector is None:
        idx = np.argsort(dist)[:critical]
        kinds[idx] = "trivial"
        return Floquet(mu, kinds.astype(str), frac, float(np.max(dist[idx])), 1.0)
    cand = np.nonzero(dist < TRIVIAL_WINDOW)[0]
    if cand.size == 0:
        cand = np.array([int(np.argmin(dist))])
    cos = np.array([_weighted_cos(vec[:, i], flow_vector, weights) for i in cand])
    best = int(cand[int(np.argmax(cos))])
    kinds[best] = "trivial"
    return Floquet(mu, kinds.astype(str), frac, float(dist[best]), float(np.max(cos)))
