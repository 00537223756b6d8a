//! Python bindings: the module `twbrs._core`. Every long loop runs without the GIL (`py.detach`); single
//! runs attach briefly every [`POLL_EVERY`] steps to poll for Ctrl-C, ensembles poll from a watcher thread.
//! [`CoreError`] becomes a Python exception here, in one place (`From<CoreError> for PyErr`).

use std::borrow::Cow;
use std::time::Duration;

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::error::{shape1, shape2, CoreError};
use crate::integrate::{check_run, rk4, Direction, EventSpec, Run, Settings, Stop};
use crate::kernels::Kernels;
use crate::matrix::RowSegments;
use crate::nonlinear::{n_pairs, n_triples};
use crate::system::{Polynomial, PreparedSystem, Rhs, SystemRhs};

mod tangent;

/// Steps between two polls for Ctrl-C (about a millisecond of work for the paper's system sizes).
const POLL_EVERY: u64 = 2048;

/// How often the ensemble watcher thread polls for Ctrl-C.
const WATCH_EVERY: Duration = Duration::from_millis(20);

impl From<CoreError> for PyErr {
    fn from(e: CoreError) -> PyErr {
        if e.is_input_error() {
            PyValueError::new_err(e.to_string())
        } else {
            PyRuntimeError::new_err(e.to_string())
        }
    }
}

type Array<'py> = PyReadonlyArrayDyn<'py, f64>;

mod dop853;
mod parallel;
mod rational;

/// Shape text of an array, e.g. `(3, 4)` or `(5,)`.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => shape1(*n),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The values in row-major order (borrowed when C-contiguous, else copied). `as_slice` alone is not enough: it
/// also accepts Fortran-ordered arrays, whose memory is column-major.
fn values<'a, T: numpy::Element + Copy>(a: &'a PyReadonlyArrayDyn<'_, T>) -> Cow<'a, [T]> {
    if a.is_c_contiguous() {
        if let Ok(s) = a.as_slice() {
            return Cow::Borrowed(s);
        }
    }
    Cow::Owned(a.as_array().iter().copied().collect())
}

/// A 1-D array's values; it must have `n` entries.
fn vector<'a>(name: &str, a: &'a Array<'_>, n: usize) -> Result<Cow<'a, [f64]>, CoreError> {
    match a.shape() {
        [k] if *k == n => Ok(values(a)),
        other => Err(CoreError::shape(name, shape1(n), shape_text(other))),
    }
}

/// A 2-D array's values and shape.
fn array2<'a>(name: &str, a: &'a Array<'_>) -> Result<(Cow<'a, [f64]>, usize, usize), CoreError> {
    match *a.shape() {
        [r, c] => Ok((values(a), r, c)),
        ref other => Err(CoreError::shape(name, "(rows, cols)", shape_text(other))),
    }
}

/// Build the prepared system from A and the optional packed force; kernels from the environment.
fn prepare(
    a: &Array<'_>,
    quadratic: Option<&Array<'_>>,
    cubic: Option<&Array<'_>>,
) -> Result<PreparedSystem, CoreError> {
    let (a_values, n, n_cols) = array2("a", a)?;
    if n != n_cols {
        return Err(CoreError::shape("a", "(n, n)", shape2(n, n_cols)));
    }
    let kernels = Kernels::from_env()?;
    let together = "give quadratic and cubic together, or neither";
    match (quadratic, cubic) {
        (None, None) => PreparedSystem::new(&a_values, n, None, kernels),
        (Some(q), Some(c)) => {
            let (q_values, m, q_cols) = array2("quadratic", q)?;
            if q_cols != n_pairs(m) {
                return Err(CoreError::shape(
                    "quadratic",
                    shape2(m, n_pairs(m)),
                    shape2(m, q_cols),
                ));
            }
            let (c_values, c_rows, c_cols) = array2("cubic", c)?;
            if (c_rows, c_cols) != (m, n_triples(m)) {
                return Err(CoreError::shape(
                    "cubic",
                    shape2(m, n_triples(m)),
                    shape2(c_rows, c_cols),
                ));
            }
            let force = Polynomial {
                m,
                quadratic: &q_values,
                cubic: &c_values,
            };
            PreparedSystem::new(&a_values, n, Some(force), kernels)
        }
        (Some(_), None) => Err(CoreError::Missing {
            name: "cubic".into(),
            reason: together.into(),
        }),
        (None, Some(_)) => Err(CoreError::Missing {
            name: "quadratic".into(),
            reason: together.into(),
        }),
    }
}

