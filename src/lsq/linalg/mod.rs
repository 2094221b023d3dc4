//! Dense linear algebra for every fit of the crate, and the one place that chooses the solver.
//!
//! - Systems whose size is known only at run time (the plate fit's design matrix, one row per
//!   star; the least-squares fit of the SIP inverse) go to [`lstsq_qr`] and [`lstsq_svd`].
//!   Both are written twice, on nalgebra (`dense_nalgebra`) and on faer (`dense_faer`), with
//!   the same contract; the `pub use` below picks faer for the whole crate, as the design names
//!   it for the dynamic-size solves (and the night-wide solutions to come); nalgebra stays as
//!   the reference the tests hold faer to. See docs/architecture.md, "Linear algebra".
//! - The per-star systems of the Levenberg-Marquardt fits (3 to 6 parameters, thousands per
//!   frame) and the small Fisher matrices of the Cramer-Rao bound use a Cholesky written out on
//!   fixed-size arrays (`small`): faer's general routines take 2 to 4 times as long per solve
//!   at these sizes, even on views of stack arrays.
//! - The ePSF builder's square systems (spline operator, smoothing kernel) use the elimination
//!   they were written with (`elimination`), which keeps the built ePSFs bit for bit.
//!
//! Callers pass and get plain slices, arrays or the column-major [`Matrix`] of this module, so
//! a change of library touches these files only.

pub mod dense_faer;
pub mod dense_nalgebra;
mod elimination;
mod small;
#[cfg(test)]
mod tests;

pub use dense_faer::{lstsq_qr, lstsq_qr_cov, lstsq_svd};
pub use elimination::{gauss_jordan_in_place, gaussian_elimination_in_place};
pub use small::{cholesky_solve, spd_inverse};

/// A dense column-major matrix, the currency of the dynamic-size solvers.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    nrows: usize,
    ncols: usize,
    data: Vec<f64>,
}

impl Matrix {
    pub fn zeros(nrows: usize, ncols: usize) -> Self {
        Matrix {
            nrows,
            ncols,
            data: vec![0.0; nrows * ncols],
        }
    }

    #[inline]
    pub fn nrows(&self) -> usize {
        self.nrows
    }

    #[inline]
    pub fn ncols(&self) -> usize {
        self.ncols
    }

    /// Column k as a slice.
    #[inline]
    pub fn column(&self, k: usize) -> &[f64] {
        &self.data[k * self.nrows..(k + 1) * self.nrows]
    }
}

impl std::ops::Index<(usize, usize)> for Matrix {
    type Output = f64;
    #[inline]
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        assert!(i < self.nrows && j < self.ncols, "index out of range");
        &self.data[j * self.nrows + i]
    }
}

impl std::ops::IndexMut<(usize, usize)> for Matrix {
    #[inline]
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        assert!(i < self.nrows && j < self.ncols, "index out of range");
        &mut self.data[j * self.nrows + i]
    }
}

/// Why a dense solve gave no solution.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LinalgError {
    #[error(
        "a {rows} x {cols} least-squares system needs at least as many rows as columns and a right-hand side of {rows} rows, got {rhs_rows}"
    )]
    Shape {
        rows: usize,
        cols: usize,
        rhs_rows: usize,
    },
    #[error("rank-deficient matrix: smallest |R_kk| {min_diag:e}, largest {max_diag:e}")]
    RankDeficient { min_diag: f64, max_diag: f64 },
    #[error("the singular value decomposition did not converge")]
    NoConvergence,
    #[error("pivot of column {column} is too small: the matrix is (nearly) singular")]
    SmallPivot { column: usize },
}

fn check_shape(a: &Matrix, b: &Matrix) -> Result<(), LinalgError> {
    if a.nrows != b.nrows || a.nrows < a.ncols || a.ncols == 0 {
        return Err(LinalgError::Shape {
            rows: a.nrows,
            cols: a.ncols,
            rhs_rows: b.nrows,
        });
    }
    Ok(())
}

/// (A^T A)^-1 = R^-1 R^-T from the upper triangle of the QR factor R (n x n, non-singular:
/// the callers have passed the rank test). R^-1 by back substitution, column by column.
fn normal_inverse_from_r(r: &Matrix) -> Matrix {
    let n = r.ncols;
    let mut inv = Matrix::zeros(n, n);
    for j in 0..n {
        inv[(j, j)] = 1.0 / r[(j, j)];
        for i in (0..j).rev() {
            let s: f64 = (i + 1..=j).map(|k| r[(i, k)] * inv[(k, j)]).sum();
            inv[(i, j)] = -s / r[(i, i)];
        }
    }
    let mut cov = Matrix::zeros(n, n);
    for i in 0..n {
        for j in 0..=i {
            // Row i of R^-1 times row j of R^-1; both are zero left of their diagonal.
            let s: f64 = (i..n).map(|k| inv[(i, k)] * inv[(j, k)]).sum();
            cov[(i, j)] = s;
            cov[(j, i)] = s;
        }
    }
    cov
}

/// The rank test of both QR solvers on the diagonal of R (NaN entries are passed over).
fn rank_deficient(diag: &[f64], rank_tol: f64) -> Result<(), LinalgError> {
    let max_diag = diag.iter().map(|d| d.abs()).fold(0.0, f64::max);
    let min_diag = diag.iter().map(|d| d.abs()).fold(f64::INFINITY, f64::min);
    if max_diag.is_nan() || max_diag <= 0.0 || min_diag <= rank_tol * max_diag {
        return Err(LinalgError::RankDeficient { min_diag, max_diag });
    }
    Ok(())
}
