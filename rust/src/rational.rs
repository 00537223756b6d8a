//! The m × m rational eigenproblem of the aeroelastic state matrix (docs/flutter.md §3): Newton on its
//! bordered systems and the phase of its determinant, for the tracking flutter solution.
//!
//! Eliminating the lag states and θ̇ = λθ from A x = λ x leaves
//!
//! ```text
//! T(λ) θ = 0,   T(λ) = λ² I − λ A22 − A21 − Σ_j (GP_j + λ GR_j) / (λ + r_j),
//! ```
//!
//! whose zeros are the eigenvalues of A other than the lag rates −r_j (docs/flutter.md §3.1). The real
//! coefficients are stacked as C = [A21; A22; GP_1 … GP_L; GR_1 … GR_L] (2 + 2L rows of m² entries, each row an
//! m × m matrix in row-major order), so that with c_j = 1/(λ + r_j)
//!
//! ```text
//! T(λ)   = λ² I + [−1, −λ, −c_j, −λ c_j] · C
//! T_λ(λ) = 2λ I + [0, −1, c_j², −r_j c_j²] · C
//! T_M(λ) = [−1, −λ, −c_j, −λ c_j] · C_M + [0, 0, c_j² r_j', λ c_j² r_j'] · C      (C_M, r' = d/dM at fixed λ)
//! ```
//!
//! The rows of C span few directions (5–9 of m² = 49 for the built-in cases over a whole Mach range): given an
//! orthonormal row basis Q (w × m²) with C = W Q, the problem is stored as W (rows of w entries) and every
//! combination above is formed in w entries and expanded once, (2 + 2L)·w + w·m² operations instead of
//! (2 + 2L)·m² (docs/flutter.md §3.5).

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::CoreError;

/// Complex double.
pub type C64 = Complex<f64>;

/// T(λ) of one Mach number: the stacked coefficients C ((2 + 2L) × w, row-major) in the rows of the basis Q
/// (w × m², row-major; without a basis w = m² and C holds the m × m matrices themselves), and the lag rates r
/// (L, 1/s).
#[derive(Debug, Clone, Copy)]
pub struct Rational<'a> {
    c: &'a [f64],
    rate: &'a [f64],
    basis: Option<&'a [f64]>,
    m: usize,
}

/// The width of a coefficient row: the basis' row count, or m² without one.
fn row_width(basis: Option<&[f64]>, m: usize) -> Result<usize, CoreError> {
    if m == 0 {
        return Err(CoreError::invalid("m (structural modes)", 0, ">= 1"));
    }
    match basis {
        None => Ok(m * m),
        Some(q) if !q.is_empty() && q.len().is_multiple_of(m * m) => Ok(q.len() / (m * m)),
        Some(q) => Err(CoreError::shape(
            "basis",
            format!("(w, {})", m * m),
            format!("{} values", q.len()),
        )),
    }
}

/// The converged (or last) iterate of Newton on one branch.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// Eigenvalue λ (1/s).
    pub lam: C64,
    /// Right null vector θ of T(λ), unit 2-norm (m).
    pub x: Vec<C64>,
    /// Whether the Newton correction met the convergence test.
    pub converged: bool,
    /// dλ/dM at the solution, when the Mach derivatives were given.
    pub mach_derivative: Option<C64>,
}

impl<'a> Rational<'a> {
    /// The problem from its stacked coefficients; `c` must hold (2 + 2·rate.len()) rows of w entries, w the row
    /// count of `basis` (m² without one).
    pub fn new(
        c: &'a [f64],
        rate: &'a [f64],
        basis: Option<&'a [f64]>,
        m: usize,
    ) -> Result<Self, CoreError> {
        let rows = 2 + 2 * rate.len();
        let w = row_width(basis, m)?;
        if c.len() != rows * w {
            return Err(CoreError::shape(
                "C",
                format!("({rows}, {w})"),
                format!("{} values", c.len()),
            ));
        }
        Ok(Rational { c, rate, basis, m })
    }

