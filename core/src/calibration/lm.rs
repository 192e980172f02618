//! A small Levenberg-Marquardt least-squares solver for the calibration fits (9
//! parameters, tens to hundreds of residuals): numeric forward-difference Jacobian, normal
//! equations damped by `λ·diag(JᵀJ)` (Marquardt, "An algorithm for least-squares estimation
//! of nonlinear parameters", SIAM J. Appl. Math. 11(2), 1963), and Nielsen's update of `λ`
//! (Madsen, Nielsen and Tingleff, "Methods for non-linear least squares problems", 2nd ed.
//! 2004, §3.2, eq. 3.16).

use crate::linalg::{self, Mat};

/// What the solver returns.
#[derive(Debug, Clone)]
pub(crate) struct LmResult<const N: usize> {
    /// The parameters at the minimum found.
    pub params: [f64; N],
    /// `Σ rᵢ²` there.
    pub cost: f64,
    /// Number of residuals.
    pub residuals: usize,
    /// `JᵀJ` there (for the parameters' covariance, `(JᵀJ)⁻¹·σ²`).
    pub jtj: Mat<N>,
    /// Iterations used.
    pub iterations: usize,
    /// Whether a stopping test (small step or small relative decrease) was met before the
    /// iteration limit, with a finite cost.
    pub converged: bool,
}

impl<const N: usize> LmResult<N> {
    /// Standard deviations of the parameters, `√diag((JᵀJ)⁻¹ · cost/(m − n))`; `None` when
    /// `JᵀJ` is singular or there are no degrees of freedom.
    pub fn sigmas(&self) -> Option<[f64; N]> {
        if self.residuals <= N {
            return None;
        }
        let s2 = self.cost / (self.residuals - N) as f64;
        let inv = linalg::spd_inverse(&self.jtj)?;
        Some(std::array::from_fn(|i| (inv[i][i].max(0.0) * s2).sqrt()))
    }
}

fn cost_of(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// Minimises `Σ rᵢ(x)²` from `x0`. `residuals(x, out)` fills `out` (cleared first) with
/// the same number of residuals every call; `steps[j]` is the finite-difference step of
/// parameter `j`. Never panics; a non-finite cost stops the search (not converged).
pub(crate) fn minimise<const N: usize>(
    x0: [f64; N],
    steps: &[f64; N],
    max_iterations: usize,
    mut residuals: impl FnMut(&[f64; N], &mut Vec<f64>),
) -> LmResult<N> {
    let mut x = x0;
    let mut r = Vec::new();
    residuals(&x, &mut r);
    let m = r.len();
    let mut cost = cost_of(&r);
    let mut jac = vec![[0.0; N]; m];
    let mut r_step = Vec::with_capacity(m);
    let mut lambda = -1.0;
    let mut nu = 2.0;
    let mut converged = false;
    let mut iterations = 0;
    let mut jtj = linalg::zeros::<N>();
    let mut stale = true;
    let mut g = [0.0; N];
    while iterations < max_iterations && cost.is_finite() {
        iterations += 1;
        if stale {
            (jtj, g) = normal_equations(&x, steps, &r, &mut r_step, &mut jac, &mut residuals);
            stale = false;
        }
        if lambda < 0.0 {
            let max_diag = (0..N).map(|i| jtj[i][i]).fold(0.0, f64::max);
            lambda = 1e-3 * max_diag.max(1e-30);
        }
        let mut a = jtj;
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += lambda * jtj[i][i].max(1e-12);
        }
        let Some(l) = linalg::cholesky(&a) else {
            lambda *= nu;
            nu *= 2.0;
            continue;
        };
        let minus_g: [f64; N] = std::array::from_fn(|i| -g[i]);
        let dx = linalg::solve(&l, &minus_g);
        let step_norm = dx.iter().map(|v| v * v).sum::<f64>().sqrt();
        let x_norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let trial: [f64; N] = std::array::from_fn(|i| x[i] + dx[i]);
        residuals(&trial, &mut r_step);
        let trial_cost = cost_of(&r_step);
        // Gain ratio: actual over predicted decrease (Madsen et al. eq. 2.18 with the
        // damped model): ½dxᵀ(λ·D·dx − g) with D = diag(JᵀJ).
        let predicted: f64 = (0..N)
            .map(|i| dx[i] * (lambda * jtj[i][i].max(1e-12) * dx[i] - g[i]))
            .sum();
        let rho = (cost - trial_cost) / predicted.max(1e-300);
        if trial_cost.is_finite() && trial_cost < cost && rho > 0.0 {
            let decrease = (cost - trial_cost) / cost.max(1e-300);
            x = trial;
            std::mem::swap(&mut r, &mut r_step);
            cost = trial_cost;
            lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
            nu = 2.0;
            stale = true;
            if decrease < 1e-10 || step_norm < 1e-12 * (x_norm + 1e-12) || cost < 1e-30 {
                converged = true;
                break;
            }
        } else {
            if step_norm < 1e-12 * (x_norm + 1e-12) {
                converged = true;
                break;
            }
            lambda *= nu;
            nu *= 2.0;
        }
    }
    if stale && cost.is_finite() {
        // The Jacobian at the final point, for the covariance.
        (jtj, _) = normal_equations(&x, steps, &r, &mut r_step, &mut jac, &mut residuals);
    }
    LmResult {
        params: x,
        cost,
        residuals: m,
        jtj,
        iterations,
        converged: converged && cost.is_finite(),
    }
}

/// `JᵀJ` and `Jᵀr` at `x`, with the Jacobian `J` by forward differences of `steps` (written
/// into `jac`; `r` holds the residuals at `x`, `r_step` is scratch).
fn normal_equations<const N: usize>(
    x: &[f64; N],
    steps: &[f64; N],
    r: &[f64],
    r_step: &mut Vec<f64>,
    jac: &mut [[f64; N]],
    residuals: &mut impl FnMut(&[f64; N], &mut Vec<f64>),
) -> ([[f64; N]; N], [f64; N]) {
    for j in 0..N {
        let mut xj = *x;
        xj[j] += steps[j];
        residuals(&xj, r_step);
        for (row, (a, b)) in jac.iter_mut().zip(r_step.iter().zip(r)) {
            row[j] = (a - b) / steps[j];
        }
    }
    let mut jtj = linalg::zeros::<N>();
    let mut g = [0.0; N];
    for (row, ri) in jac.iter().zip(r) {
        for a in 0..N {
            g[a] += row[a] * ri;
            for b in 0..N {
                jtj[a][b] += row[a] * row[b];
            }
        }
    }
    (jtj, g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_an_exponential_decay() {
        // y = a·exp(−b·t) + c, noiseless: the solver must find (2, 0.7, 0.3) from (1, 1, 0).
        let t: Vec<f64> = (0..40).map(|i| f64::from(i) * 0.1).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * (-0.7 * t).exp() + 0.3).collect();
        let res = minimise([1.0, 1.0, 0.0], &[1e-7; 3], 200, |p, out| {
            out.clear();
            out.extend(
                t.iter()
                    .zip(&y)
                    .map(|(t, y)| p[0] * (-p[1] * t).exp() + p[2] - y),
            );
        });
        assert!(res.converged, "{res:?}");
        for (got, want) in res.params.iter().zip([2.0, 0.7, 0.3]) {
            assert!((got - want).abs() < 1e-6, "{:?}", res.params);
        }
    }
}
