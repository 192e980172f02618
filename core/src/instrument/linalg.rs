//! Dense `N×N` matrices as `[[f64; N]; N]` (row-major) with the few operations the
//! instrument filter and its smoother need. Sizes are compile-time constants so the loops
//! unroll; no allocation.

// Index loops read like the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

/// An `N×N` matrix, row-major.
pub type Mat<const N: usize> = [[f64; N]; N];

/// The zero matrix.
pub const fn zeros<const N: usize>() -> Mat<N> {
    [[0.0; N]; N]
}

/// The identity.
pub fn identity<const N: usize>() -> Mat<N> {
    let mut m = zeros::<N>();
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

/// `a · b`, skipping zero entries of `a` (transition matrices are sparse).
pub fn mul<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    let mut out = zeros::<N>();
    for i in 0..N {
        for k in 0..N {
            let aik = a[i][k];
            if aik == 0.0 {
                continue;
            }
            for j in 0..N {
                out[i][j] += aik * b[k][j];
            }
        }
    }
    out
}

/// `m · v`.
pub fn mul_vec<const N: usize>(m: &Mat<N>, v: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|i| (0..N).map(|k| m[i][k] * v[k]).sum())
}

/// `mᵀ`.
pub fn transpose<const N: usize>(m: &Mat<N>) -> Mat<N> {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

/// Solves `a x = b` for symmetric positive-definite `a` given its Cholesky factor `l`.
pub fn solve<const N: usize>(l: &Mat<N>, b: &[f64; N]) -> [f64; N] {
    let mut y = [0.0; N];
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = [0.0; N];
    for i in (0..N).rev() {
        let mut s = y[i];
        for k in (i + 1)..N {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x
}

/// Makes `m` exactly symmetric (the mean of `m` and `mᵀ`).
pub fn symmetrize<const N: usize>(m: &mut Mat<N>) {
    for i in 0..N {
        for j in (i + 1)..N {
            let v = 0.5 * (m[i][j] + m[j][i]);
            m[i][j] = v;
            m[j][i] = v;
        }
    }
}

/// Cholesky factor `L` (lower triangular, `a = L Lᵀ`) of a symmetric positive-definite
/// matrix; `None` if it is not positive definite.
pub fn cholesky<const N: usize>(a: &Mat<N>) -> Option<Mat<N>> {
    let mut l = zeros::<N>();
    for i in 0..N {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

/// `b · a⁻¹` for symmetric positive-definite `a` given its Cholesky factor `l`: each row
/// `x` of the result solves `a xᵀ = bᵀ` (forward, then back substitution).
pub fn mul_inverse<const N: usize>(b: &Mat<N>, l: &Mat<N>) -> Mat<N> {
    let mut out = zeros::<N>();
    for (row, b_row) in out.iter_mut().zip(b.iter()) {
        // L y = b_row
        let mut y = [0.0; N];
        for i in 0..N {
            let mut s = b_row[i];
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        // Lᵀ x = y
        for i in (0..N).rev() {
            let mut s = y[i];
            for k in (i + 1)..N {
                s -= l[k][i] * row[k];
            }
            row[i] = s / l[i][i];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve_against_an_spd_matrix() {
        let a: Mat<3> = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let b: Mat<3> = [[1.0, 2.0, 3.0], [0.0, -1.0, 0.5], [2.0, 0.0, 1.0]];
        let l = cholesky(&a).unwrap();
        let x = mul_inverse(&b, &l);
        let back = mul(&x, &a);
        for i in 0..3 {
            for j in 0..3 {
                assert!((back[i][j] - b[i][j]).abs() < 1e-12);
            }
        }
        assert!(cholesky(&[[1.0, 2.0], [2.0, 1.0]]).is_none());
        let xs = solve(&l, &[1.0, 2.0, 3.0]);
        let back = mul_vec(&a, &xs);
        assert!((back[0] - 1.0).abs() < 1e-12 && (back[2] - 3.0).abs() < 1e-12);
        assert_eq!(transpose(&b)[0][1], b[1][0]);
        let i3 = identity::<3>();
        assert_eq!(mul_vec(&i3, &[1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
        assert_eq!(mul(&i3, &a), a);
    }
}
