use super::*;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// An m x n matrix of uniform entries in [-1, 1).
fn random(m: usize, n: usize, seed: u64) -> Matrix {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut a = Matrix::zeros(m, n);
    for j in 0..n {
        for i in 0..m {
            a[(i, j)] = rng.random_range(-1.0..1.0);
        }
    }
    a
}

type Solver = fn(Matrix, Matrix, f64) -> Result<Matrix, LinalgError>;

/// Every dynamic-size solver of both backends, by name.
const SOLVERS: [(&str, Solver, Solver); 2] = [
    (
        "nalgebra",
        dense_nalgebra::lstsq_qr,
        dense_nalgebra::lstsq_svd,
    ),
    ("faer", dense_faer::lstsq_qr, dense_faer::lstsq_svd),
];

fn product(a: &Matrix, x: &Matrix) -> Matrix {
    let mut b = Matrix::zeros(a.nrows(), x.ncols());
    for k in 0..x.ncols() {
        for i in 0..a.nrows() {
            b[(i, k)] = (0..a.ncols()).map(|j| a[(i, j)] * x[(j, k)]).sum();
        }
    }
    b
}

#[test]
fn every_least_squares_solver_gives_back_an_exact_solution() {
    let a = random(200, 15, 1);
    let x = random(15, 2, 2);
    let b = product(&a, &x);
    for (name, qr, svd) in SOLVERS {
        for got in [
            qr(a.clone(), b.clone(), 1e-10),
            svd(a.clone(), b.clone(), 1e-14),
        ] {
            let got = got.expect("solve");
            assert_eq!((got.nrows(), got.ncols()), (15, 2));
            for k in 0..2 {
                for j in 0..15 {
                    assert!((got[(j, k)] - x[(j, k)]).abs() < 1e-12, "{name} {j} {k}");
                }
            }
        }
    }
}

#[test]
fn least_squares_residual_is_orthogonal_to_the_columns() {
    let a = random(60, 6, 3);
    let b = random(60, 1, 4);
    let x = lstsq_qr(a.clone(), b.clone(), 1e-10).expect("solve");
    let r: Vec<f64> = (0..60)
        .map(|i| b[(i, 0)] - (0..6).map(|j| a[(i, j)] * x[(j, 0)]).sum::<f64>())
        .collect();
    for j in 0..6 {
        let dot: f64 = (0..60).map(|i| a[(i, j)] * r[i]).sum();
        assert!(dot.abs() < 1e-12, "column {j}: {dot}");
    }
    // The other solvers find the same minimum to rounding.
    for (name, qr, svd) in SOLVERS {
        for other in [
            qr(a.clone(), b.clone(), 1e-10),
            svd(a.clone(), b.clone(), 1e-14),
        ] {
            let other = other.expect("solve");
            for j in 0..6 {
                assert!((other[(j, 0)] - x[(j, 0)]).abs() < 1e-12, "{name} {j}");
            }
        }
    }
}

#[test]
fn dependent_columns_are_rank_deficient_for_qr_and_minimum_norm_for_svd() {
    let mut a = random(30, 3, 5);
    for i in 0..30 {
        a[(i, 2)] = a[(i, 1)];
    }
    let mut b = Matrix::zeros(30, 1);
    for i in 0..30 {
        b[(i, 0)] = a[(i, 0)] + 2.0 * a[(i, 1)];
    }
    for (name, qr, svd) in SOLVERS {
        assert!(
            matches!(
                qr(a.clone(), b.clone(), 1e-10),
                Err(LinalgError::RankDeficient { .. })
            ),
            "{name}"
        );
        // Columns 1 and 2 are equal: the minimum-norm solution shares their coefficient.
        let x = svd(a.clone(), b.clone(), 1e-10).expect("solve");
        for j in 0..3 {
            assert!((x[(j, 0)] - 1.0).abs() < 1e-10, "{name} {j}: {}", x[(j, 0)]);
        }
        let zero = Matrix::zeros(10, 2);
        assert!(qr(zero, Matrix::zeros(10, 1), 1e-10).is_err(), "{name}");
    }
}

#[test]
fn shapes_that_do_not_fit_are_errors() {
    let shape = |r: Result<Matrix, LinalgError>| matches!(r, Err(LinalgError::Shape { .. }));
    for (name, qr, svd) in SOLVERS {
        assert!(
            shape(qr(random(5, 3, 6), Matrix::zeros(4, 1), 1e-10)),
            "{name}"
        );
        assert!(
            shape(svd(random(2, 3, 7), Matrix::zeros(2, 1), 1e-14)),
            "{name}"
        );
    }
}

