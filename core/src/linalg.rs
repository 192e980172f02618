//! Fixed-size dense matrices for the Kalman filters (free mode's and the instrument's):
//! `[[f64; N]; N]`, row-major, with just the operations a covariance needs. Sizes are
//! compile-time constants so the loops unroll; no allocation.

// Index loops read like the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

use glam::DMat3;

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

/// Writes the 3×3 block `b` into `m` with its top-left corner at (`row`, `col`).
pub fn set_block<const N: usize>(m: &mut Mat<N>, row: usize, col: usize, b: &DMat3) {
    for c in 0..3 {
        // DMat3 is column-major: col(c)[r] is row r, column c.
        let column = b.col(c);
        for r in 0..3 {
            m[row + r][col + c] = column[r];
        }
    }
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

/// `a · bᵀ`.
pub fn mul_transpose<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    let mut out = zeros::<N>();
    for i in 0..N {
        for j in 0..N {
            let mut s = 0.0;
            for k in 0..N {
                s += a[i][k] * b[j][k];
            }
            out[i][j] = s;
        }
    }
    out
}

/// `Φ P Φᵀ`, symmetrised.
pub fn congruence<const N: usize>(phi: &Mat<N>, p: &Mat<N>) -> Mat<N> {
    let mut out = mul_transpose(&mul(phi, p), phi);
    symmetrize(&mut out);
    out
}

/// A 3×3 block of a transition matrix `Φ = I + Σ blocks`: row and column of its top-left
/// element and its entries, row-major.
pub type Block = (usize, usize, [[f64; 3]; 3]);

/// `Φ P Φᵀ` for `Φ = I + Σ blocks` (blocks must not overlap the diagonal), symmetrised:
/// the error-state transitions are sparse, so this costs `2·9·N` multiplications per block
/// instead of `2·N³`.
pub fn congruence_sparse<const N: usize>(blocks: &[Block], p: &Mat<N>) -> Mat<N> {
    // M = Φ P, row blocks.
    let mut m = *p;
    for &(r0, c0, ref b) in blocks {
        for i in 0..3 {
            for j in 0..N {
                m[r0 + i][j] +=
                    b[i][0] * p[c0][j] + b[i][1] * p[c0 + 1][j] + b[i][2] * p[c0 + 2][j];
            }
        }
    }
    // Φ P Φᵀ = M Φᵀ, column blocks.
    let mut out = m;
    for &(r0, c0, ref b) in blocks {
        for row in 0..N {
            let mr = &m[row];
            for j in 0..3 {
                out[row][r0 + j] += mr[c0] * b[j][0] + mr[c0 + 1] * b[j][1] + mr[c0 + 2] * b[j][2];
            }
        }
    }
    symmetrize(&mut out);
    out
}

