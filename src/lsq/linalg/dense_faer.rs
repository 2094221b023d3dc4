//! The dynamic-size solvers on faer, through its low-level routines so that the parallelism is
//! chosen here (sequential: the pipeline already runs one frame per thread, and a result must
//! not depend on the number of threads) rather than by faer's global setting.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::qr::no_pivoting::{factor, solve};
use faer::linalg::svd::{self, ComputeSvdVectors};
use faer::{Conj, Mat, MatRef, Par};

use super::{LinalgError, Matrix, check_shape, normal_inverse_from_r, rank_deficient};

fn view(m: &Matrix) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(&m.data, m.nrows, m.ncols)
}

fn to_matrix(m: MatRef<'_, f64>) -> Matrix {
    let mut out = Matrix::zeros(m.nrows(), m.ncols());
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            out[(i, j)] = m[(i, j)];
        }
    }
    out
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
    let (m, n) = (a.nrows, a.ncols);
    let par = Par::Seq;
    let mut qr = view(&a).to_owned();
    let block = factor::recommended_block_size::<f64>(m, n);
    let mut q_coeff = Mat::<f64>::zeros(block, n);
    factor::qr_in_place(
        qr.as_mut(),
        q_coeff.as_mut(),
        par,
        MemStack::new(&mut MemBuffer::new(factor::qr_in_place_scratch::<f64>(
            m,
            n,
            block,
            par,
            Default::default(),
        ))),
        Default::default(),
    );
    // R is the upper triangle; the Householder vectors below the diagonal have an implicit 1 on it.
    let r = Mat::<f64>::from_fn(n, n, |i, j| if i <= j { qr[(i, j)] } else { 0.0 });
    let basis = Mat::<f64>::from_fn(m, n, |i, j| match i.cmp(&j) {
        std::cmp::Ordering::Less => 0.0,
        std::cmp::Ordering::Equal => 1.0,
        std::cmp::Ordering::Greater => qr[(i, j)],
    });
    let diag: Vec<f64> = (0..n).map(|k| r[(k, k)]).collect();
    rank_deficient(&diag, rank_tol)?;
    let mut x = view(&b).to_owned();
    solve::solve_lstsq_in_place_with_conj(
        basis.as_ref(),
        q_coeff.as_ref(),
        r.as_ref(),
        Conj::No,
        x.as_mut(),
        par,
        MemStack::new(&mut MemBuffer::new(solve::solve_lstsq_in_place_scratch::<
            f64,
        >(m, n, block, b.ncols, par))),
    );
    Ok((to_matrix(x.as_ref().subrows(0, n)), to_matrix(r.as_ref())))
}

/// Least squares by the singular value decomposition A = U S V^T: for every column b of `b`,
/// x = V S^+ U^T b, where S^+ inverts the singular values above `sv_tol` and sets the others to
/// zero (the minimum-norm solution when A is rank-deficient).
pub fn lstsq_svd(a: Matrix, b: Matrix, sv_tol: f64) -> Result<Matrix, LinalgError> {
    check_shape(&a, &b)?;
    let (m, n) = (a.nrows, a.ncols);
    let par = Par::Seq;
    let mut u = Mat::<f64>::zeros(m, n);
    let mut v = Mat::<f64>::zeros(n, n);
    let mut s = Diag::<f64>::zeros(n);
    let thin = ComputeSvdVectors::Thin;
    svd::svd(
        view(&a),
        s.as_mut(),
        Some(u.as_mut()),
        Some(v.as_mut()),
        par,
        MemStack::new(&mut MemBuffer::new(svd::svd_scratch::<f64>(
            m,
            n,
            thin,
            thin,
            par,
            Default::default(),
        ))),
        Default::default(),
    )
    .map_err(|_| LinalgError::NoConvergence)?;
    let s = s.column_vector();
    let utb = u.transpose() * view(&b);
    let scaled = Mat::<f64>::from_fn(n, b.ncols, |i, j| {
        if s[i] > sv_tol {
            utb[(i, j)] / s[i]
        } else {
            0.0
        }
    });
    Ok(to_matrix((&v * &scaled).as_ref()))
}