#[test]
fn small_cholesky_agrees_with_the_dense_solver() {
    // A = J^T J + I of a random 40 x 5 J: symmetric positive definite, like an LM normal matrix.
    let j = random(40, 5, 8);
    let mut a = [[0.0; 5]; 5];
    let mut dense = Matrix::zeros(5, 5);
    for r in 0..5 {
        for c in 0..5 {
            a[r][c] = (0..40).map(|i| j[(i, r)] * j[(i, c)]).sum::<f64>() + f64::from(r == c);
            dense[(r, c)] = a[r][c];
        }
    }
    let b = [1.0, -2.0, 0.5, 3.0, -1.0];
    let mut rhs = Matrix::zeros(5, 1);
    for (k, v) in b.iter().enumerate() {
        rhs[(k, 0)] = *v;
    }
    let x = cholesky_solve(&a, &b).expect("positive definite");
    let y = dense_faer::lstsq_qr(dense.clone(), rhs.clone(), 1e-10).expect("solve");
    let inv = spd_inverse(&a).expect("positive definite");
    for r in 0..5 {
        assert!((x[r] - y[(r, 0)]).abs() < 1e-12 * y[(r, 0)].abs().max(1.0));
        let row: f64 = (0..5).map(|c| inv[r][c] * b[c]).sum();
        assert!((row - x[r]).abs() < 1e-12 * x[r].abs().max(1.0));
    }
    let mut not_pd = a;
    not_pd[0][0] = -1.0;
    assert!(cholesky_solve(&not_pd, &b).is_none());
}

#[test]
fn both_eliminations_solve_a_square_system_and_the_checked_one_reports_a_small_pivot() {
    let n = 4;
    let a = random(n, n, 9);
    let x = random(n, 2, 10);
    let b = product(&a, &x);
    let row_major = |m: &Matrix| -> Vec<f64> {
        (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| (i, j)))
            .map(|ij| m[ij])
            .collect()
    };
    let mut aa = row_major(&a);
    let mut bb = row_major(&b);
    gauss_jordan_in_place(&mut aa, n, &mut bb, 2);
    for i in 0..n {
        for k in 0..2 {
            assert!((bb[i * 2 + k] - x[(i, k)]).abs() < 1e-12, "{i} {k}");
        }
    }
    let mut aa = row_major(&a);
    let mut b0: Vec<f64> = (0..n).map(|i| b[(i, 0)]).collect();
    gaussian_elimination_in_place(&mut aa, n, &mut b0).expect("regular");
    for i in 0..n {
        assert!((b0[i] - x[(i, 0)]).abs() < 1e-12, "{i}");
    }
    let mut singular = vec![1.0, 2.0, 2.0, 4.0];
    assert!(matches!(
        gaussian_elimination_in_place(&mut singular, 2, &mut [1.0, 1.0]),
        Err(LinalgError::SmallPivot { column: 1 })
    ));
}

#[test]
fn qr_covariance_is_the_inverse_of_the_normal_matrix_in_both_backends() {
    type WithCov = fn(Matrix, Matrix, f64) -> Result<(Matrix, Matrix), LinalgError>;
    let backends: [(&str, WithCov); 2] = [
        ("nalgebra", dense_nalgebra::lstsq_qr_cov),
        ("faer", dense_faer::lstsq_qr_cov),
    ];
    let a = random(120, 10, 7);
    let b = random(120, 1, 8);
    let plain = dense_faer::lstsq_qr(a.clone(), b.clone(), 1e-10).expect("solve");
    for (name, solve) in backends {
        let (x, cov) = solve(a.clone(), b.clone(), 1e-10).expect("solve");
        for j in 0..10 {
            assert!((x[(j, 0)] - plain[(j, 0)]).abs() < 1e-12, "{name} x[{j}]");
        }
        // (A^T A) cov = I.
        for i in 0..10 {
            for j in 0..10 {
                let v: f64 = (0..10)
                    .map(|k| (0..120).map(|r| a[(r, i)] * a[(r, k)]).sum::<f64>() * cov[(k, j)])
                    .sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-10, "{name} ({i}, {j}): {v}");
                assert_eq!(cov[(i, j)], cov[(j, i)], "{name}: symmetric");
            }
        }
    }
}