/// The output matrix C (n_outputs × n).
fn output_matrix(
    name: &str,
    c: &Array<'_>,
    n: usize,
    kernels: Kernels,
) -> Result<RowSegments, CoreError> {
    let (c_values, rows, cols) = array2(name, c)?;
    if cols != n {
        return Err(CoreError::shape(
            name,
            shape2("n_outputs", n),
            shape2(rows, cols),
        ));
    }
    Ok(RowSegments::from_dense(&c_values, rows, cols, kernels))
}

/// Event rows (n_events × n) with one direction each (1 up, −1 down, 0 both).
fn event_specs(
    name: &str,
    rows: Option<&Array<'_>>,
    directions: &[i64],
    n: usize,
) -> Result<Vec<EventSpec>, CoreError> {
    let Some(rows) = rows else {
        if directions.is_empty() {
            return Ok(Vec::new());
        }
        return Err(CoreError::shape(
            "event_directions",
            "(0,) without event rows",
            shape1(directions.len()),
        ));
    };
    let (data, ne, nc) = array2(name, rows)?;
    if nc != n {
        return Err(CoreError::shape(
            name,
            shape2("n_events", n),
            shape2(ne, nc),
        ));
    }
    if directions.len() != ne {
        return Err(CoreError::shape(
            "event_directions",
            format!("{} (one per event row)", shape1(ne)),
            shape1(directions.len()),
        ));
    }
    directions
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            Ok(EventSpec {
                row: data[i * n..(i + 1) * n].to_vec(),
                direction: Direction::from_code(&format!("event_directions[{i}]"), d)?,
            })
        })
        .collect()
}

/// Run settings from the Python arguments (checked).
fn settings(
    t0: f64,
    dt: f64,
    n_steps: i64,
    every: i64,
    bound: f64,
    event_state: bool,
    step0: i64,
) -> Result<Settings, CoreError> {
    let n_steps =
        u64::try_from(n_steps).map_err(|_| CoreError::invalid("n_steps", n_steps, ">= 0"))?;
    let every = u64::try_from(every).map_err(|_| CoreError::invalid("every", every, ">= 1"))?;
    let step0 = u64::try_from(step0).map_err(|_| CoreError::invalid("step0", step0, ">= 0"))?;
    let s = Settings {
        t0,
        dt,
        n_steps,
        every,
        bound,
        poll_every: POLL_EVERY,
        event_state,
        step0,
    };
    s.check()?;
    Ok(s)
}

/// A thread count (0: all cores).
fn thread_count(threads: i64) -> Result<usize, CoreError> {
    usize::try_from(threads)
        .map_err(|_| CoreError::invalid("threads", threads, ">= 0 (0: all cores)"))
}