    /// Σ_j coef_s[j] C_j for each coefficient set s as an m × m matrix, in one pass over the rows of `c` (real
    /// and imaginary parts accumulated apart, so that the inner loop vectorises; zero coefficients skipped), then
    /// expanded in the basis if there is one.
    fn sums<const S: usize>(&self, c: &[f64], coefs: [&[C64]; S]) -> [DMatrix<C64>; S] {
        let m = self.m;
        let w = c.len() / (2 + 2 * self.rate.len());
        let mut acc = vec![0.0; 2 * S * w];
        for (j, row) in c.chunks_exact(w).enumerate() {
            for (part, coef) in acc.chunks_exact_mut(2 * w).zip(coefs) {
                accumulate(part, coef[j], row);
            }
        }
        if let Some(q) = self.basis {
            let m2 = m * m;
            let mut full = vec![0.0; 2 * S * m2];
            for (part, small) in full.chunks_exact_mut(2 * m2).zip(acc.chunks_exact(2 * w)) {
                let (re, im) = small.split_at(w);
                for ((row, &a), &b) in q.chunks_exact(m2).zip(re).zip(im) {
                    accumulate(part, C64::new(a, b), row);
                }
            }
            acc = full;
        }
        // the sums are row-major: entry (r, s) at r·m + s
        let m2 = m * m;
        std::array::from_fn(|k| {
            let (re, im) = acc[2 * k * m2..2 * (k + 1) * m2].split_at(m2);
            DMatrix::from_fn(m, m, |r, s| C64::new(re[r * m + s], im[r * m + s]))
        })
    }

    /// The values 1/(λ + r_j) and the coefficient row of T at λ, [−1, −λ, −c_j, −λ c_j].
    fn t_row(&self, lam: C64) -> (Vec<C64>, Vec<C64>) {
        let inv: Vec<C64> = self.rate.iter().map(|&r| (lam + r).inv()).collect();
        let mut coef = Vec::with_capacity(2 + 2 * inv.len());
        coef.push(C64::new(-1.0, 0.0));
        coef.push(-lam);
        coef.extend(inv.iter().map(|&c| -c));
        coef.extend(inv.iter().map(|&c| -lam * c));
        (inv, coef)
    }

    /// T(λ) (m × m).
    pub fn t(&self, lam: C64) -> DMatrix<C64> {
        let (_, coef) = self.t_row(lam);
        let [t] = self.sums(self.c, [&coef]);
        add_diagonal(t, lam * lam)
    }

    /// T(λ) and ∂T/∂λ (m × m each).
    pub fn t_and_dt(&self, lam: C64) -> (DMatrix<C64>, DMatrix<C64>) {
        let (inv, coef) = self.t_row(lam);
        let mut dcoef = Vec::with_capacity(coef.len());
        dcoef.push(C64::new(0.0, 0.0));
        dcoef.push(C64::new(-1.0, 0.0));
        dcoef.extend(inv.iter().map(|&c| c * c));
        dcoef.extend(inv.iter().zip(self.rate).map(|(&c, &r)| -c * c * r));
        let [t, dt] = self.sums(self.c, [&coef, &dcoef]);
        (add_diagonal(t, lam * lam), add_diagonal(dt, lam * 2.0))
    }

    /// ∂T/∂M at fixed λ from the Mach derivatives of the coefficients (`dc`, same layout as C) and rates (sizes
    /// checked by the caller).
    fn t_mach(&self, lam: C64, dc: &[f64], drate: &[f64]) -> DMatrix<C64> {
        let (inv, coef) = self.t_row(lam);
        let zero = C64::new(0.0, 0.0);
        let mut rcoef = vec![zero, zero];
        rcoef.extend(inv.iter().zip(drate).map(|(&c, &dr)| c * c * dr));
        rcoef.extend(inv.iter().zip(drate).map(|(&c, &dr)| lam * c * c * dr));
        let [from_dc] = self.sums(dc, [&coef]);
        let [from_rate] = self.sums(self.c, [&rcoef]);
        from_dc + from_rate
    }

