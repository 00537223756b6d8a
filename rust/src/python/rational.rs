//! Bindings of the rational eigenproblem (`crate::rational`): batched Newton and determinant phases for the
//! tracking flutter solution. Arrays come in without copies when C-contiguous; the work runs without the GIL.

use numpy::{
    Complex64, IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use super::{shape_text, values};
use crate::error::CoreError;
use crate::rational::Batch;

type Real<'py> = PyReadonlyArrayDyn<'py, f64>;
type Cplx<'py> = PyReadonlyArrayDyn<'py, Complex64>;

/// (B, 2 + 2L, w) coefficients, (B, L) rates and the optional (w, m²) row basis: returns (B, L, m).
fn batch_shape(
    c: &Real<'_>,
    rate: &Real<'_>,
    basis: Option<&Real<'_>>,
) -> Result<(usize, usize, usize), CoreError> {
    let (b, l) = match *rate.shape() {
        [b, l] if l > 0 => (b, l),
        ref other => {
            return Err(CoreError::shape(
                "rate",
                "(B, L) with L >= 1",
                shape_text(other),
            ))
        }
    };
    let square = |n: usize| {
        let m = (n as f64).sqrt().round() as usize;
        (m * m == n).then_some(m)
    };
    let (width, m) = match basis.map(|q| q.shape()) {
        None => match *c.shape() {
            [_, _, w] => (w, square(w)),
            _ => (0, None),
        },
        Some(&[w, m2]) if w > 0 && square(m2).is_some() => (w, square(m2)),
        Some(other) => {
            return Err(CoreError::shape(
                "basis",
                "(w, m²) with w >= 1",
                shape_text(other),
            ))
        }
    };
    match (c.shape(), m) {
        (&[cb, rows, w], Some(m)) if cb == b && rows == 2 + 2 * l && w == width => Ok((b, l, m)),
        (other, _) => Err(CoreError::shape(
            "C",
            match basis {
                Some(_) => format!("({b}, {}, {width}) (rows in the basis)", 2 + 2 * l),
                None => format!("({b}, {}, m²)", 2 + 2 * l),
            },
            shape_text(other),
        )),
    }
}

/// Newton on the bordered systems [T(λ) x = 0, uᵀx = 1] (u = conj(x₀/|x₀|)) for K branches at each of B Mach
/// numbers (docs/flutter.md §3.2). C: (B, 2 + 2L, m²), rate: (B, L) 1/s, lam: (B, K) complex 1/s, x: (B, K, m)
/// complex. With dC and drate (their Mach derivatives) also dλ/dM. With `basis` Q (w, m²), C and dC hold the
/// coefficients in its rows (B, 2 + 2L, w). Returns (λ (B, K), x (B, K, m) unit norm, converged (B, K) bool,
/// dλ/dM (B, K) or None).
#[pyfunction]
#[pyo3(signature = (c, rate, lam, x, tol, max_iter = 12, dc = None, drate = None, basis = None))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn rational_newton<'py>(
    py: Python<'py>,
    c: Real<'py>,
    rate: Real<'py>,
    lam: Cplx<'py>,
    x: Cplx<'py>,
    tol: f64,
    max_iter: i64,
    dc: Option<Real<'py>>,
    drate: Option<Real<'py>>,
    basis: Option<Real<'py>>,
) -> PyResult<(
    Bound<'py, PyArrayDyn<Complex64>>,
    Bound<'py, PyArrayDyn<Complex64>>,
    Bound<'py, PyArrayDyn<bool>>,
    Option<Bound<'py, PyArrayDyn<Complex64>>>,
)> {
    let (b, l, m) = batch_shape(&c, &rate, basis.as_ref())?;
    let max_iter = usize::try_from(max_iter)
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(|| CoreError::invalid("max_iter", max_iter, ">= 1"))?;
    let k = match (lam.shape(), x.shape()) {
        ([lb, k], [xb, xk, xm]) if *lb == b && *xb == b && xk == k && *xm == m => *k,
        (ls, xs) => {
            return Err(CoreError::shape(
                "lam, x",
                format!("({b}, K) and ({b}, K, {m})"),
                format!("{} and {}", shape_text(ls), shape_text(xs)),
            )
            .into())
        }
    };
    let derivative = match (&dc, &drate) {
        (Some(dc), Some(dr)) => {
            if dc.shape() != c.shape() || dr.shape() != rate.shape() {
                return Err(CoreError::shape(
                    "dc, drate",
                    format!("{} and {}", shape_text(c.shape()), shape_text(rate.shape())),
                    format!("{} and {}", shape_text(dc.shape()), shape_text(dr.shape())),
                )
                .into());
            }
            Some((values(dc), values(dr)))
        }
        (None, None) => None,
        _ => {
            return Err(CoreError::Missing {
                name: if dc.is_none() { "dc" } else { "drate" }.into(),
                reason: "the Mach derivatives dc and drate are given together".into(),
            }
            .into())
        }
    };
    let (cv, rv, lv, xv) = (values(&c), values(&rate), values(&lam), values(&x));
    let qv = basis.as_ref().map(values);
    let branches = py.detach(|| {
        let mach = derivative.as_ref().map(|(dc, dr)| (&dc[..], &dr[..]));
        Batch::new(&cv, &rv, l, m, mach, qv.as_deref())?.newton(&lv, &xv, tol, max_iter)
    })?;
    let lam_out: Vec<Complex64> = branches.iter().map(|br| br.lam).collect();
    let x_out: Vec<Complex64> = branches
        .iter()
        .flat_map(|br| br.x.iter().copied())
        .collect();
    let ok: Vec<bool> = branches.iter().map(|br| br.converged).collect();
    let d = derivative.map(|_| {
        branches
            .iter()
            .map(|br| {
                br.mach_derivative
                    .unwrap_or(Complex64::new(f64::NAN, f64::NAN))
            })
            .collect::<Vec<_>>()
    });
    Ok((
        lam_out.into_pyarray(py).reshape(vec![b, k])?,
        x_out.into_pyarray(py).reshape(vec![b, k, m])?,
        ok.into_pyarray(py).reshape(vec![b, k])?,
        d.map(|d| d.into_pyarray(py).reshape(vec![b, k]))
            .transpose()?,
    ))
}