fn run_to_dict<'py>(py: Python<'py>, run: Run, n_out: usize) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let n_samples = run.times.len();
    let ne = run.events.len();
    let which: Vec<i64> = run.events.iter().map(|e| e.which as i64).collect();
    let times: Vec<f64> = run.events.iter().map(|e| e.t).collect();
    let dirs: Vec<i64> = run.events.iter().map(|e| e.direction as i64).collect();
    let values: Vec<f64> = run
        .events
        .iter()
        .flat_map(|e| e.outputs.iter().copied())
        .collect();
    let n_state = if ne > 0 { run.events[0].state.len() } else { 0 };
    let states: Vec<f64> = run
        .events
        .iter()
        .flat_map(|e| e.state.iter().copied())
        .collect();
    out.set_item("times", run.times.into_pyarray(py))?;
    out.set_item(
        "outputs",
        run.outputs.into_pyarray(py).reshape([n_samples, n_out])?,
    )?;
    out.set_item("final_state", run.final_state.into_pyarray(py))?;
    out.set_item("final_time", run.final_time)?;
    out.set_item("steps", run.steps)?;
    let (status, stop_time, message) = match run.stop {
        Stop::Completed => ("completed", run.final_time, String::new()),
        Stop::Diverged { t, reason } => ("diverged", t, reason),
        Stop::Interrupted { t } => ("interrupted", t, "interrupted by the user".to_string()),
    };
    out.set_item("status", status)?;
    out.set_item("stop_time", stop_time)?;
    out.set_item("message", message)?;
    let ev = PyDict::new(py);
    ev.set_item("which", which.into_pyarray(py))?;
    ev.set_item("time", times.into_pyarray(py))?;
    ev.set_item("direction", dirs.into_pyarray(py))?;
    ev.set_item("outputs", values.into_pyarray(py).reshape([ne, n_out])?)?;
    ev.set_item("state", states.into_pyarray(py).reshape([ne, n_state])?)?;
    out.set_item("events", ev)?;
    Ok(out)
}

/// One run without the GIL, attaching every POLL_EVERY steps to poll for Ctrl-C.
fn run_single(
    py: Python<'_>,
    rhs: SystemRhs<'_>,
    c: &RowSegments,
    x0: &[f64],
    s: Settings,
    events: &[EventSpec],
) -> Result<Run, CoreError> {
    py.detach(|| {
        rk4::integrate(&rhs, c, x0, s, events, || {
            Python::attach(|py| py.check_signals().is_err())
        })
    })
}

/// One member of an ensemble: its right-hand side, initial state, output matrix and events.
struct Job<'a> {
    rhs: SystemRhs<'a>,
    x0: Vec<f64>,
    c: &'a RowSegments,
    events: &'a [EventSpec],
}

/// Run every job on `threads` rayon threads without the GIL (`parallel::run_parallel`: kept pools, Ctrl-C
/// polled by the calling thread; one thread or one job on the calling thread). Inputs are checked before any
/// member starts.
fn run_ensemble(
    py: Python<'_>,
    jobs: &[Job<'_>],
    s: Settings,
    threads: usize,
) -> Result<Vec<Run>, CoreError> {
    for (i, j) in jobs.iter().enumerate() {
        check_run(j.rhs.n(), j.c, &j.x0, &s, j.events).map_err(|e| e.member(i))?;
    }
    parallel::run_parallel(py, jobs, threads, |_, j, interrupted| {
        rk4::integrate(&j.rhs, j.c, &j.x0, s, j.events, interrupted)
    })
}

fn runs_to_list<'py>(
    py: Python<'py>,
    runs: Vec<Run>,
    n_outs: impl Iterator<Item = usize>,
) -> PyResult<Bound<'py, PyList>> {
    let list = PyList::empty(py);
    for (run, n_out) in runs.into_iter().zip(n_outs) {
        list.append(run_to_dict(py, run, n_out)?)?;
    }
    Ok(list)
}

/// The aeroelastic system prepared once: the state matrix A, the packed force and the kernels ("avx2-fma",
/// or "portable" when the CPU lacks AVX2/FMA or TWBRS_PORTABLE_KERNELS=1 at construction).
#[pyclass(name = "PreparedSystem", module = "twbrs._core", frozen)]
struct PyPreparedSystem {
    inner: PreparedSystem,
}

