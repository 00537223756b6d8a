"""Type stubs of the compiled Rust core (rust/src/python.rs)."""

from typing import TypedDict, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "PreparedSystem",
    "__version__",
    "integrate_dop853",
    "integrate_ensemble_dop853",
    "integrate_ensemble_prepared",
    "rational_det_phase",
    "rational_newton",
]

__version__: str

class _Events(TypedDict):
    which: npt.NDArray[np.int64]
    time: npt.NDArray[np.float64]
    direction: npt.NDArray[np.int64]
    outputs: npt.NDArray[np.float64]
    state: npt.NDArray[np.float64]

class _TangentRun(TypedDict):
    final_state: npt.NDArray[np.float64]
    final_tangent: npt.NDArray[np.float64]
    final_time: float
    steps: int
    status: str
    stop_time: float
    message: str

class _SpectrumRun(_TangentRun):
    times: npt.NDArray[np.float64]
    log_growth: npt.NDArray[np.float64]

class _Run(TypedDict):
    times: npt.NDArray[np.float64]
    outputs: npt.NDArray[np.float64]
    final_state: npt.NDArray[np.float64]
    final_time: float
    steps: int
    status: str
    stop_time: float
    message: str
    events: _Events

class _Stats(TypedDict):
    accepted: int
    rejected: int
    evaluations: int

class _Resume(TypedDict):
    t: float
    x: npt.NDArray[np.float64]
    h: float
    grid_next: int
    events_after: float

class _AdaptiveRun(_Run):
    stats: _Stats
    resume: _Resume

@final
class PreparedSystem:
    """x' = A x + [0; quadratic·mono2(θ) + cubic·mono3(θ); 0] prepared once (float64 arrays: A n × n, quadratic
    m × m(m+1)/2, cubic m × m(m+1)(m+2)/6, both or neither); the kernels ("avx2-fma" or "portable") are chosen at
    construction, portable when TWBRS_PORTABLE_KERNELS=1. Bad input raises ValueError. ``tiny_guard=False`` turns
    off the subnormal guard (rust/src/tiny.rs; only to measure and test it)."""

    def __new__(
        cls,
        a: npt.NDArray[np.float64],
        quadratic: npt.NDArray[np.float64] | None = None,
        cubic: npt.NDArray[np.float64] | None = None,
        tiny_guard: bool = True,
    ) -> PreparedSystem: ...
    @property
    def tiny_guard(self) -> bool:
        """Whether the subnormal guard is on."""
    @property
    def force_threshold(self) -> float:
        """‖θ‖∞ at and below which the force is skipped (-1 without a force)."""
    @property
    def n_states(self) -> int:
        """State size n."""
    @property
    def n_modes(self) -> int:
        """Modal coordinates m of the nonlinear force (0 if linear)."""
    @property
    def kernels(self) -> str:
        """ "avx2-fma" or "portable"."""
    def rhs(self, x: npt.NDArray[np.float64], nonlinear: bool = True) -> npt.NDArray[np.float64]:
        """The right-hand side at state x (A x only when nonlinear is false)."""
    def integrate(
        self,
        c: npt.NDArray[np.float64],
        x0: npt.NDArray[np.float64],
        t0: float,
        dt: float,
        n_steps: int,
        every: int = 1,
        bound: float = ...,
        event_rows: npt.NDArray[np.float64] | None = None,
        event_directions: list[int] = ...,
        event_state: bool = False,
        nonlinear: bool = True,
        step0: int = 0,
    ) -> _Run:
        """RK4 from x0 at t0 with n_steps steps of dt (the GIL released); outputs c @ x every `every` steps and the
        zero crossings of each event row (direction 1 up, -1 down, 0 both); nonlinear=False skips the force. Same
        dict as `integrate`. step0: steps taken before x0 (x0 is the state at t0 + step0·dt; times are t0 + (step0 + s)·dt)."""
    def jacobian(self, x: npt.NDArray[np.float64], nonlinear: bool = True) -> npt.NDArray[np.float64]:
        """The Jacobian J(x) of the right-hand side as a dense n × n array: A plus ∂h̃/∂θ in the θ̇ rows
        (docs/dynamics.md §4); A exactly when nonlinear is false or there is no force."""
    def jacobian_apply(
        self, x: npt.NDArray[np.float64], v: npt.NDArray[np.float64], nonlinear: bool = True
    ) -> npt.NDArray[np.float64]:
        """J(x) v for v of shape (n,), or J(x) V for V of shape (n, k) whose columns are the vectors; the result
        has the shape of v."""
    def tangent_integrate(
        self,
        x0: npt.NDArray[np.float64],
        v0: npt.NDArray[np.float64],
        t0: float,
        dt: float,
        n_steps: int,
        nonlinear: bool = True,
        bound: float = ...,
        step0: int = 0,
    ) -> _TangentRun:
        """RK4 from x0 with the tangent vectors v0 ((n,) or (n, k), the vectors its columns) carried by the exact
        derivative of the RK4 map, without renormalisation (the GIL released, Ctrl-C polled). final_tangent has
        the shape of v0; status "completed", "diverged" or "interrupted"."""
    def lyapunov(
        self,
        x0: npt.NDArray[np.float64],
        v0: npt.NDArray[np.float64],
        t0: float,
        dt: float,
        n_steps: int,
        qr_every: int,
        weights: npt.NDArray[np.float64],
        nonlinear: bool = True,
        bound: float = ...,
        step0: int = 0,
    ) -> _SpectrumRun:
        """The tangent-linear RK4 run with the vectors of v0 orthonormalised every qr_every steps in the inner
        product Σ weights_i u_i v_i, recording ln R_jj (times (n_qr,), log_growth (n_qr × k)); final_state and
        final_tangent (orthonormal, the shape of v0) at the last orthonormalisation (Benettin et al. 1980)."""