    /// arg det T(λ) in (−π, π] (rad), from the LU factors (no overflow of the determinant itself); `None` where
    /// T(λ) is singular or not finite.
    pub fn det_phase(&self, lam: C64) -> Option<f64> {
        let lu = self.t(lam).lu();
        let u = lu.u();
        let mut phase = if lu.p().determinant::<f64>() < 0.0 {
            std::f64::consts::PI
        } else {
            0.0
        };
        for i in 0..self.m {
            let d = u[(i, i)];
            if d == C64::new(0.0, 0.0) || !d.re.is_finite() || !d.im.is_finite() {
                return None;
            }
            phase += d.arg();
        }
        Some(C64::from_polar(1.0, phase).arg())
    }

    /// The bordered Newton matrix [T, T_λ x; uᵀ, 0] at (λ, x) with the residual [−T x; 1 − uᵀx].
    fn bordered(
        &self,
        lam: C64,
        x: &DVector<C64>,
        u: &DVector<C64>,
    ) -> (DMatrix<C64>, DVector<C64>) {
        let m = self.m;
        let (t, dt) = self.t_and_dt(lam);
        let tx = &t * x;
        let dtx = &dt * x;
        let mut j = DMatrix::zeros(m + 1, m + 1);
        j.view_mut((0, 0), (m, m)).copy_from(&t);
        j.view_mut((0, m), (m, 1)).copy_from(&dtx);
        j.view_mut((m, 0), (1, m)).copy_from(&u.transpose());
        let mut rhs = DVector::zeros(m + 1);
        rhs.rows_mut(0, m).copy_from(&(-tx));
        rhs[m] = C64::new(1.0, 0.0) - u.dot(x);
        (j, rhs)
    }

    /// Newton on [T(λ) x = 0, uᵀx = 1] with u = conj(x₀/|x₀|), from (λ₀, x₀), at most `max_iter` iterations.
    /// Converged: the correction |Δλ| is at most `tol` (1/s) and, after the first iteration, contracted by 10 (or is
    /// below 1e-4 `tol`); quadratic convergence then makes λ far more accurate than `tol`. A singular Newton matrix
    /// stops the iteration unconverged. With `mach` = (C_M, r') also dλ/dM, from [T, T_λ x; uᵀ, 0] [x'; λ'] =
    /// [−T_M x; 0] (docs/flutter.md §3.2) with T_M at the solution and the bordered matrix of the last iteration
    /// (one correction of at most `tol` from it: the relative error of dλ/dM is of the order of tol/|λ|); none for a
    /// branch that did not converge.
    pub fn newton(
        &self,
        lam0: C64,
        x0: &[C64],
        tol: f64,
        max_iter: usize,
        mach: Option<MachDerivatives<'_>>,
    ) -> Result<Branch, CoreError> {
        let m = self.m;
        if x0.len() != m {
            return Err(CoreError::shape(
                "x",
                format!("({m},)"),
                format!("{} values", x0.len()),
            ));
        }
        if let Some((dc, drate)) = mach {
            if dc.len() != self.c.len() || drate.len() != self.rate.len() {
                return Err(CoreError::shape(
                    "dC, drate",
                    format!("{} and {} values", self.c.len(), self.rate.len()),
                    format!("{} and {}", dc.len(), drate.len()),
                ));
            }
        }
        let mut x = DVector::from_column_slice(x0);
        let norm = x.norm();
        if norm > 0.0 {
            x /= C64::new(norm, 0.0);
        }
        let u = x.map(|v| v.conj());
        let mut lam = lam0;
        let mut prev = f64::INFINITY;
        let mut converged = false;
        let mut last = None; // the factorised Newton matrix of the last iteration
        for _ in 0..max_iter {
            let (j, rhs) = self.bordered(lam, &x, &u);
            let lu = j.lu();
            let Some(step) = lu.solve(&rhs) else {
                break;
            };
            let ds = step[m].norm();
            if !ds.is_finite() {
                break;
            }
            x += step.rows(0, m);
            lam += step[m];
            let done = ds <= tol && (ds <= 0.1 * prev || ds <= 1e-4 * tol);
            prev = ds;
            last = Some(lu);
            if done {
                converged = true;
                break;
            }
        }
        let mach_derivative = mach.filter(|_| converged).and_then(|(dc, drate)| {
            let mut rhs = DVector::zeros(m + 1);
            rhs.rows_mut(0, m)
                .copy_from(&(-(self.t_mach(lam, dc, drate) * &x)));
            last.as_ref()?.solve(&rhs).map(|s| s[m])
        });
        let norm = x.norm();
        if norm > 0.0 {
            x /= C64::new(norm, 0.0);
        }
        Ok(Branch {
            lam,
            x: x.iter().copied().collect(),
            converged,
            mach_derivative,
        })
    }
}