#[pymethods]
impl PyPreparedSystem {
    /// Prepare `x' = A x + [0; quadratic·mono2(θ) + cubic·mono3(θ); 0]` (float64 arrays: A n × n,
    /// quadratic m × m(m+1)/2, cubic m × m(m+1)(m+2)/6, both or neither).
    /// `tiny_guard=False` turns off the subnormal guard (rust/src/tiny.rs): only to measure and test it.
    #[new]
    #[pyo3(signature = (a, quadratic = None, cubic = None, tiny_guard = true))]
    fn new(
        a: Array<'_>,
        quadratic: Option<Array<'_>>,
        cubic: Option<Array<'_>>,
        tiny_guard: bool,
    ) -> PyResult<Self> {
        Ok(PyPreparedSystem {
            inner: prepare(&a, quadratic.as_ref(), cubic.as_ref())?.with_tiny_guard(tiny_guard),
        })
    }

    /// Whether the subnormal guard is on.
    #[getter]
    fn tiny_guard(&self) -> bool {
        self.inner.tiny_guard()
    }

    /// ‖θ‖∞ at and below which the force is skipped (−1 without a force; rust/src/tiny.rs).
    #[getter]
    fn force_threshold(&self) -> f64 {
        self.inner.force_threshold()
    }

    /// State size n.
    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }

    /// Modal coordinates m of the nonlinear force (0 if linear).
    #[getter]
    fn n_modes(&self) -> usize {
        self.inner.n_modes()
    }

    /// The kernels chosen at construction: "avx2-fma" or "portable".
    #[getter]
    fn kernels(&self) -> &'static str {
        self.inner.kernels().name()
    }

    /// The right-hand side at state `x` (with the force unless `nonlinear` is false).
    #[pyo3(signature = (x, nonlinear = true))]
    fn rhs<'py>(
        &self,
        py: Python<'py>,
        x: Array<'py>,
        nonlinear: bool,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = vector("x", &x, self.inner.n_states())?;
        let rhs = self.inner.rhs(nonlinear);
        let (mut out, mut work) = (vec![0.0; rhs.n()], vec![0.0; rhs.work_len()]);
        rhs.eval(&x, &mut out, &mut work);
        Ok(out.into_pyarray(py))
    }

    /// RK4 from `x0` at `t0` with `n_steps` steps of `dt` (the GIL released), keeping `c @ x` every `every`
    /// steps and the zero crossings of each event row (direction 1 up, -1 down, 0 both). `nonlinear=False`
    /// skips the force; `step0`: steps taken before `x0` (x0 is the state at `t0 + step0·dt`, times are
    /// `t0 + (step0 + s)·dt`). Returns the same dict as `integrate`.
    #[pyo3(signature = (c, x0, t0, dt, n_steps, every = 1, bound = f64::INFINITY, event_rows = None,
                        event_directions = Vec::new(), event_state = false, nonlinear = true, step0 = 0))]
    #[allow(clippy::too_many_arguments)]
    fn integrate<'py>(
        &self,
        py: Python<'py>,
        c: Array<'py>,
        x0: Array<'py>,
        t0: f64,
        dt: f64,
        n_steps: i64,
        every: i64,
        bound: f64,
        event_rows: Option<Array<'py>>,
        event_directions: Vec<i64>,
        event_state: bool,
        nonlinear: bool,
        step0: i64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let sys = &self.inner;
        let n = sys.n_states();
        let s = settings(t0, dt, n_steps, every, bound, event_state, step0)?;
        let x0 = vector("x0", &x0, n)?;
        let cm = output_matrix("c", &c, n, sys.kernels())?;
        let events = event_specs("event_rows", event_rows.as_ref(), &event_directions, n)?;
        let run = run_single(py, sys.rhs(nonlinear), &cm, &x0, s, &events)?;
        run_to_dict(py, run, cm.n_rows())
    }

    /// The Jacobian J(x) of the right-hand side (with the force unless `nonlinear` is false) as a dense
    /// n × n array: A plus ∂h̃/∂θ in the θ̇ rows (docs/dynamics.md §4).
    #[pyo3(signature = (x, nonlinear = true))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        x: Array<'py>,
        nonlinear: bool,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        tangent::jacobian(py, &self.inner, &x, nonlinear)
    }

    /// J(x) v for v of shape (n,), or J(x) V for V of shape (n, k) (the vectors are its columns); the
    /// result has the shape of v.
    #[pyo3(signature = (x, v, nonlinear = true))]
    fn jacobian_apply<'py>(
        &self,
        py: Python<'py>,
        x: Array<'py>,
        v: Array<'py>,
        nonlinear: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        tangent::jacobian_apply(py, &self.inner, &x, &v, nonlinear)
    }

    /// RK4 from `x0` with the tangent vectors `v0` ((n,) or (n, k), the vectors its columns) carried by the
    /// exact derivative of the RK4 map, `n_steps` steps of `dt` (the GIL released, Ctrl-C polled), no
    /// renormalisation. Returns a dict: final_state, final_tangent (the shape of v0), final_time, steps, status
    /// ("completed", "diverged", "interrupted"), stop_time, message.
    #[pyo3(signature = (x0, v0, t0, dt, n_steps, nonlinear = true, bound = f64::INFINITY, step0 = 0))]
    #[allow(clippy::too_many_arguments)]
    fn tangent_integrate<'py>(
        &self,
        py: Python<'py>,
        x0: Array<'py>,
        v0: Array<'py>,
        t0: f64,
        dt: f64,
        n_steps: i64,
        nonlinear: bool,
        bound: f64,
        step0: i64,
    ) -> PyResult<Bound<'py, PyDict>> {
        tangent::tangent_integrate(
            py,
            &self.inner,
            &x0,
            &v0,
            t0,
            dt,
            n_steps,
            nonlinear,
            bound,
            step0,
        )
    }

    /// The tangent-linear RK4 run with the k vectors of `v0` ((n, k) or (n,)) orthonormalised every
    /// `qr_every` steps in the inner product Σ weights_i u_i v_i (weights: n positive values), recording ln R_jj
    /// (Benettin et al. 1980; docs/dynamics.md §4). Returns a dict: times (n_qr,), log_growth (n_qr × k),
    /// final_state and final_tangent (the shape of v0, orthonormal) at the last orthonormalisation, final_time, steps,
    /// status, stop_time, message.
    #[pyo3(signature = (x0, v0, t0, dt, n_steps, qr_every, weights, nonlinear = true, bound = f64::INFINITY,
                        step0 = 0))]
    #[allow(clippy::too_many_arguments)]
    fn lyapunov<'py>(
        &self,
        py: Python<'py>,
        x0: Array<'py>,
        v0: Array<'py>,
        t0: f64,
        dt: f64,
        n_steps: i64,
        qr_every: i64,
        weights: Array<'py>,
        nonlinear: bool,
        bound: f64,
        step0: i64,
    ) -> PyResult<Bound<'py, PyDict>> {
        tangent::lyapunov(
            py,
            &self.inner,
            &x0,
            &v0,
            t0,
            dt,
            n_steps,
            qr_every,
            &weights,
            nonlinear,
            bound,
            step0,
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "PreparedSystem(n_states={}, n_modes={}, kernels='{}')",
            self.inner.n_states(),
            self.inner.n_modes(),
            self.inner.kernels().name()
        )
    }
}