def integrate_ensemble_prepared(
    systems: list[PreparedSystem],
    x0s: list[npt.NDArray[np.float64]],
    outputs: list[npt.NDArray[np.float64]],
    t0: float,
    dt: float,
    n_steps: int,
    every: int = 1,
    bound: float = ...,
    event_rows: list[npt.NDArray[np.float64]] | None = None,
    event_directions: list[int] = ...,
    threads: int = 0,
    event_state: bool = False,
    nonlinear: bool = True,
    step0: int = 0,
) -> list[_Run]:
    """`PreparedSystem.integrate` for many systems of one state size on `threads` threads (0: all cores), each
    with its own initial state, output matrix and event rows (outputs[i], event_rows[i]); event directions and
    settings shared. Differing state sizes raise ValueError."""

def integrate_dop853(
    system: PreparedSystem,
    c: npt.NDArray[np.float64],
    x0: npt.NDArray[np.float64],
    t0: float,
    t_end: float,
    rtol: float,
    atol: float,
    output_interval: float,
    output_origin: float | None = None,
    output_next: int = 0,
    h0: float = ...,
    max_step: float = ...,
    max_steps: int | None = None,
    bound: float = ...,
    event_rows: npt.NDArray[np.float64] | None = None,
    event_directions: list[int] = ...,
    event_state: bool = False,
    nonlinear: bool = True,
    events_after: float = ...,
    fixed_step: bool = False,
) -> _AdaptiveRun:
    """DOP853 from x0 at t0 to t_end (the GIL released): outputs c @ x at output_origin + j output_interval
    (origin default t0) for j >= output_next from the dense output; events after events_after; h0 the first step
    to try (NaN: chosen); max_steps: return with status "paused" after this many accepted steps; fixed_step: steps
    of max_step without error control. The dict of `PreparedSystem.integrate` plus stats and resume (the
    arguments that continue the run bit for bit); status "failed" on a step-size underflow."""

def integrate_ensemble_dop853(
    systems: list[PreparedSystem],
    x0s: list[npt.NDArray[np.float64]],
    outputs: list[npt.NDArray[np.float64]],
    t0s: list[float],
    t_end: float,
    rtol: float,
    atol: float,
    output_interval: float,
    output_origin: float,
    output_nexts: list[int] | None = None,
    h0s: list[float] | None = None,
    max_step: float = ...,
    max_steps: int | None = None,
    bound: float = ...,
    event_rows: list[npt.NDArray[np.float64]] | None = None,
    event_directions: list[int] = ...,
    threads: int = 0,
    event_state: bool = False,
    nonlinear: bool = True,
    events_afters: list[float] | None = None,
) -> list[_AdaptiveRun]:
    """`integrate_dop853` for many systems of one state size on `threads` threads (0: all cores), each member with
    its own start (x0s, t0s, h0s, output_nexts, events_afters), output matrix and event rows."""

def rational_newton(
    c: npt.NDArray[np.float64],
    rate: npt.NDArray[np.float64],
    lam: npt.NDArray[np.complex128],
    x: npt.NDArray[np.complex128],
    tol: float,
    max_iter: int = 12,
    dc: npt.NDArray[np.float64] | None = None,
    drate: npt.NDArray[np.float64] | None = None,
    basis: npt.NDArray[np.float64] | None = None,
) -> tuple[
    npt.NDArray[np.complex128],
    npt.NDArray[np.complex128],
    npt.NDArray[np.bool_],
    npt.NDArray[np.complex128] | None,
]: ...
def rational_det_phase(
    c: npt.NDArray[np.float64],
    rate: npt.NDArray[np.float64],
    entry: npt.NDArray[np.int64],
    lam: npt.NDArray[np.complex128],
    basis: npt.NDArray[np.float64] | None = None,
) -> npt.NDArray[np.float64]: ...