/// The Mach derivatives (dC/dM, dr/dM) of a problem's coefficients and rates, in their layouts.
pub type MachDerivatives<'a> = (&'a [f64], &'a [f64]);

/// Stacked problems of B Mach numbers: C (B × (2 + 2L) × w, w the row count of the shared basis or m² without
/// one), rates (B × L), and optionally their Mach derivatives of the same shapes.
#[derive(Debug, Clone, Copy)]
pub struct Batch<'a> {
    c: &'a [f64],
    rate: &'a [f64],
    mach: Option<MachDerivatives<'a>>,
    basis: Option<&'a [f64]>,
    n_lags: usize,
    m: usize,
    width: usize,
}

impl<'a> Batch<'a> {
    /// The batch, its sizes checked: `c` holds B·(2 + 2L)·w values for B = rate.len() / L, w the row count of
    /// the shared `basis` (w × m²; m² without one).
    pub fn new(
        c: &'a [f64],
        rate: &'a [f64],
        n_lags: usize,
        m: usize,
        mach: Option<MachDerivatives<'a>>,
        basis: Option<&'a [f64]>,
    ) -> Result<Self, CoreError> {
        let width = row_width(basis, m)?;
        let per = (2 + 2 * n_lags) * width;
        if n_lags == 0 || !rate.len().is_multiple_of(n_lags) || c.len() != rate.len() / n_lags * per
        {
            return Err(CoreError::shape(
                "C",
                format!("(B, {}, {width})", 2 + 2 * n_lags),
                format!("{} values for {} rates", c.len(), rate.len()),
            ));
        }
        if let Some((dc, drate)) = mach {
            if dc.len() != c.len() {
                return Err(CoreError::shape(
                    "dC",
                    "the shape of C",
                    format!("{} values", dc.len()),
                ));
            }
            if drate.len() != rate.len() {
                return Err(CoreError::shape(
                    "drate",
                    "the shape of rate",
                    format!("{} values", drate.len()),
                ));
            }
        }
        Ok(Batch {
            c,
            rate,
            mach,
            basis,
            n_lags,
            m,
            width,
        })
    }

    /// Number of Mach numbers B.
    pub fn len(&self) -> usize {
        self.rate.len() / self.n_lags
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.rate.is_empty()
    }

    fn per(&self) -> usize {
        (2 + 2 * self.n_lags) * self.width
    }

    /// The problem of Mach number `b` with its Mach derivatives (if any).
    fn entry(&self, b: usize) -> (Rational<'a>, Option<MachDerivatives<'a>>) {
        let (per, l) = (self.per(), self.n_lags);
        let p = Rational {
            c: &self.c[b * per..(b + 1) * per],
            rate: &self.rate[b * l..(b + 1) * l],
            basis: self.basis,
            m: self.m,
        };
        let d = self
            .mach
            .map(|(dc, dr)| (&dc[b * per..(b + 1) * per], &dr[b * l..(b + 1) * l]));
        (p, d)
    }