/// The dense `Φ = I + Σ blocks`.
pub fn dense_transition<const N: usize>(blocks: &[Block]) -> Mat<N> {
    let mut phi = identity::<N>();
    for &(r0, c0, ref b) in blocks {
        for i in 0..3 {
            for j in 0..3 {
                phi[r0 + i][c0 + j] += b[i][j];
            }
        }
    }
    phi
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

/// Inverse of a symmetric positive-definite matrix by Cholesky decomposition; `None` if it
/// is not positive definite.
pub fn spd_inverse<const N: usize>(a: &Mat<N>) -> Option<Mat<N>> {
    let l = cholesky(a)?;
    // L⁻¹ (lower triangular), then a⁻¹ = L⁻ᵀ L⁻¹.
    let mut li = zeros::<N>();
    for i in 0..N {
        li[i][i] = 1.0 / l[i][i];
        for j in 0..i {
            let mut s = 0.0;
            for k in j..i {
                s -= l[i][k] * li[k][j];
            }
            li[i][j] = s / l[i][i];
        }
    }
    let mut out = zeros::<N>();
    for i in 0..N {
        for j in 0..=i {
            let mut s = 0.0;
            for k in i..N {
                s += li[k][i] * li[k][j];
            }
            out[i][j] = s;
            out[j][i] = s;
        }
    }
    Some(out)
}

/// The gain `K = P[:,j] / s` and the innovation variance `s = P[j][j] + r` of a scalar
/// measurement of component `j`, shared by [`scalar_update`] and
/// [`scalar_update_consider`]; `None` where `s` is not positive and finite (then neither
/// updates anything).
fn scalar_gain<const N: usize>(p: &Mat<N>, j: usize, r: f64) -> Option<([f64; N], f64)> {
    let s = p[j][j] + r;
    if s <= 0.0 || !s.is_finite() {
        return None;
    }
    Some((std::array::from_fn(|i| p[i][j] / s), s))
}

/// Scalar Kalman update of a state that measures component `j` directly
/// (`H = e_jᵀ`, innovation `innovation`, variance `r`): updates `p` and returns the
/// correction `K · innovation`. Joseph-free but symmetric: `P ← P − K Kᵀ s`.
pub fn scalar_update<const N: usize>(
    p: &mut Mat<N>,
    j: usize,
    innovation: f64,
    r: f64,
) -> [f64; N] {
    let Some((k, s)) = scalar_gain(p, j, r) else {
        return [0.0; N];
    };
    for i in 0..N {
        for c in 0..N {
            p[i][c] -= k[i] * k[c] * s;
        }
    }
    k.map(|ki| ki * innovation)
}

/// [`scalar_update`] that leaves state `consider` alone (a Schmidt "consider" state: its
/// uncertainty is carried and correlated, but this measurement does not correct it). The
/// gain has a zero at `consider`, so the covariance takes the Joseph form
/// `P − k·P[j,:] − P[:,j]·kᵀ + k kᵀ s` (Schmidt, "Application of state-space methods to
/// navigation problems", Advances in Control Systems 3, 1966).
pub fn scalar_update_consider<const N: usize>(
    p: &mut Mat<N>,
    j: usize,
    innovation: f64,
    r: f64,
    consider: usize,
) -> [f64; N] {
    let Some((mut k, s)) = scalar_gain(p, j, r) else {
        return [0.0; N];
    };
    k[consider] = 0.0;
    let row_j = p[j];
    for a in 0..N {
        for b in 0..N {
            p[a][b] += -k[a] * row_j[b] - row_j[a] * k[b] + k[a] * k[b] * s;
        }
    }
    k.map(|ki| ki * innovation)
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
    std::array::from_fn(|i| solve(l, &b[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_of_an_spd_matrix() {
        let a: Mat<3> = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let ai = spd_inverse(&a).unwrap();
        let i = mul(&a, &ai);
        for (r, row) in i.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let want = if r == c { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-12);
            }
        }
        assert!(spd_inverse(&[[1.0, 2.0], [2.0, 1.0]]).is_none());
    }

    #[test]
    fn sparse_congruence_matches_the_dense_one() {
        let mut p = zeros::<6>();
        for i in 0..6 {
            for j in 0..6 {
                p[i][j] =
                    1.0 / (1.0 + (i as f64 - j as f64).abs()) + if i == j { 2.0 } else { 0.0 };
            }
        }
        let blocks: [Block; 2] = [
            (0, 3, [[0.1, -0.2, 0.3], [0.0, 0.5, -0.1], [0.2, 0.1, 0.0]]),
            (3, 0, [[-0.3, 0.0, 0.1], [0.4, 0.2, 0.0], [0.0, -0.1, 0.6]]),
        ];
        let phi = dense_transition::<6>(&blocks);
        let a = congruence(&phi, &p);
        let b = congruence_sparse(&blocks, &p);
        for i in 0..6 {
            for j in 0..6 {
                assert!((a[i][j] - b[i][j]).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn scalar_update_matches_the_textbook_form() {
        let mut p: Mat<2> = [[2.0, 0.5], [0.5, 1.0]];
        let dx = scalar_update(&mut p, 0, 1.0, 1.0);
        // K = P[:,0] / (P00 + r) = [2/3, 1/6].
        assert!((dx[0] - 2.0 / 3.0).abs() < 1e-15 && (dx[1] - 1.0 / 6.0).abs() < 1e-15);
        assert!((p[0][0] - (2.0 - 4.0 / 3.0)).abs() < 1e-15);
        assert!((p[1][1] - (1.0 - 0.25 / 3.0)).abs() < 1e-15);
    }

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