/// A length that must be one per system of an ensemble of `k`: an error naming the argument otherwise.
fn per_system(name: &str, k: usize, len: usize) -> Result<(), CoreError> {
    if len != k {
        return Err(CoreError::shape(
            name,
            format!("{} (one per system)", shape1(k)),
            shape1(len),
        ));
    }
    Ok(())
}

/// The members of an ensemble, checked: the prepared systems (one state size `n`), and each member's initial
/// state, output rows (its own modes) and event rows.
struct Members<'a> {
    systems: Vec<&'a PreparedSystem>,
    starts: Vec<Vec<f64>>,
    outputs: Vec<RowSegments>,
    events: Vec<Vec<EventSpec>>,
}

fn ensemble_members<'a>(
    systems: &'a [Bound<'_, PyPreparedSystem>],
    x0s: &[Array<'_>],
    outputs: &[Array<'_>],
    event_rows: Option<&[Array<'_>]>,
    event_directions: &[i64],
) -> Result<Members<'a>, CoreError> {
    let k = systems.len();
    per_system("x0s", k, x0s.len())?;
    per_system("outputs", k, outputs.len())?;
    if let Some(rows) = event_rows {
        per_system("event_rows", k, rows.len())?;
    }
    let systems: Vec<&PreparedSystem> = systems.iter().map(|b| &b.get().inner).collect();
    let n = systems.first().map_or(0, |s| s.n_states());
    if let Some((index, sys)) = systems.iter().enumerate().find(|(_, s)| s.n_states() != n) {
        return Err(CoreError::StateSizes {
            first: n,
            index,
            n: sys.n_states(),
        });
    }
    let mut members = Members {
        starts: Vec::with_capacity(k),
        outputs: Vec::with_capacity(k),
        events: Vec::with_capacity(k),
        systems,
    };
    for (i, sys) in members.systems.iter().enumerate() {
        members
            .starts
            .push(vector(&format!("x0s[{i}]"), &x0s[i], n)?.into_owned());
        members.outputs.push(output_matrix(
            &format!("outputs[{i}]"),
            &outputs[i],
            n,
            sys.kernels(),
        )?);
        members.events.push(event_specs(
            &format!("event_rows[{i}]"),
            event_rows.map(|r| &r[i]),
            event_directions,
            n,
        )?);
    }
    Ok(members)
}

/// Integrate many prepared systems in parallel on `threads` threads (0: all cores), each from its own
/// initial state with its own output matrix and event rows (`outputs[i]`, `event_rows[i]`); settings and
/// event directions are shared. Every system must have the same state size. Ctrl-C stops every member.
#[pyfunction]
#[pyo3(signature = (systems, x0s, outputs, t0, dt, n_steps, every = 1, bound = f64::INFINITY, event_rows = None,
                    event_directions = Vec::new(), threads = 0, event_state = false, nonlinear = true, step0 = 0))]