    /// [`Rational::newton`] for K branches at each Mach number: `lam` (B·K) and `x` (B·K·m) the starts, row-major.
    pub fn newton(
        &self,
        lam: &[C64],
        x: &[C64],
        tol: f64,
        max_iter: usize,
    ) -> Result<Vec<Branch>, CoreError> {
        if !(tol.is_finite() && tol > 0.0) {
            return Err(CoreError::invalid("tol", tol, "> 0, finite"));
        }
        if max_iter == 0 {
            return Err(CoreError::invalid("max_iter", 0, ">= 1"));
        }
        let b = self.len();
        if b == 0 && lam.is_empty() && x.is_empty() {
            return Ok(Vec::new());
        }
        if b == 0 || !lam.len().is_multiple_of(b) || x.len() != lam.len() * self.m {
            return Err(CoreError::shape(
                "lam, x",
                format!("(B, K) and (B, K, {}) with B = {b}", self.m),
                format!("{} and {} values", lam.len(), x.len()),
            ));
        }
        let k = lam.len() / b;
        (0..lam.len())
            .map(|i| {
                let (p, d) = self.entry(i / k);
                p.newton(lam[i], &x[i * self.m..(i + 1) * self.m], tol, max_iter, d)
            })
            .collect()
    }

    /// arg det T(λ) (rad, NaN where T is singular) at P values of λ for each of Q entries: `entry` (Q) the Mach
    /// number of each row of `lam` (Q·P, row-major).
    pub fn det_phases(&self, entry: &[usize], lam: &[C64]) -> Result<Vec<f64>, CoreError> {
        if let Some(&e) = entry.iter().find(|&&e| e >= self.len()) {
            let valid = match self.len() {
                0 => "none (the batch is empty)".to_string(),
                b => format!("0 … {}", b - 1),
            };
            return Err(CoreError::invalid("entry", e, valid));
        }
        if entry.is_empty() && lam.is_empty() {
            return Ok(Vec::new());
        }
        if entry.is_empty() || !lam.len().is_multiple_of(entry.len()) {
            return Err(CoreError::shape(
                "lam",
                format!("({}, P)", entry.len()),
                format!("{} values", lam.len()),
            ));
        }
        let p = lam.len() / entry.len();
        Ok(lam
            .iter()
            .enumerate()
            .map(|(i, &z)| self.entry(entry[i / p]).0.det_phase(z).unwrap_or(f64::NAN))
            .collect())
    }
}

/// part = [re; im] (two halves of row.len()) += a · row, for a real row (skipped for a = 0).
fn accumulate(part: &mut [f64], a: C64, row: &[f64]) {
    if a == C64::new(0.0, 0.0) {
        return;
    }
    let (re, im) = part.split_at_mut(row.len());
    for ((&v, r), i) in row.iter().zip(re).zip(im) {
        *r += a.re * v;
        *i += a.im * v;
    }
}

