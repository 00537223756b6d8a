"""Linear 6-DOF Ritz model of the cantilevered Librescu–Song thin-walled box beam (paper Section 3.1).

Fields (paper Eq. 53, order of Eq. 56): u0, v0, w0 (shear-centre translations, m), θx, θy (cross-section
rotations, rad), φ (twist, rad), each expanded in N trial functions. The trial space is the paper's z^1…z^N
(Eq. 54); the basis used is ξ·P_j(2ξ − 1), ξ = z/L (``beam.polynomial_basis(N, 1)``), which spans the same space
with far better conditioning, so the Ritz solution is the same. Every field vanishes at the clamped root; the
paper's basis leaves φ'(0) free (free warping, docs/twb-beam.md §1). ``warping_restraint=True`` also imposes
φ'(0) = 0 by taking φ in the span of z^2…z^{N+1}.

Energies (linear part of paper Eqs. 7–13; docs/twb-beam.md §2–3):

* V = ½∫ eᵀ A e dz, e = [w0', θy + u0', θx + v0', θy', θx', φ', −φ''] (paper strains 1–7) and A the 7×7 block
  a[0:7, 0:7] of ``BoxSection.stiffness()`` with every coupling the section provides;
* T = ½∫ ṙᵀ B ṙ dz, r = [u0, v0, w0, θx, θy, φ, φ'], with B built from the b_i of paper Eq. (13) by
  substituting the linearised displacement field of Eq. (1) into Eq. (9) (``kinetic_density``). For the box
  only b1, b4, b5, b10, b11, b12 and b16 are non-zero and T reduces to docs/twb-beam.md §3.

Both matrices are symmetric, so the left and right eigenvectors of the paper's Eqs. (60)–(62) coincide: L = R.
Derivation and validation: docs/twb-beam.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.polynomial import Polynomial

from .._checks import TwbrsInputError, finite_array, fmt, in_range, integer, positive
from .materials import OrthotropicPly
from .modal import ModalBasis, gauss_points, polynomial_basis, sample_basis
from .model import REQUIRED, StructureEntry, register_structure
from .section import COUPLING_MODES, DIMENSION_MODES, BoxSection

if TYPE_CHECKING:  # pragma: no cover
    from .nonlinear import NonlinearForces

FIELDS = ("u0", "v0", "w0", "theta_x", "theta_y", "phi")
"""Field names in the unknown order of paper Eq. (56): η = [η_u; η_v; η_w; η_x; η_y; η_φ]."""

FIELD_UNITS = {"u0": "m", "v0": "m", "w0": "m", "theta_x": "rad", "theta_y": "rad", "phi": "rad"}
"""Units of the fields: translations of the shear centre (m), rotations of the section and twist (rad)."""

_U0, _V0, _W0, _TX, _TY, _PHI = range(6)

STRAIN_TERMS = (
    # (paper strain index − 1, field, z-derivative order, coefficient)
    (0, _W0, 1, 1.0),  # e1 = w0'
    (1, _TY, 0, 1.0),  # e2 = θy + u0'
    (1, _U0, 1, 1.0),
    (2, _TX, 0, 1.0),  # e3 = θx + v0'
    (2, _V0, 1, 1.0),
    (3, _TY, 1, 1.0),  # e4 = θy'
    (4, _TX, 1, 1.0),  # e5 = θx'
    (5, _PHI, 1, 1.0),  # e6 = φ'
    (6, _PHI, 2, -1.0),  # e7 = −φ''
)
"""The 7 linear generalised strains of paper Eq. (8) as sums of field derivatives."""

RATE_TERMS = tuple((f, f, 0, 1.0) for f in range(6)) + ((6, _PHI, 1, 1.0),)
"""Kinetic variables r = [u0, v0, w0, θx, θy, φ, φ'] as (index, field, z-derivative order, coefficient)."""


def kinetic_density(b: np.ndarray) -> np.ndarray:
    """Kinetic-energy density matrix B (7×7) with T = ½∫ ṙᵀ B ṙ dz, r = [u0, v0, w0, θx, θy, φ, φ'].

    From the linearised Eq. (1) (sin φ → φ, cos φ → 1): u = u0 − ȳφ, v = v0 + x̄φ, w = w0 + x̄θy + ȳθx − ω̄φ'
    with x̄ = x + n dy/ds, ȳ = y − n dx/ds, ω̄ = F_w + n a. Integrating ρ(u̇² + v̇² + ẇ²) through the wall
    (∫ρ n dn = 0, as paper Eq. 13 implies) and round the contour gives the b_i of Eq. (13):
    ∮∫ρ{ȳ, x̄, ω̄} = {b2, b3, b7}, ∮∫ρ{ȳ², x̄², x̄ȳ} = {b4 + b12, b5 + b11, b6 − b13},
    ∮∫ρ{ȳω̄, x̄ω̄, ω̄²} = {b8 − b14, b9 + b15, b10 + b16}. These reproduce I1…I6 of Eq. (12) and I7 up to its
    overall sign (docs/twb-beam.md §3).

    Args:
        b: inertia terms, shape (17,), b[i] = b_i of paper Eq. (13) (kg/m · m^k).

    Returns:
        B (7×7), units kg/m, kg, kg m accordingly.
    """
    B = np.zeros((7, 7))
    B[0, 0] = B[1, 1] = B[2, 2] = b[1]
    B[3, 3] = b[4] + b[12]
    B[4, 4] = b[5] + b[11]
    B[5, 5] = b[4] + b[5] + b[11] + b[12]
    B[6, 6] = b[10] + b[16]
    for i, j, value in (
        (0, 5, -b[2]),  # u̇0 φ̇
        (1, 5, b[3]),  # v̇0 φ̇
        (2, 3, b[2]),  # ẇ0 θ̇x
        (2, 4, b[3]),  # ẇ0 θ̇y
        (2, 6, -b[7]),  # ẇ0 φ̇'
        (3, 4, b[6] - b[13]),  # θ̇x θ̇y
        (3, 6, -(b[8] - b[14])),  # θ̇x φ̇'
        (4, 6, -(b[9] + b[15])),  # θ̇y φ̇'
    ):
        B[i, j] = B[j, i] = value
    return B


ROUNDOFF = 1e-12
"""Off-diagonal entries of A and B below ROUNDOFF·√(X_ii X_jj) are treated as zero (see ``drop_roundoff``)."""


def drop_roundoff(X: np.ndarray) -> np.ndarray:
    """Copy of the symmetric positive semi-definite X with off-diagonal entries |X_ij| ≤ ROUNDOFF·√(X_ii X_jj)
    set to 0.

    Contour quadrature leaves terms that vanish by symmetry (b2, b3, b6…b9, b13…b15 of the box, a56 at ±90°, the
    "full"-mode zeros) at ≈1e-16 of their Cauchy–Schwarz scale √(X_ii X_jj) (docs/section.md §4). Zeroing them
    keeps decoupled field groups exactly decoupled, so e.g. lag modes carry exactly zero v0 and φ.
    """
    scale = np.sqrt(np.abs(np.outer(np.diag(X), np.diag(X))))
    out = np.where(np.abs(X) <= ROUNDOFF * scale, 0.0, X)
    np.fill_diagonal(out, np.diag(X))
    return out


def _positive_definite(X: np.ndarray) -> bool:
    """Cholesky test of the symmetric X after Jacobi scaling (its diagonal spans many orders of magnitude)."""
    diag = np.diag(X)
    if np.any(diag <= 0.0):
        return False
    d = 1.0 / np.sqrt(diag)
    try:
        np.linalg.cholesky(d[:, None] * X * d[None, :])
    except np.linalg.LinAlgError:
        return False
    return True


@dataclass(frozen=True)
class ThinWalledBeam:
    """Uniform cantilevered thin-walled box beam, linear 6-DOF Ritz model (paper Section 3.1).

    Attributes:
        length: L, m (root clamped at z = 0, tip free at z = L).
        section: cross-section (stiffness a_ij and inertia b_i, SI).
        trial_functions: N trial functions per field, 2…20 (paper §4.2: 9).
        modes: m retained modes, 1…6N (paper §4.2: 7).
        warping_restraint: also impose φ'(0) = 0 at the root (default False: the paper's basis, free warping).
    """

    length: float
    section: BoxSection
    trial_functions: int = 9
    modes: int = 7
    warping_restraint: bool = False

    def __post_init__(self) -> None:
        positive("structure.length", self.length, "m")
        if not isinstance(self.section, BoxSection):
            raise TwbrsInputError(f"structure.section = {self.section!r} is not valid; expected a BoxSection")
        n = integer("model.trial_functions", self.trial_functions, 2, 20)
        integer("model.modes", self.modes, 1, 6 * n)
        if not isinstance(self.warping_restraint, bool):
            raise TwbrsInputError(
                f"model.warping_restraint = {self.warping_restraint!r} is not valid; valid values: True, False"
            )

    @property
    def bases(self) -> tuple[list[Polynomial], ...]:
        """Trial functions of each field (in ξ = z/L), in the order of ``FIELDS``."""
        n = self.trial_functions
        free = polynomial_basis(n, 1)
        return (free,) * 5 + (polynomial_basis(n, 2) if self.warping_restraint else free,)

    def _sample(self, xi: np.ndarray, derivatives: int) -> list[list[np.ndarray]]:
        """out[f][d]: d-th z-derivative of field f's trial functions at ξ, shape (len(xi), N) (each distinct basis
        sampled once: five fields share one)."""
        bases = self.bases
        sampled: dict[int, list[np.ndarray]] = {}
        for basis in bases:
            if id(basis) not in sampled:
                sampled[id(basis)] = sample_basis(basis, xi, self.length, derivatives)
        return [sampled[id(basis)] for basis in bases]

    def _operator(self, samples: list[list[np.ndarray]], terms: tuple, rows: int) -> np.ndarray:
        """Map η (6N) → the ``rows`` generalised variables at each point: shape (n_z, rows, 6N)."""
        n = self.trial_functions
        op = np.zeros((samples[0][0].shape[0], rows, 6 * n))
        for row, field, order, coef in terms:
            op[:, row, field * n : (field + 1) * n] += coef * samples[field][order]
        return op

    def ritz_matrices(self) -> tuple[np.ndarray, np.ndarray, dict]:
        """Ritz mass and stiffness matrices Ms, Ks (6N × 6N, unknowns η of paper Eq. 56), symmetric positive
        definite (checked), and ``info``: quadrature points ``z`` (m) and weights ``w`` (m), the 7×7 stiffness
        ``A`` (SI) and kinetic density ``B`` used (after ``drop_roundoff``).

        Gauss–Legendre with N + 4 points: exact for every integrand (polynomial degree ≤ 2N + 2).

        Raises:
            TwbrsInputError: if Ks or Ms is not positive definite (a defective section).
        """
        z, w = gauss_points(self.trial_functions + 4, self.length)
        samples = self._sample(z / self.length, 2)
        strain = self._operator(samples, STRAIN_TERMS, 7)
        rate = self._operator(samples, RATE_TERMS, 7)
        A = drop_roundoff(self.section.stiffness()[:7, :7])
        B = drop_roundoff(kinetic_density(self.section.inertia()))
        # Σ_p w_p S_pᵀ A S_p as two matrix products (a four-operand einsum without a path is 40× slower)
        K = np.einsum("pik,pil->kl", strain * w[:, None, None], np.matmul(A, strain))
        M = np.einsum("pik,pil->kl", rate * w[:, None, None], np.matmul(B, rate))
        K, M = 0.5 * (K + K.T), 0.5 * (M + M.T)
        for name, mat in (("stiffness", K), ("mass", M)):
            if not _positive_definite(mat):
                raise TwbrsInputError(
                    f"structure.section gives a Ritz {name} matrix that is not positive definite; "
                    "check the section stiffness and inertia"
                )
        return M, K, {"z": z, "w": w, "A": A, "B": B}

    @cached_property
    def _eigen(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ω² of the m lowest modes, R (6N × m, mass-normalised, sign-fixed), Ms).

        The fields split into the groups that Ks and Ms couple (for the "paper" CAS couplings (u0, w0, θy) and
        (v0, θx, φ), docs/section.md §4.3); each group is solved on its own, so a mode carries exact zeros in the fields of
        the other group. Each group solves Ms x = μ Ks x (μ = 1/ω²) after Jacobi scaling by diag(Ks): the
        lowest modes are then the largest μ, accurate to round-off relative to themselves rather than to the
        stiffest axial/shear modes.
        """
        import scipy.linalg
        import scipy.sparse.csgraph

        M, K, _ = self.ritz_matrices()
        n = self.trial_functions
        blocks = np.array([[np.any(K[s, t]) or np.any(M[s, t]) for t in self._slices] for s in self._slices])
        _, group = scipy.sparse.csgraph.connected_components(blocks, directed=False)
        lam_all, vec_all = [], []
        for g in np.unique(group):
            idx = np.concatenate([np.arange(f * n, (f + 1) * n) for f in np.nonzero(group == g)[0]])
            d = 1.0 / np.sqrt(np.diag(K)[idx])
            k = min(self.modes, idx.size)
            if not (np.all(np.isfinite(M[np.ix_(idx, idx)])) and np.all(np.isfinite(K[np.ix_(idx, idx)]))):
                raise TwbrsInputError(
                    "structure (width, height, wall_thickness, length, material) gives a Ritz mass or stiffness matrix "
                    "that is not finite in double precision; check the magnitudes of these inputs"
                )
            mu, x = scipy.linalg.eigh(
                d[:, None] * M[np.ix_(idx, idx)] * d,
                d[:, None] * K[np.ix_(idx, idx)] * d,
                subset_by_index=[idx.size - k, idx.size - 1],
            )
            vec = np.zeros((6 * n, k))
            vec[idx] = d[:, None] * x / np.sqrt(mu)  # xᵀ Ks x = 1 → mass-normalised
            lam_all.append(1.0 / mu)
            vec_all.append(vec)
        lam, R = np.concatenate(lam_all), np.concatenate(vec_all, axis=1)
        order = np.argsort(lam, kind="stable")[: self.modes]
        lam, R = lam[order], R[:, order]
        # Sign: the dominant field's tip value is positive (a field with no tip value keeps eigh's sign).
        tips = self._tip_values(R)
        dominant = np.argmax(self._field_energy(R, M), axis=0)
        sign = np.sign(tips[dominant, np.arange(self.modes)])
        R = R * np.where(sign == 0.0, 1.0, sign)
        return lam, R, M

    def _field_energy(self, R: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Kinetic energy r_fᵀ M_ff r_f of each field's block in each mode, shape (6, m)."""
        return np.stack([np.einsum("im,ij,jm->m", R[s], M[s, s], R[s]) for s in self._slices])

    def _tip_values(self, R: np.ndarray) -> np.ndarray:
        """Tip values (z = L) of each field in each mode, shape (6, m)."""
        tips = self._sample(np.array([1.0]), 0)
        return np.stack([(tips[f][0] @ R[s])[0] for f, s in enumerate(self._slices)])

    @property
    def _slices(self) -> tuple[slice, ...]:
        n = self.trial_functions
        return tuple(slice(f * n, (f + 1) * n) for f in range(6))

    @property
    def modal_matrix(self) -> np.ndarray:
        """R (6N × m): the m lowest mass-normalised eigenvectors (Rᵀ Ms R = I, Rᵀ Ks R = diag(ω²)), rows in
        the order of paper Eq. (56), each column's sign such that its dominant field is positive at the tip.
        Left eigenvectors L of paper Eq. (62) equal R (symmetric problem)."""
        return self._eigen[1].copy()

    @property
    def omega(self) -> np.ndarray:
        """Natural frequencies of the m retained modes, rad/s, ascending."""
        return np.sqrt(self._eigen[0])

    @property
    def dominant(self) -> tuple[str, ...]:
        """Dominant field of each mode (name from ``FIELDS``) by share of modal kinetic energy."""
        _, R, M = self._eigen
        return tuple(FIELDS[i] for i in np.argmax(self._field_energy(R, M), axis=0))

    def mode_shapes(self, z: np.ndarray | float, derivatives: int = 1) -> dict[str, np.ndarray]:
        """Mode shapes of all six fields at span stations ``z`` (m, in [0, L]).

        Args:
            z: span stations, m.
            derivatives: highest z-derivative returned, 0…2.

        Returns:
            dict with keys ``FIELDS`` (values: m or rad) and, for derivatives ≥ 1, "d" + name (per m), for
            derivatives = 2 also "d2" + name (per m²); each array has shape (len(z), m).
        """
        zz = np.atleast_1d(finite_array("z", z)).ravel()
        if np.any(zz < 0.0) or np.any(zz > self.length):
            raise TwbrsInputError(f"z has values outside the beam; valid range: [0, {self.length:g}] m")
        order = integer("derivatives", derivatives, 0, 2)
        samples = self._sample(zz / self.length, order)
        R = self._eigen[1]
        out = {}
        for f, (name, s) in enumerate(zip(FIELDS, self._slices)):
            for d in range(order + 1):
                out[("", "d", "d2")[d] + name] = samples[f][d] @ R[s]
        return out

    @property
    def fields(self) -> tuple[str, ...]:
        """The six fields, ``FIELDS``."""
        return FIELDS

    def nonlinear_forces(self) -> NonlinearForces:
        """The quadratic and cubic modal forces of the geometric nonlinearity (docs/nonlinear.md), cached."""
        return self._nonlinear_forces

    @cached_property
    def _nonlinear_forces(self) -> NonlinearForces:
        from .nonlinear import nonlinear_forces

        return nonlinear_forces(self)

    @cached_property
    def _modal_basis(self) -> ModalBasis:
        return self._sampled_basis(self.trial_functions + 4)

    def modal_basis(self, n_quadrature: int | None = None) -> ModalBasis:
        """Mass-normalised modes sampled at spanwise Gauss points, for the aerodynamic strip integrals, and the
        tip values of all six fields (cached for the default quadrature).

        Modes with no v0 or φ content (axial, chordwise) come out with zero v0, φ columns: they get no
        aerodynamic load.

        Args:
            n_quadrature: Gauss points on [0, L] (default N + 4: exact for the polynomial integrands of the
                uniform wing).
        """
        if n_quadrature is None:
            return self._modal_basis
        return self._sampled_basis(integer("n_quadrature", n_quadrature, 1))

    def _sampled_basis(self, nq: int) -> ModalBasis:
        z, w = gauss_points(nq, self.length)
        shapes = self.mode_shapes(z)
        tips = self.mode_shapes(self.length, derivatives=0)
        lam = self._eigen[0]
        return ModalBasis(
            length=float(self.length),
            z=z,
            weights=w,
            v0=shapes["v0"],
            dv0=shapes["dv0"],
            phi=shapes["phi"],
            dphi=shapes["dphi"],
            omega=np.sqrt(lam),
            mass=np.eye(self.modes),
            stiffness=np.diag(lam),
            fields=FIELDS,
            tip={f: tips[f][0] for f in FIELDS},
            dominant=self.dominant,
            units=FIELD_UNITS,
        )


MATERIAL_KEYS: dict[str, tuple[str, Any]] = {
    "E1": ("float", 206.8e9),
    "E2": ("float", 5.17e9),
    "E3": ("float", 5.17e9),
    "G12": ("float", 3.10e9),
    "G13": ("float", 3.10e9),
    "G23": ("float", 2.55e9),
    "nu12": ("float", 0.25),
    "density": ("float", 1528.0),
}
"""``[structure.material]`` of a "cas-box": ply constants (SI); defaults are paper Table 5 (graphite/epoxy),
with ν12 = 0.25, which the table leaves out (docs/section.md §9.1)."""


MODULUS_SPAN = 1e8
"""Largest ratio of the ply moduli E1, E2, G12, G13, G23: the wall reduction subtracts products of them (e.g.
A22 − A12²/A11), which loses about eps × ratio of the smaller ones, and the Ritz spectrum widens by the same
ratio; 1e8 keeps eight digits (real fibre composites stay below 1e3)."""


def _check_moduli(material: Mapping[str, Any]) -> None:
    """Ply moduli so far apart that double precision loses the smaller ones: an error naming the key and the
    range that works with the others."""
    keys = ("E1", "E2", "G12", "G13", "G23")
    vals = {k: float(material[k]) for k in keys}
    hi_key, lo_key = max(vals, key=vals.__getitem__), min(vals, key=vals.__getitem__)
    if vals[hi_key] <= MODULUS_SPAN * vals[lo_key]:
        return
    # name the modulus farthest from the median of the others
    med = float(np.median(list(vals.values())))
    key = hi_key if vals[hi_key] / med >= med / vals[lo_key] else lo_key
    others = [v for k, v in vals.items() if k != key]
    lo, hi = max(others) / MODULUS_SPAN, min(others) * MODULUS_SPAN
    raise TwbrsInputError(
        f"structure.material.{key} = {fmt(material[key])} Pa is out of range: the ply moduli {', '.join(keys)} must lie "
        f"within a factor {MODULUS_SPAN:.0e} of each other (double precision loses the smaller ones in the wall "
        f"stiffnesses); valid range with the other moduli: [{lo:.3g}, {hi:.3g}] Pa"
    )


def _build(structure: Mapping[str, Any], model: Mapping[str, Any]) -> ThinWalledBeam:
    """The CAS box beam of a checked case table; errors name the ``structure.<key>`` at fault."""
    s = structure
    in_range("structure.fiber_angle", s["fiber_angle"], -90.0, 90.0, unit="deg")
    for key in ("width", "height", "wall_thickness"):
        positive(f"structure.{key}", s[key], "m")
    for key in ("width", "height"):
        # a beam model needs a slender beam: the cross-section no larger than the span
        in_range(f"structure.{key}", s[key], 0.0, s["length"], lo_open=True, unit="m (at most structure.length)")
    half = 0.5 * min(s["width"], s["height"])
    in_range("structure.wall_thickness", s["wall_thickness"], 0.0, half, lo_open=True, hi_open=True, unit="m")
    try:
        material = OrthotropicPly(**s["material"])
    except TwbrsInputError as exc:
        raise TwbrsInputError(f"structure.material.{exc}") from None
    _check_moduli(s["material"])
    section = BoxSection(
        s["width"],
        s["height"],
        s["wall_thickness"],
        math.radians(s["fiber_angle"]),
        material=material,
        dimensions=s["dimensions"],
        couplings=s["couplings"],
    )
    return ThinWalledBeam(
        s["length"],
        section,
        trial_functions=model["trial_functions"],
        modes=model["modes"],
        warping_restraint=s["warping_restraint"],
    )


ENTRY = register_structure(
    StructureEntry(
        name="cas-box",
        description="Librescu–Song composite thin-walled box, CAS layup, 6 fields, cubic geometric nonlinearity",
        schema={
            "width": ("float", REQUIRED),
            "height": ("float", REQUIRED),
            "wall_thickness": ("float", REQUIRED),
            "fiber_angle": ("float", REQUIRED),
            "dimensions": ("str", "mid-line"),
            "warping_restraint": ("bool", False),
            "couplings": ("str", "paper"),
            "material": ("table", {}),
        },
        build=_build,
        tables={"material": MATERIAL_KEYS},
        choices={"dimensions": DIMENSION_MODES, "couplings": COUPLING_MODES},
    )
)
