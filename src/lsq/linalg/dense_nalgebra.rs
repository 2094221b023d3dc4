//! The dynamic-size solvers on nalgebra: Householder QR and the SVD of `DMatrix`, the
//! arithmetic that the recorded products of the shipped pipelines were made with.

use nalgebra::DMatrix;

use super::{LinalgError, Matrix, check_shape, normal_inverse_from_r, rank_deficient};

fn to_nalgebra(m: Matrix) -> DMatrix<f64> {
    DMatrix::from_vec(m.nrows, m.ncols, m.data)
}

fn from_nalgebra(m: DMatrix<f64>) -> Matrix {
    let (nrows, ncols) = m.shape();
    Matrix {
        nrows,
        ncols,
        data: m.data.into(),
    }
}

/// Least squares by Householder QR: for every column b of `b`, the x that minimises
/// ||A x - b||_2, as the columns of the result (`a.ncols()` rows).
///
/// A = Q R; x = R^-1 (Q^T b)[..n]. No solution when some |R_kk| is at most `rank_tol` times the
/// largest |R_kk| (or every R_kk is zero or NaN): the columns of A are then (nearly) dependent.
pub fn lstsq_qr(a: Matrix, b: Matrix, rank_tol: f64) -> Result<Matrix, LinalgError> {
    qr_solve(a, b, rank_tol).map(|(x, _)| x)
}

/// [`lstsq_qr`], and the covariance of the solution for rows of unit variance:
/// (A^T A)^-1 = R^-1 R^-T (`a.ncols()` square).
pub fn lstsq_qr_cov(a: Matrix, b: Matrix, rank_tol: f64) -> Result<(Matrix, Matrix), LinalgError> {
    let (x, r) = qr_solve(a, b, rank_tol)?;
    Ok((x, normal_inverse_from_r(&r)))
}

/// The solution and R of the QR least squares.
fn qr_solve(a: Matrix, b: Matrix, rank_tol: f64) -> Result<(Matrix, Matrix), LinalgError> {
    check_shape(&a, &b)?;
    let n = a.ncols;
    let mut rhs = to_nalgebra(b);
    let qr = to_nalgebra(a).qr();
    qr.q_tr_mul(&mut rhs);
    let r = qr.r();
    let diag: Vec<f64> = (0..n).map(|k| r[(k, k)]).collect();
    rank_deficient(&diag, rank_tol)?;
    let top = rhs.rows(0, n).into_owned();
    let x = r
        .solve_upper_triangular(&top)
        .ok_or(LinalgError::RankDeficient {
            min_diag: 0.0,
            max_diag: diag.iter().map(|d| d.abs()).fold(0.0, f64::max),
        })?;
    Ok((from_nalgebra(x), from_nalgebra(r)))
}

/// Least squares by the singular value decomposition A = U S V^T: for every column b of `b`,
/// x = V S^+ U^T b, where S^+ inverts the singular values above `sv_tol` and sets the others to
/// zero (the minimum-norm solution when A is rank-deficient).
pub fn lstsq_svd(a: Matrix, b: Matrix, sv_tol: f64) -> Result<Matrix, LinalgError> {
    check_shape(&a, &b)?;
    // nalgebra's own `svd()` settings (5 eps, no iteration limit), kept so that the recorded
    // products stay byte for byte.
    let svd = to_nalgebra(a)
        .try_svd(true, true, 5.0 * f64::EPSILON, 0)
        .ok_or(LinalgError::NoConvergence)?;
    let x = svd
        .solve(&to_nalgebra(b), sv_tol.max(0.0))
        .map_err(|_| LinalgError::NoConvergence)?;
    Ok(from_nalgebra(x))
}