#[allow(clippy::too_many_arguments)]
fn integrate_ensemble_prepared<'py>(
    py: Python<'py>,
    systems: Vec<Bound<'py, PyPreparedSystem>>,
    x0s: Vec<Array<'py>>,
    outputs: Vec<Array<'py>>,
    t0: f64,
    dt: f64,
    n_steps: i64,
    every: i64,
    bound: f64,
    event_rows: Option<Vec<Array<'py>>>,
    event_directions: Vec<i64>,
    threads: i64,
    event_state: bool,
    nonlinear: bool,
    step0: i64,
) -> PyResult<Bound<'py, PyList>> {
    let s = settings(t0, dt, n_steps, every, bound, event_state, step0)?;
    let threads = thread_count(threads)?;
    let Members {
        systems,
        starts,
        outputs: cs,
        events: evs,
    } = ensemble_members(
        &systems,
        &x0s,
        &outputs,
        event_rows.as_deref(),
        &event_directions,
    )?;
    let jobs: Vec<Job<'_>> = systems
        .iter()
        .zip(starts)
        .zip(cs.iter().zip(&evs))
        .map(|((sys, x0), (c, events))| Job {
            rhs: sys.rhs(nonlinear),
            x0,
            c,
            events,
        })
        .collect();
    let runs = run_ensemble(py, &jobs, s, threads)?;
    runs_to_list(py, runs, cs.iter().map(|c| c.n_rows()))
}

/// The compiled core of twbrs.
#[pymodule]
#[pyo3(name = "_core")]
fn twbrs_core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPreparedSystem>()?;
    m.add_function(wrap_pyfunction!(integrate_ensemble_prepared, m)?)?;
    dop853::register(m)?;
    rational::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