/// `t` + `diag`·I.
fn add_diagonal(mut t: DMatrix<C64>, diag: C64) -> DMatrix<C64> {
    for i in 0..t.nrows() {
        t[(i, i)] += diag;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2-mode problem with one lag state: T(λ) = λ²I − λA22 − A21 − (GP + λGR)/(λ + r).
    fn example() -> (Vec<f64>, Vec<f64>) {
        let a21 = [-4.0, 0.3, 0.2, -9.0];
        let a22 = [-0.1, 0.05, 0.0, -0.2];
        let gp = [0.5, 0.1, -0.2, 0.3];
        let gr = [0.05, 0.0, 0.02, -0.04];
        let c = [a21, a22, gp, gr].concat();
        (c, vec![0.7])
    }

    /// The state matrix A of the example, 5 × 5 (θ, θ̇, lag), whose eigenvalues are T's zeros.
    fn state_matrix() -> DMatrix<f64> {
        // lag w: ẇ = −r w + θ; forces GP w + GR (θ̇ − ... ) written so that eliminating w gives T above:
        // w = θ/(λ + r) and the force term (GP + λ GR) w = (GP + λGR) θ/(λ + r); with ẇ = λw,
        // λ GR w = GR (θ − r w), so the force is (GP − r GR) w + GR θ.
        let (c, rate) = example();
        let r = rate[0];
        let at = |k: usize, i: usize, j: usize| c[k * 4 + i * 2 + j];
        let mut a = DMatrix::zeros(6, 6);
        for i in 0..2 {
            a[(i, 2 + i)] = 1.0;
            a[(4 + i, i)] = 1.0; // one lag state per mode: ẇ_i = −r w_i + θ_i
            a[(4 + i, 4 + i)] = -r;
            for j in 0..2 {
                a[(2 + i, j)] = at(0, i, j) + at(3, i, j);
                a[(2 + i, 2 + j)] = at(1, i, j);
                a[(2 + i, 4 + j)] = at(2, i, j) - r * at(3, i, j);
            }
        }
        a
    }

    #[test]
    fn newton_lands_on_an_eigenvalue_of_the_state_matrix() {
        let (c, rate) = example();
        let p = Rational::new(&c, &rate, None, 2).unwrap();
        let ev = state_matrix().complex_eigenvalues();
        let upper: Vec<C64> = ev.iter().copied().filter(|z| z.im > 0.5).collect();
        assert_eq!(upper.len(), 2);
        for target in upper {
            let start = target + C64::new(0.02, -0.03);
            let svd = p.t(start).svd(false, true);
            let k = svd.singular_values.imin();
            let v_t = svd.v_t.unwrap();
            let x0: Vec<C64> = (0..2).map(|i| v_t[(k, i)].conj()).collect();
            let b = p.newton(start, &x0, 1e-10, 20, None).unwrap();
            assert!(b.converged);
            assert!((b.lam - target).norm() < 1e-9, "{} vs {}", b.lam, target);
            let res = p.t(b.lam) * DVector::from_column_slice(&b.x);
            assert!(res.norm() < 1e-9);
        }
    }

    #[test]
    fn mach_derivative_matches_a_finite_difference() {
        let (c, rate) = example();
        let dc: Vec<f64> = (0..c.len())
            .map(|k| 0.1 * ((k as f64) * 0.7).sin())
            .collect();
        let drate = vec![0.3];
        let at = |h: f64| -> (Vec<f64>, Vec<f64>) {
            (
                c.iter().zip(&dc).map(|(a, d)| a + h * d).collect(),
                vec![rate[0] + h * drate[0]],
            )
        };
        let start = C64::new(-0.05, 2.0);
        let x0 = [C64::new(1.0, 0.0), C64::new(0.0, 0.0)];
        let p = Rational::new(&c, &rate, None, 2).unwrap();
        let b = p
            .newton(start, &x0, 1e-12, 30, Some((&dc, &drate)))
            .unwrap();
        assert!(p.newton(start, &x0[..1], 1e-12, 30, None).is_err());
        assert!(p
            .newton(start, &x0, 1e-12, 30, Some((&dc[1..], &drate)))
            .is_err());
        let h = 1e-6;
        let (cp, rp) = at(h);
        let (cm, rm) = at(-h);
        let lp = Rational::new(&cp, &rp, None, 2)
            .unwrap()
            .newton(b.lam, &b.x, 1e-13, 30, None)
            .unwrap()
            .lam;
        let lm = Rational::new(&cm, &rm, None, 2)
            .unwrap()
            .newton(b.lam, &b.x, 1e-13, 30, None)
            .unwrap()
            .lam;
        let fd = (lp - lm) / (2.0 * h);
        let d = b.mach_derivative.unwrap();
        assert!((d - fd).norm() < 1e-7 * (1.0 + fd.norm()), "{d} vs {fd}");
    }

    #[test]
    fn det_phase_is_the_argument_of_the_determinant() {
        let (c, rate) = example();
        let p = Rational::new(&c, &rate, None, 2).unwrap();
        for lam in [C64::new(0.1, 0.3), C64::new(-0.2, 2.5), C64::new(3.0, -1.0)] {
            let det = p.t(lam).determinant();
            let ph = p.det_phase(lam).unwrap();
            assert!((ph - det.arg()).abs() < 1e-12, "{ph} vs {}", det.arg());
        }
    }

    #[test]
    fn batch_entries_are_their_own_problems() {
        let (c, rate) = example();
        let c2: Vec<f64> = c.iter().map(|v| 1.1 * v).collect();
        let cc = [c.clone(), c2.clone()].concat();
        let rr = [rate.clone(), vec![0.9]].concat();
        let batch = Batch::new(&cc, &rr, 1, 2, None, None).unwrap();
        let lam = [C64::new(0.0, 2.0), C64::new(0.0, 2.1)];
        let x = [
            C64::new(1.0, 0.0),
            C64::new(0.1, 0.0),
            C64::new(1.0, 0.0),
            C64::new(0.1, 0.0),
        ];
        let out = batch.newton(&lam, &x, 1e-10, 20).unwrap();
        let own = Rational::new(&c2, &[0.9], None, 2)
            .unwrap()
            .newton(lam[1], &x[2..], 1e-10, 20, None)
            .unwrap();
        assert_eq!(out[1], own);
        let ph = batch.det_phases(&[1], &[C64::new(0.3, 1.0)]).unwrap();
        assert_eq!(ph[0], own_phase(&c2, 0.9, C64::new(0.3, 1.0)));
        assert!(batch.det_phases(&[2], &[C64::new(0.3, 1.0)]).is_err());
        assert!(batch.newton(&lam, &x, 0.0, 20).is_err());
        let empty = Batch::new(&[], &[], 1, 2, None, None).unwrap();
        assert_eq!(empty.newton(&[], &[], 1e-10, 20).unwrap(), vec![]);
        assert_eq!(empty.det_phases(&[], &[]).unwrap(), Vec::<f64>::new());
        assert!(empty.det_phases(&[0], &[lam[0]]).is_err());
        assert!(batch.newton(&lam, &x, 1e-10, 0).is_err());
    }

    fn own_phase(c: &[f64], r: f64, lam: C64) -> f64 {
        Rational::new(c, &[r], None, 2)
            .unwrap()
            .det_phase(lam)
            .unwrap()
    }

    #[test]
    fn a_row_basis_gives_the_same_problem() {
        // C = W Q with Q two orthonormal rows of m² = 4 entries: the problem in W and Q is the problem in C
        let q = [0.6, 0.0, 0.8, 0.0, 0.0, 1.0, 0.0, 0.0];
        let w: Vec<f64> = (0..8).map(|k| ((k as f64) * 1.3).cos() * 3.0).collect();
        let c: Vec<f64> = (0..4)
            .flat_map(|j| {
                let w = &w;
                (0..4).map(move |e| w[2 * j] * q[e] + w[2 * j + 1] * q[4 + e])
            })
            .collect();
        let full = Rational::new(&c, &[0.7], None, 2).unwrap();
        let small = Rational::new(&w, &[0.7], Some(&q), 2).unwrap();
        let lam = C64::new(-0.3, 1.7);
        let (t, dt) = full.t_and_dt(lam);
        let (ts, dts) = small.t_and_dt(lam);
        assert!((t - ts).norm() < 1e-13 && (dt - dts).norm() < 1e-13);
        assert!((full.det_phase(lam).unwrap() - small.det_phase(lam).unwrap()).abs() < 1e-13);
        assert!(Rational::new(&w, &[0.7], Some(&q[..7]), 2).is_err());
        assert!(Rational::new(&[], &[0.7], None, 0).is_err());
    }

    #[test]
    fn wrong_coefficient_size_is_refused() {
        let err = Rational::new(&[0.0; 15], &[0.7], None, 2).unwrap_err();
        assert!(err.to_string().contains("C"));
    }
}
