"""The reduced-order aeroelastic state space handed to the solvers (paper Eqs. 63–64, 83–88).

State x = [ϑ (m), ϑ̇ (m), Y_1 … Y_n (m each)] and x' = A x + B_n h(ϑ) (h: the structural quadratic and cubic
forces of the thin-walled beam, zero for the bending–torsion model), where

    M_t ϑ̈ = −(K − Q_disp) ϑ + (Q_rate − C_s) ϑ̇ + Σ_j gain_j Y_j,   M_t = M − Q_acc
    Y_j'  = rate_j (drive_rate_j ϑ̇ + drive_disp_j ϑ − Y_j)

(docs/model.md §2.7; C_s is the modal structural damping of ``model.damping``, docs/model.md §2.8, zero by
default as in the paper). The paper's Eq. 87 is the same system with its lag states B = u − Y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from ._blas import one_thread
from ._checks import TwbrsInputError, in_range
from .aero.indicial import MAX_MACH, indicial_set
from .aero.lift_slope import lift_curve_slope
from .aero.loads import (
    BASIS,
    AeroArrays,
    AeroMatrices,
    FlowPoint,
    IndicialLoads,
    StripIntegrals,
    WagnerLoads,
    apparent_mass_matrix,
    indicial_matrices,
    theodorsen_wagner_matrices,
)
from .aero.mach_table import IndicialTable, indicial_table
from .case import Case
from .structure.modal import ModalBasis
from .structure.model import StructuralModel, build_structure
from .structure.nonlinear import NonlinearForces, mono2, mono3

if TYPE_CHECKING:  # pragma: no cover
    from . import _core


@dataclass(frozen=True)
class StateBlock:
    """A contiguous block of the state vector: ``name`` ("theta", "theta_dot", or a lag label), slice bounds,
    and for lag blocks the decay rate (1/s)."""

    name: str
    start: int
    stop: int
    rate: float = 0.0


ENERGY_TOTAL = "energy_total"


@dataclass(frozen=True)
class OutputPlan:
    """Named outputs as the core computes them (``System.output_plan``).

    Attributes:
        names: the requested outputs, in order.
        linear: the linear outputs the core samples (rows of ``matrix``): the requested linear ones, then the
            modal coordinates ``theta_<r>`` and rates ``theta_dot_<r>`` that the requested energies need.
        matrix: C (len(linear) × n_states), the rows of ``linear``.
        mass, stiffness: the modal mass and stiffness matrices (m × m; identity and diag(ω²) for the
            mass-normalised modes).
    """

    names: tuple[str, ...]
    linear: tuple[str, ...]
    matrix: np.ndarray
    mass: np.ndarray
    stiffness: np.ndarray

    def values(self, samples: np.ndarray) -> np.ndarray:
        """The requested outputs (k × len(names)) from samples of the linear ones (k × len(linear)).

        Modal energies (docs/model.md §2.9): E_r = ½ M_rr ϑ̇_r² + ½ K_rr ϑ_r² (J) and
        E_total = ½ ϑ̇ᵀ M ϑ̇ + ½ ϑᵀ K ϑ over every mode.
        """
        samples = np.asarray(samples, dtype=float).reshape(-1, len(self.linear))
        col = {n: i for i, n in enumerate(self.linear)}
        m = self.mass.shape[0]
        out = np.empty((samples.shape[0], len(self.names)))
        for j, name in enumerate(self.names):
            if name in col:
                out[:, j] = samples[:, col[name]]
            elif name == ENERGY_TOTAL:
                th = samples[:, [col[f"theta_{r}"] for r in range(1, m + 1)]]
                thd = samples[:, [col[f"theta_dot_{r}"] for r in range(1, m + 1)]]
                out[:, j] = 0.5 * (
                    np.einsum("ki,ij,kj->k", thd, self.mass, thd) + np.einsum("ki,ij,kj->k", th, self.stiffness, th)
                )
            else:
                r = int(name[7:])
                th, thd = samples[:, col[f"theta_{r}"]], samples[:, col[f"theta_dot_{r}"]]
                out[:, j] = 0.5 * (self.mass[r - 1, r - 1] * thd**2 + self.stiffness[r - 1, r - 1] * th**2)
        return out


@dataclass
class System:
    """Linear aeroelastic state space at one Mach number.

    Attributes:
        A: state matrix (n_states × n_states), 1/s units per block (x' = A x).
        mach: free-stream Mach number.  speed: U, m/s.
        layout: the state blocks in order.
        modes: the structural modal basis.
        aero: the generalised aerodynamic matrices it was built from.
        case: the case.
        mass_inverse: M_t⁻¹ (m × m), for forces added to the modal equations.
        nonlinear: the structural quadratic and cubic modal forces h(ϑ) (thin-walled beam; None for the
            bending–torsion model, which the paper keeps linear).
        quadratic, cubic: −M_t⁻¹ Q and −M_t⁻¹ C, the packed coefficients of ``B_n h`` in the θ̇ rows:
            x' = A x + [0; quadratic · mono2(θ) + cubic · mono3(θ); 0] (paper Eq. 87 with H̄_NL).
        structure: the structural model the modes come from (``twbrs.structure.model.StructuralModel``).
    """

    A: np.ndarray
    mach: float
    speed: float
    layout: list[StateBlock]
    modes: ModalBasis
    aero: AeroMatrices
    case: Case
    mass_inverse: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    nonlinear: NonlinearForces | None = None
    quadratic: np.ndarray | None = None
    cubic: np.ndarray | None = None
    structure: StructuralModel | None = None

    @cached_property
    def prepared(self) -> _core.PreparedSystem:
        """The state space prepared once for the Rust core (its kernels built from ``A`` and the packed
        tensors), reused by every run of this system; rebuilt if the arrays are replaced (not if they are
        modified in place: a System is not meant to be edited)."""
        from . import _core

        return _core.PreparedSystem(np.ascontiguousarray(self.A, dtype=float), self.quadratic, self.cubic)

    def __getstate__(self) -> dict[str, Any]:
        # the prepared core object lives in this process only; it is rebuilt on first use after unpickling
        state = dict(self.__dict__)
        state.pop("prepared", None)
        return state

    @property
    def n_states(self) -> int:
        """Number of states: 14m (paper functions, paper lag layout), 8m (combined layout), 26m (exact), 4m (Wagner)."""
        return int(self.A.shape[0])

    @property
    def n_modes(self) -> int:
        """Number of structural modes m."""
        return self.modes.n_modes

    @classmethod
    def from_case(cls, case: Case | str, mach: float) -> System:
        """Build the state space of ``case`` (a Case, a built-in case name or a case file path) at Mach number
        ``mach`` (U = M · speed of sound)."""
        return SystemBuilder(case).at(mach)

    @property
    def output_names(self) -> tuple[str, ...]:
        """Every linear output of the state: ``tip_<field>`` and ``tip_<field>_rate`` for each field of the
        structural model, then ``theta_<r>`` and ``theta_dot_<r>`` for each modal coordinate (r from 1)."""
        fields = self.modes.fields
        tips = tuple(f"tip_{f}" for f in fields) + tuple(f"tip_{f}_rate" for f in fields)
        m = self.n_modes
        return tips + tuple(f"theta_{r}" for r in range(1, m + 1)) + tuple(f"theta_dot_{r}" for r in range(1, m + 1))

    @property
    def energy_names(self) -> tuple[str, ...]:
        """The quadratic outputs: ``energy_<r>``, the structural energy of mode r (kinetic + strain, J), and
        ``energy_total``, their sum (docs/model.md §2.9)."""
        return tuple(f"energy_{r}" for r in range(1, self.n_modes + 1)) + (ENERGY_TOTAL,)

    def output_units(self, name: str) -> str:
        """Units of output ``name`` (m or rad for tip fields, per s for rates; kg^½ m for modal coordinates;
        J for modal energies)."""
        if name in self.energy_names:
            return "J"
        if name.startswith("theta_dot_"):
            return "kg^0.5 m/s"
        if name.startswith("theta_"):
            return "kg^0.5 m"
        if name not in self.output_names:
            raise TwbrsInputError(f"outputs: {name!r} is not valid; valid values: {', '.join(self.output_names)}")
        rate = name.endswith("_rate")
        unit = self.modes.units[name[4:-5] if rate else name[4:]]
        return unit + ("/s" if rate else "")

    def output_matrix(
        self, outputs: tuple[str, ...] = ("tip_v0", "tip_phi", "tip_v0_rate", "tip_phi_rate")
    ) -> np.ndarray:
        """Rows mapping the state to named linear outputs (:attr:`output_names`): the tip value of a field (m or
        rad), its rate, or a modal coordinate and its rate. The modal energies are quadratic: see
        :meth:`output_plan`."""
        m = self.n_modes
        valid = self.output_names
        rows = []
        for name in outputs:
            if name not in valid:
                hint = " (a modal energy is quadratic in the state: no row of C)" if name in self.energy_names else ""
                raise TwbrsInputError(
                    f"outputs: {name!r} is not a linear output{hint}; valid values: {', '.join(valid)}"
                )
            r = np.zeros(self.n_states)
            if name.startswith("theta_dot_"):
                r[m + int(name[10:]) - 1] = 1.0
            elif name.startswith("theta_"):
                r[int(name[6:]) - 1] = 1.0
            elif name.endswith("_rate"):
                r[m : 2 * m] = self.modes.tip[name[4:-5]]
            else:
                r[:m] = self.modes.tip[name[4:]]
            rows.append(r)
        return np.array(rows).reshape(len(rows), self.n_states)

    def output_plan(self, outputs: tuple[str, ...]) -> OutputPlan:
        """How the core computes the named ``outputs`` (linear ones and modal energies): the linear outputs it
        samples (the requested linear ones, then the modal coordinates and rates the energies need) and the map
        from those samples to the requested outputs."""
        valid = set(self.output_names) | set(self.energy_names)
        for name in outputs:
            if name not in valid:
                raise TwbrsInputError(
                    f"outputs: {name!r} is not valid; valid values: {', '.join(self.output_names + self.energy_names)}"
                )
        m = self.n_modes
        modes: set[int] = set()
        for name in outputs:
            if name == ENERGY_TOTAL:
                modes.update(range(1, m + 1))
            elif name in self.energy_names:
                modes.add(int(name[7:]))
        linear = [n for n in outputs if n not in self.energy_names]
        for r in sorted(modes):
            linear += [n for n in (f"theta_{r}", f"theta_dot_{r}") if n not in linear]
        lin = tuple(linear)
        return OutputPlan(tuple(outputs), lin, self.output_matrix(lin), self.modes.mass, self.modes.stiffness)

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A (1/s), computed once per A (single-threaded BLAS: the problem is small and threads
        only add contention, docs/performance.md)."""
        cached = self.__dict__.get("_eigen_cache")
        if cached is not None and cached[0] is self.A:
            return cached[1].copy()
        ev = eigenvalues(self.A)
        self.__dict__["_eigen_cache"] = (self.A, ev)
        return ev.copy()

    def rhs(self, x: np.ndarray, *, nonlinear: bool = True) -> np.ndarray:
        """NumPy reference of the full right-hand side x' = A x + B_n h(θ) (the Rust core evaluates the same)."""
        x = np.asarray(x, dtype=float)
        out = self.A @ x
        if nonlinear and self.quadratic is not None:
            m = self.n_modes
            th = x[:m]
            out[m : 2 * m] += self.quadratic @ mono2(th) + self.cubic @ mono3(th)
        return out


def eigenvalues(a: np.ndarray) -> np.ndarray:
    """Eigenvalues of the square matrix ``a`` with BLAS limited to one thread (threadpoolctl)."""
    with one_thread():
        return np.linalg.eigvals(a)


def structural_model(case: Case) -> StructuralModel:
    """The structural model of ``case`` (its ``structure.model`` entry in the registry, ``twbrs.structure.model``)."""
    return build_structure(case.structure, case.model)


class SystemBuilder:
    """Everything of a case that does not depend on the Mach number, computed once (modes, strip integrals);
    :meth:`at` then assembles A at any Mach number cheaply."""

    def __init__(self, case: Case | str) -> None:
        from .case import as_case

        case = as_case(case)
        self.case = case
        self.model = case.resolved_model()
        mdl = self.model
        self.beam = structural_model(case)
        self.modes = self.beam.modal_basis()
        self.strips = StripIntegrals.from_modes(self.modes)
        zeta = np.broadcast_to(np.asarray(mdl["damping"], dtype=float), (self.modes.n_modes,))
        # modal structural damping, docs/model.md §2.8: C_s = diag(2 ζ_r ω_r) for mass-normalised modes
        self.damping_matrix = np.diag(2.0 * zeta * self.modes.omega)
        self.aerodynamics = mdl["aerodynamics"]
        self.max_mach = MAX_MACH[self.aerodynamics]

    @cached_property
    def nonlinear(self) -> NonlinearForces | None:
        """The structural quadratic and cubic modal forces (computed on first use: a flutter solution needs none)."""
        return self.beam.nonlinear_forces()

    def lift_slope(self, mach: float) -> float:
        """Lift slope C per rad at Mach ``mach`` (Eq. 24 per ``model.lift_slope``/``slope_mach``).

        ``slope_mach``: "flight" evaluates Eq. 24 at M, "zero" at M = 0, and "span-factor" (exact functions)
        keeps only the finite-span factor 2π · C(M, Λ, AR) / C(M, Λ, ∞) (docs/possio.md §6).
        """
        c, mdl = self.case, self.model
        sweep = c.sweep_rad
        if mdl["lift_slope"] == "two-pi":
            cl = lift_curve_slope(mach if mdl["slope_mach"] == "flight" else 0.0, 0.0, math.inf)
            if mdl["slope_mach"] == "span-factor":
                cl = 2.0 * math.pi
        elif mdl["slope_mach"] == "span-factor":
            cl = 2.0 * math.pi * lift_curve_slope(mach, sweep, c.aspect_ratio) / lift_curve_slope(mach, sweep, math.inf)
        else:
            cl = lift_curve_slope(mach if mdl["slope_mach"] == "flight" else 0.0, sweep, c.aspect_ratio)
        return cl

    def flow_point(self, mach: float) -> FlowPoint:
        """Flow quantities at Mach ``mach`` (lift slope: :meth:`lift_slope`)."""
        c = self.case
        return FlowPoint(
            speed=mach * c.flow["speed_of_sound"],
            density=c.flow["density"],
            sweep=c.sweep_rad,
            lift_slope=self.lift_slope(mach),
            semi_chord=c.structure["semi_chord"],
            elastic_axis=c.structure["elastic_axis"],
        )

    def indicial_mach(self, mach: float) -> float:
        """Mach number at which the indicial functions are evaluated: M cos Λ ("normal") or M ("freestream")."""
        if self.model["indicial_mach"] == "normal":
            return mach * math.cos(self.case.sweep_rad)
        return mach

    def aero_matrices(self, mach: float) -> AeroMatrices:
        """Generalised aerodynamic matrices at ``mach``."""
        fp = self.flow_point(mach)
        mdl = self.model
        if self.aerodynamics == "incompressible":
            return theodorsen_wagner_matrices(self.strips, fp)
        le = indicial_set(mdl["indicial"], self.indicial_mach(mach), extrapolate=mdl["extrapolate"])
        return indicial_matrices(
            self.strips,
            fp,
            le.about_axis(fp.elastic_axis),
            apparent_mass=mdl["apparent_mass"],
            combine=mdl["lag_layout"] == "combined",
        )

    def family(self, lo: float | None = None, hi: float | None = None) -> MachFamily:
        """The vectorised state matrix over lo ≤ M ≤ hi, cached per range (defaults 1e-3 and the model's highest
        Mach number; a compressible source refuses a range outside its own, with its usual message)."""
        lo = 1e-3 if lo is None else lo
        hi = self.max_mach if hi is None else hi
        key = (lo, hi)
        cache = self.__dict__.setdefault("_families", {})
        if key not in cache:
            cache[key] = MachFamily(self, lo, hi)
        return cache[key]

    def at(self, mach: float) -> System:
        """The state space at Mach ``mach``, 0 < M ≤ 0.8 (compressible) or ≤ 0.95 (incompressible)."""
        mach = in_range("mach", mach, 0.0, self.max_mach, lo_open=True)
        aero = self.aero_matrices(mach)
        modes = self.modes
        m = modes.n_modes
        mt = modes.mass - aero.q_acc
        mt_inv = np.linalg.inv(mt)
        n_lag = len(aero.lags)
        n = (2 + n_lag) * m
        A = np.zeros((n, n))
        A[:m, m : 2 * m] = np.eye(m)
        A[m : 2 * m, :m] = mt_inv @ (aero.q_disp - modes.stiffness)
        A[m : 2 * m, m : 2 * m] = mt_inv @ (aero.q_rate - self.damping_matrix)
        layout = [StateBlock("theta", 0, m), StateBlock("theta_dot", m, 2 * m)]
        for j, lag in enumerate(aero.lags):
            s0 = (2 + j) * m
            A[m : 2 * m, s0 : s0 + m] = lag.gain * mt_inv
            A[s0 : s0 + m, :m] = lag.rate * lag.drive_disp
            A[s0 : s0 + m, m : 2 * m] = lag.rate * lag.drive_rate
            A[s0 : s0 + m, s0 : s0 + m] = -lag.rate * np.eye(m)
            layout.append(StateBlock(lag.name, s0, s0 + m, lag.rate))
        speed = mach * self.case.flow["speed_of_sound"]
        quad = cub = None
        if self.nonlinear is not None:
            quad, cub = self.nonlinear.premultiplied(-mt_inv)
            quad, cub = np.ascontiguousarray(quad), np.ascontiguousarray(cub)
        return System(
            A,
            mach,
            speed,
            layout,
            modes,
            aero,
            self.case,
            mt_inv,
            {"lift_slope": aero.lift_slope},
            self.nonlinear,
            quad,
            cub,
            self.beam,
        )


@dataclass(frozen=True)
class StateBlocks:
    """The non-trivial blocks of A at B Mach numbers (docs/flutter.md §2); A itself is

        [[0,   I,   0 … 0          ],
         [A21, A22, g_1 Mi … g_L Mi],      Mi = M_t⁻¹ (constant in Mach)
         [P_j, R_j, −rate_j I      ]]      one row block per lag block j

    Attributes:
        A21, A22: (B, m, m).  gain: (B, L).  rate: (B, L), 1/s.  P, R: (B, L, m, m).
        mass_inverse: M_t⁻¹ (m, m).  names: the lag-block labels.
    """

    A21: np.ndarray
    A22: np.ndarray
    gain: np.ndarray
    rate: np.ndarray
    P: np.ndarray
    R: np.ndarray
    mass_inverse: np.ndarray
    names: tuple[str, ...]

    @property
    def n_states(self) -> int:
        """(2 + L) m."""
        return (2 + self.rate.shape[1]) * self.A21.shape[1]

    def matrix(self, i: int = 0) -> np.ndarray:
        """The dense state matrix of batch entry ``i`` (n × n)."""
        m = self.A21.shape[1]
        L = self.rate.shape[1]
        n = (2 + L) * m
        A = np.zeros((n, n), dtype=self.A21.dtype)
        A[:m, m : 2 * m] = np.eye(m)
        A[m : 2 * m, :m] = self.A21[i]
        A[m : 2 * m, m : 2 * m] = self.A22[i]
        A[m : 2 * m, 2 * m :] = (
            (self.gain[i][:, None, None] * self.mass_inverse[None]).transpose(1, 0, 2).reshape(m, L * m)
        )
        A[2 * m :, :m] = self.P[i].reshape(L * m, m)
        A[2 * m :, m : 2 * m] = self.R[i].reshape(L * m, m)
        d = np.arange(2 * m, n)
        A[d, d] = -np.repeat(self.rate[i], m)
        return A


#: Chebyshev nodes of the lift slope over a family's Mach range
_SLOPE_NODES = 24


class MachFamily:
    """The state matrix of one case as a vectorised function of the Mach number (docs/flutter.md §2).

    Everything that does not depend on M is computed once here: the strip-integral basis, M_t⁻¹ (the apparent
    mass does not depend on M), the lag-block layout; per Mach number there remain the flow speeds, the lift slope,
    the indicial coefficients (``aero.mach_table``: interpolated for an analytic source, the source's own for the
    fitted ones) and a few array products. ``blocks`` accepts a batch
    of Mach numbers, and complex ones: ``blocks(M + 1e-30j)`` carries dA/dM · 1e-30 in its imaginary part
    (complex-step derivative, exact to round-off).

    Raises ``StructureChanged`` when the coefficient source changes its exponents inside [lo, hi] (no built-in
    source does); the caller then assembles through :meth:`SystemBuilder.at`.
    """

    def __init__(self, builder: SystemBuilder, lo: float, hi: float) -> None:
        self.builder = builder
        case, mdl = builder.case, builder.model
        modes = builder.modes
        m = modes.n_modes
        S = builder.strips
        self.m = m
        fp = builder.flow_point(0.5 * (lo + hi))
        basis = np.array([S.I[k] for k in BASIS])  # (8, m, m)
        if builder.aerodynamics == "incompressible":
            q_acc = theodorsen_wagner_matrices(S, fp).q_acc
            self.loads: IndicialLoads | WagnerLoads = WagnerLoads(fp)
            self.table = None
        else:
            q_acc = -apparent_mass_matrix(S, fp) if mdl["apparent_mass"] else np.zeros((m, m))
            lo_i, hi_i = builder.indicial_mach(lo), builder.indicial_mach(hi)
            # the source's own range check and message (indicial_set raises for a Mach number it refuses)
            indicial_set(mdl["indicial"], lo_i, extrapolate=mdl["extrapolate"])
            indicial_set(mdl["indicial"], hi_i, extrapolate=mdl["extrapolate"])
            self.table = indicial_table(mdl["indicial"], bool(mdl["extrapolate"]))  # table, or the source itself
            structure = self.table.check(lo_i, hi_i)
            ref = self.table(np.array([0.5 * (lo_i + hi_i)]))[0]
            self.structure = structure
            n_amp = sum(len(s) for s in structure.slots)
            self._amp_f = np.concatenate([[f] * len(s) for f, s in enumerate(structure.slots)]).astype(int)
            self._amp_s = np.concatenate([list(s) for s in structure.slots]).astype(int)
            self._n_amp = n_amp
            self.loads = IndicialLoads(structure.slots, ref[4 + n_amp :], fp, combine=mdl["lag_layout"] == "combined")
        #: whether the indicial coefficients are interpolated in M (an analytic source's table) rather than the
        #: source's own at every Mach number
        self.interpolated = isinstance(self.table, IndicialTable)
        self.mass_inverse = np.linalg.inv(modes.mass - q_acc)
        self.basis = basis.reshape(len(BASIS), m * m)
        self.mi_basis = np.einsum("ij,kjl->kil", self.mass_inverse, basis).reshape(len(BASIS), m * m)
        self.mi_stiffness = self.mass_inverse @ modes.stiffness
        self.names = self.loads.names
        self.lo, self.hi = lo, hi
        # the lift slope (Eq. 24, analytic for M < 1) on Chebyshev nodes of [lo, hi]: barycentric interpolation
        # is exact to round-off there and takes complex M for the complex step
        t = np.cos(np.pi * np.arange(_SLOPE_NODES) / (_SLOPE_NODES - 1))
        self._slope_x = 0.5 * (lo + hi) + 0.5 * (hi - lo) * t
        self._slope_y = np.array([builder.lift_slope(float(x)) for x in self._slope_x])
        w = np.ones(_SLOPE_NODES)
        w[1::2] = -1.0
        w[[0, -1]] *= 0.5
        self._slope_w = w
        self.speed_of_sound = case.flow["speed_of_sound"]
        self.cos_l, self.sin_l = math.cos(case.sweep_rad), math.sin(case.sweep_rad)

    @property
    def n_lags(self) -> int:
        """Number of lag blocks L."""
        return self.loads.n_lags

    def aero_arrays(self, mach: np.ndarray, exact: bool = False) -> AeroArrays:
        """The aerodynamic coefficient arrays at the Mach numbers ``mach`` (B,), real or complex (complex step);
        ``exact`` takes the indicial coefficients from the source itself instead of the table (real ``mach``)."""
        mach = np.atleast_1d(mach)
        b = self.builder
        d = mach[:, None] - self._slope_x[None, :]
        hit = np.abs(d) == 0.0
        d[hit] = 1.0
        w = self._slope_w[None, :] / d
        if hit.any():
            rows = hit.any(axis=1)
            w[rows] = hit[rows]
        cl = (w @ self._slope_y) / w.sum(axis=1)
        speed = mach * self.speed_of_sound
        un, us = speed * self.cos_l, speed * self.sin_l
        if self.table is None:
            return self.loads(un, us, cl)  # type: ignore[call-arg]
        mi = mach * self.cos_l if b.model["indicial_mach"] == "normal" else mach
        if exact:
            src, ext = b.model["indicial"], b.model["extrapolate"]
            vec = np.array([self.structure.pack(indicial_set(src, float(x), extrapolate=ext)) for x in mi])
        else:
            vec = self.table(mi)
        B = mach.size
        amp = np.zeros((B, 4, self.structure.n_slots), dtype=vec.dtype)
        amp[:, self._amp_f, self._amp_s] = vec[:, 4 : 4 + self._n_amp]
        return self.loads(un, us, cl, vec[:, :4], amp, vec[:, 4 + self._n_amp :])  # type: ignore[call-arg]

    def blocks(self, mach: np.ndarray | complex, exact: bool = False) -> StateBlocks:
        """The blocks of A at the Mach numbers ``mach`` (B,) (real, or complex for a complex-step derivative);
        ``exact``: indicial coefficients from the source, not the table."""
        ar = self.aero_arrays(np.atleast_1d(mach), exact)
        m = self.m
        B, L = ar.rate.shape
        A21 = (ar.q_disp @ self.mi_basis).reshape(B, m, m) - self.mi_stiffness
        A22 = (ar.q_rate @ self.mi_basis).reshape(B, m, m)
        P = ((ar.rate[:, :, None] * ar.drive_disp) @ self.basis).reshape(B, L, m, m)
        R = ((ar.rate[:, :, None] * ar.drive_rate) @ self.basis).reshape(B, L, m, m)
        return StateBlocks(A21, A22, ar.gain, ar.rate, P, R, self.mass_inverse, self.names)

    def state_matrix(self, mach: float) -> np.ndarray:
        """Dense A at one Mach number (equals ``SystemBuilder.at(mach).A`` to the table's accuracy)."""
        return self.blocks(mach).matrix(0)