/// arg det T(λ) (rad, in (−π, π]; NaN where T(λ) is singular) at λ (Q, P) complex 1/s, row q of λ at the Mach
/// number `entry[q]` of the batch C (B, 2 + 2L, m²) (or (B, 2 + 2L, w) in the rows of `basis` (w, m²)), rate (B, L)
/// 1/s (docs/flutter.md §3.4).
#[pyfunction]
#[pyo3(signature = (c, rate, entry, lam, basis = None))]
fn rational_det_phase<'py>(
    py: Python<'py>,
    c: Real<'py>,
    rate: Real<'py>,
    entry: PyReadonlyArrayDyn<'py, i64>,
    lam: Cplx<'py>,
    basis: Option<Real<'py>>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (_, l, m) = batch_shape(&c, &rate, basis.as_ref())?;
    let (q, p) = match (entry.shape(), lam.shape()) {
        ([q], [lq, p]) if lq == q => (*q, *p),
        (es, ls) => {
            return Err(CoreError::shape(
                "entry, lam",
                "(Q,) and (Q, P)",
                format!("{} and {}", shape_text(es), shape_text(ls)),
            )
            .into())
        }
    };
    let entries = values(&entry)
        .iter()
        .map(|&e| usize::try_from(e).map_err(|_| CoreError::invalid("entry", e, ">= 0")))
        .collect::<Result<Vec<usize>, _>>()?;
    let (cv, rv, lv) = (values(&c), values(&rate), values(&lam));
    let qv = basis.as_ref().map(values);
    let phases =
        py.detach(|| Batch::new(&cv, &rv, l, m, None, qv.as_deref())?.det_phases(&entries, &lv))?;
    phases.into_pyarray(py).reshape(vec![q, p])
}

/// Add the functions to the module.
pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(rational_newton, m)?)?;
    m.add_function(wrap_pyfunction!(rational_det_phase, m)?)?;
    Ok(())
}
