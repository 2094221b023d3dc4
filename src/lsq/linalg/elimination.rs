//! Elimination on small square row-major systems built by the ePSF work (spline operators,
//! smoothing kernels): dozens of unknowns, made once per build, results kept bit for bit.

use super::LinalgError;

/// Solves A X = B in place by Gauss-Jordan elimination with partial pivoting: A is m x m and B
/// m x k, both row-major; X replaces B and A is left reduced. A singular A is not detected (the
/// callers' systems are regular by construction).
pub fn gauss_jordan_in_place(a: &mut [f64], m: usize, b: &mut [f64], k: usize) {
    for col in 0..m {
        let piv = (col..m)
            .max_by(|&r, &s| a[r * m + col].abs().total_cmp(&a[s * m + col].abs()))
            .unwrap_or(col);
        if piv != col {
            for c in 0..m {
                a.swap(col * m + c, piv * m + c);
            }
            for c in 0..k {
                b.swap(col * k + c, piv * k + c);
            }
        }
        let d = a[col * m + col];
        for r in 0..m {
            if r == col {
                continue;
            }
            let f = a[r * m + col] / d;
            if f == 0.0 {
                continue;
            }
            for c in col..m {
                a[r * m + c] -= f * a[col * m + c];
            }
            for c in 0..k {
                b[r * k + c] -= f * b[col * k + c];
            }
        }
    }
    for r in 0..m {
        let d = a[r * m + r];
        for c in 0..k {
            b[r * k + c] /= d;
        }
    }
}

/// Solves A x = b in place by Gaussian elimination with partial pivoting and back substitution:
/// A is n x n row-major and left reduced, x replaces b. Fails, leaving both half reduced, when a
/// pivot falls below 1e-14 in absolute value.
pub fn gaussian_elimination_in_place(
    a: &mut [f64],
    n: usize,
    b: &mut [f64],
) -> Result<(), LinalgError> {
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&r, &s| a[r * n + col].abs().total_cmp(&a[s * n + col].abs()))
            .unwrap_or(col);
        if a[piv * n + col].abs() < 1e-14 {
            return Err(LinalgError::SmallPivot { column: col });
        }
        if piv != col {
            for c in 0..n {
                a.swap(col * n + c, piv * n + c);
            }
            b.swap(col, piv);
        }
        for r in col + 1..n {
            let f = a[r * n + col] / a[col * n + col];
            for c in col..n {
                a[r * n + c] -= f * a[col * n + c];
            }
            b[r] -= f * b[col];
        }
    }
    for r in (0..n).rev() {
        let mut s = b[r];
        for c in r + 1..n {
            s -= a[r * n + c] * b[c];
        }
        b[r] = s / a[r * n + r];
    }
    Ok(())
}
