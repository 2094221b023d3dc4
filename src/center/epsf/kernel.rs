//! Least-squares smoothing kernels (docs/method/epsf.md#smoothing-kernels; Kuo et al. 1991, Savitzky & Golay 1964).
//!
//! A kernel of odd size n and degree d is the central row of the hat matrix
//! H = A (A^T A)^-1 A^T of the polynomial basis over the n x n offsets: the values that a
//! least-squares polynomial fit assigns to an array that is 1 at the centre and 0 elsewhere.

use crate::lsq::linalg::gaussian_elimination_in_place;

/// Polynomial basis of the smoothing kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// x^p y^q, p, q <= 2 (same kernel as cubic): outer product of the 1-D Savitzky-Golay vector.
    #[default]
    SeparableQuadratic,
    /// x^p y^q, p, q <= 4 (same kernel as quintic); needs n >= 7.
    SeparableQuartic,
    /// x^p y^q, p + q <= 2: photutils' "quadratic".
    Quadratic,
    /// x^p y^q, p + q <= 4: photutils' "quartic".
    Quartic,
    /// No smoothing.
    None,
}

/// Errors choosing a kernel.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KernelError {
    #[error("smoothing kernel size {0} must be odd and at least 3")]
    Size(usize),
    #[error(
        "a separable quartic kernel needs a size of at least 7 (got {0}): the 5-point quartic is the identity"
    )]
    QuarticTooSmall(usize),
    #[error("the polynomial fit of a {size} x {size} kernel is singular")]
    Singular { size: usize },
}

/// A smoothing kernel: n x n weights (row-major), and the 1-D vector when separable.
#[derive(Debug, Clone, PartialEq)]
pub struct Kernel {
    pub kind: KernelKind,
    pub size: usize,
    pub weights: Vec<f64>,
    pub separable: Option<Vec<f64>>,
}

/// n_k = the smallest odd integer >= 1.2 FWHM ovs, clipped to [5, 31].
pub fn auto_kernel_size(fwhm_px: f64, ovs: usize) -> usize {
    let x = (1.2 * fwhm_px * ovs as f64 - 1e-9).ceil().max(1.0) as usize;
    let odd = if x % 2 == 0 { x + 1 } else { x };
    odd.clamp(5, 31)
}

/// The closed-form 1-D Savitzky-Golay smoothing vector of 2m+1 points (degree 2 or 4).
pub fn savitzky_golay(m: usize, quartic: bool) -> Vec<f64> {
    let mf = m as f64;
    (-(m as i64)..=m as i64)
        .map(|k| {
            let k2 = (k * k) as f64;
            if quartic {
                15.0 * (15.0 * mf.powi(4) + 30.0 * mf.powi(3) - 35.0 * mf * mf - 50.0 * mf + 12.0
                    - 35.0 * (2.0 * mf * mf + 2.0 * mf - 3.0) * k2
                    + 63.0 * k2 * k2)
                    / (4.0
                        * (2.0 * mf - 3.0)
                        * (2.0 * mf - 1.0)
                        * (2.0 * mf + 1.0)
                        * (2.0 * mf + 3.0)
                        * (2.0 * mf + 5.0))
            } else {
                3.0 * (3.0 * mf * mf + 3.0 * mf - 1.0 - 5.0 * k2)
                    / ((2.0 * mf - 1.0) * (2.0 * mf + 1.0) * (2.0 * mf + 3.0))
            }
        })
        .collect()
}

/// Exponents (p, q) of a basis.
fn basis_terms(kind: KernelKind) -> Vec<(i32, i32)> {
    let (deg, total) = match kind {
        KernelKind::SeparableQuadratic => (2, false),
        KernelKind::SeparableQuartic => (4, false),
        KernelKind::Quadratic => (2, true),
        KernelKind::Quartic => (4, true),
        KernelKind::None => (0, false),
    };
    let mut t = Vec::new();
    for p in 0..=deg {
        for q in 0..=deg {
            if !total || p + q <= deg {
                t.push((p, q));
            }
        }
    }
    t
}

/// The kernel as the central row of the hat matrix of `kind` over an n x n window.
pub fn hat_matrix_kernel(kind: KernelKind, n: usize) -> Result<Vec<f64>, KernelError> {
    if n < 3 || n % 2 == 0 {
        return Err(KernelError::Size(n));
    }
    let h = ((n - 1) / 2) as f64;
    let terms = basis_terms(kind);
    let p = terms.len();
    // Offsets scaled to [-1, 1] keep A^T A well conditioned up to n = 31 and degree 4.
    let row = |x: f64, y: f64| -> Vec<f64> {
        terms
            .iter()
            .map(|&(a, b)| (x / h).powi(a) * (y / h).powi(b))
            .collect()
    };
    let mut g = vec![0.0; p * p];
    let mut rows = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let r = row(i as f64 - h, j as f64 - h);
            for a in 0..p {
                for b in 0..p {
                    g[a * p + b] += r[a] * r[b];
                }
            }
            rows.push(r);
        }
    }
    let mut z = row(0.0, 0.0);
    if gaussian_elimination_in_place(&mut g, p, &mut z).is_err() {
        return Err(KernelError::Singular { size: n });
    }
    Ok(rows
        .iter()
        .map(|r| r.iter().zip(&z).map(|(a, b)| a * b).sum())
        .collect())
}

impl Kernel {
    /// The kernel of `kind` and odd `size`.
    pub fn new(kind: KernelKind, size: usize) -> Result<Self, KernelError> {
        if size < 3 || size % 2 == 0 {
            return Err(KernelError::Size(size));
        }
        match kind {
            KernelKind::None => {
                let mut w = vec![0.0; size * size];
                w[size * size / 2] = 1.0;
                let mut s = vec![0.0; size];
                s[size / 2] = 1.0;
                Ok(Kernel {
                    kind,
                    size,
                    weights: w,
                    separable: Some(s),
                })
            }
            KernelKind::SeparableQuadratic | KernelKind::SeparableQuartic => {
                let quartic = kind == KernelKind::SeparableQuartic;
                if quartic && size < 7 {
                    return Err(KernelError::QuarticTooSmall(size));
                }
                let s = savitzky_golay((size - 1) / 2, quartic);
                let mut w = vec![0.0; size * size];
                for j in 0..size {
                    for i in 0..size {
                        w[j * size + i] = s[i] * s[j];
                    }
                }
                Ok(Kernel {
                    kind,
                    size,
                    weights: w,
                    separable: Some(s),
                })
            }
            KernelKind::Quadratic | KernelKind::Quartic => Ok(Kernel {
                kind,
                size,
                weights: hat_matrix_kernel(kind, size)?,
                separable: None,
            }),
        }
    }

    /// out = K * table (2-D convolution, zero outside the n x n table). The kernels are
    /// symmetric, so convolution and correlation coincide.
    pub fn smooth(&self, table: &[f64], n: usize) -> Vec<f64> {
        let h = (self.size / 2) as i64;
        let ni = n as i64;
        if let Some(s) = &self.separable {
            let mut tmp = vec![0.0; n * n];
            for j in 0..n {
                let row = &table[j * n..(j + 1) * n];
                for i in 0..ni {
                    let mut acc = 0.0;
                    let lo = (i - h).max(0);
                    let hi = (i + h).min(ni - 1);
                    for k in lo..=hi {
                        acc += s[(k - i + h) as usize] * row[k as usize];
                    }
                    tmp[j * n + i as usize] = acc;
                }
            }
            let mut out = vec![0.0; n * n];
            for j in 0..ni {
                let lo = (j - h).max(0);
                let hi = (j + h).min(ni - 1);
                let o = &mut out[j as usize * n..(j as usize + 1) * n];
                for k in lo..=hi {
                    let w = s[(k - j + h) as usize];
                    let src = &tmp[k as usize * n..(k as usize + 1) * n];
                    for i in 0..n {
                        o[i] += w * src[i];
                    }
                }
            }
            out
        } else {
            let m = self.size as i64;
            let mut out = vec![0.0; n * n];
            for j in 0..ni {
                for i in 0..ni {
                    let mut acc = 0.0;
                    for b in 0..m {
                        let y = j + b - h;
                        if y < 0 || y >= ni {
                            continue;
                        }
                        for a in 0..m {
                            let x = i + a - h;
                            if x < 0 || x >= ni {
                                continue;
                            }
                            acc +=
                                self.weights[(b * m + a) as usize] * table[(y * ni + x) as usize];
                        }
                    }
                    out[(j * ni + i) as usize] = acc;
                }
            }
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn savitzky_golay_tables_of_section_5_3() {
        let q2: Vec<f64> = [-3.0, 12.0, 17.0, 12.0, -3.0]
            .iter()
            .map(|v| v / 35.0)
            .collect();
        let q3: Vec<f64> = [-2.0, 3.0, 6.0, 7.0, 6.0, 3.0, -2.0]
            .iter()
            .map(|v| v / 21.0)
            .collect();
        let k3: Vec<f64> = [5.0, -30.0, 75.0, 131.0, 75.0, -30.0, 5.0]
            .iter()
            .map(|v| v / 231.0)
            .collect();
        let k4: Vec<f64> = [15.0, -55.0, 30.0, 135.0, 179.0, 135.0, 30.0, -55.0, 15.0]
            .iter()
            .map(|v| v / 429.0)
            .collect();
        assert!(close(&savitzky_golay(2, false), &q2, 1e-12));
        assert!(close(&savitzky_golay(3, false), &q3, 1e-12));
        assert!(close(&savitzky_golay(3, true), &k3, 1e-12));
        assert!(close(&savitzky_golay(4, true), &k4, 1e-12));
        // The 5-point quartic is the identity.
        assert!(close(
            &savitzky_golay(2, true),
            &[0.0, 0.0, 1.0, 0.0, 0.0],
            1e-12
        ));
    }

    #[test]
    fn total_degree_5x5_tables_of_section_5_3() {
        let quad = [
            -13, 2, 7, 2, -13, 2, 17, 22, 17, 2, 7, 22, 27, 22, 7, 2, 17, 22, 17, 2, -13, 2, 7, 2,
            -13,
        ];
        let quart = [
            51, -99, 96, -99, 51, -99, -24, 246, -24, -99, 96, 246, 541, 246, 96, -99, -24, 246,
            -24, -99, 51, -99, 96, -99, 51,
        ];
        let q: Vec<f64> = quad.iter().map(|&v| v as f64 / 175.0).collect();
        let k: Vec<f64> = quart.iter().map(|&v| v as f64 / 1225.0).collect();
        assert!(close(
            &Kernel::new(KernelKind::Quadratic, 5).unwrap().weights,
            &q,
            1e-12
        ));
        assert!(close(
            &Kernel::new(KernelKind::Quartic, 5).unwrap().weights,
            &k,
            1e-12
        ));
        assert!((q[12] - 0.154286).abs() < 1e-6 && (k[12] - 0.441633).abs() < 1e-6);
    }

    #[test]
    fn separable_formula_equals_hat_matrix() {
        for n in [5, 7, 13, 31] {
            let k = Kernel::new(KernelKind::SeparableQuadratic, n).unwrap();
            let h = hat_matrix_kernel(KernelKind::SeparableQuadratic, n).unwrap();
            assert!(close(&k.weights, &h, 1e-12), "quadratic n {n}");
        }
        for n in [7, 9, 15, 31] {
            let k = Kernel::new(KernelKind::SeparableQuartic, n).unwrap();
            let h = hat_matrix_kernel(KernelKind::SeparableQuartic, n).unwrap();
            assert!(close(&k.weights, &h, 1e-11), "quartic n {n}");
        }
    }

    #[test]
    fn kernel_properties() {
        let kinds = [
            KernelKind::SeparableQuadratic,
            KernelKind::SeparableQuartic,
            KernelKind::Quadratic,
            KernelKind::Quartic,
        ];
        for kind in kinds {
            for n in [7, 11, 15, 31] {
                let k = Kernel::new(kind, n).unwrap();
                let w = &k.weights;
                let sum: f64 = w.iter().sum();
                assert!((sum - 1.0).abs() < 1e-12, "{kind:?} {n} sum {sum}");
                // 4-fold symmetry: mirror in x, in y, and transpose.
                for j in 0..n {
                    for i in 0..n {
                        let v = w[j * n + i];
                        assert!((v - w[j * n + (n - 1 - i)]).abs() < 1e-12);
                        assert!((v - w[(n - 1 - j) * n + i]).abs() < 1e-12);
                        assert!((v - w[i * n + j]).abs() < 1e-12);
                    }
                }
                // Centre value = sum of squares (noise-variance reduction).
                let ss: f64 = w.iter().map(|v| v * v).sum();
                assert!((w[n * n / 2] - ss).abs() < 1e-12, "{kind:?} {n}");
                // Reproduces every basis polynomial at the centre (and, convolved, everywhere
                // the kernel fits inside the table).
                let h = (n / 2) as f64;
                for &(p, q) in &basis_terms(kind) {
                    let mut acc = 0.0;
                    for j in 0..n {
                        for i in 0..n {
                            // Evaluate around the point (0.7, -1.3) to exercise non-zero values.
                            let x = i as f64 - h + 0.7;
                            let y = j as f64 - h - 1.3;
                            acc += w[j * n + i] * x.powi(p) * y.powi(q);
                        }
                    }
                    let want = 0.7f64.powi(p) * (-1.3f64).powi(q);
                    assert!(
                        (acc - want).abs() < 1e-9 * (1.0 + want.abs()),
                        "{kind:?} {n} {p} {q}"
                    );
                }
            }
        }
    }

    #[test]
    fn size_rule() {
        // docs/method/epsf.md#acceptance reference cases.
        assert_eq!(auto_kernel_size(2.35482 * 3.0, 4), 31);
        assert_eq!(auto_kernel_size(2.5, 4), 13);
        assert_eq!(auto_kernel_size(2.0, 6), 15);
        assert_eq!(auto_kernel_size(0.5, 4), 5);
    }

    #[test]
    fn separable_smoothing_equals_direct_convolution() {
        let n = 17;
        let table: Vec<f64> = (0..n * n)
            .map(|k| ((k * 7919) % 101) as f64 / 101.0)
            .collect();
        let k = Kernel::new(KernelKind::SeparableQuadratic, 7).unwrap();
        let direct = Kernel {
            separable: None,
            ..k.clone()
        };
        assert!(close(
            &k.smooth(&table, n),
            &direct.smooth(&table, n),
            1e-12
        ));
        assert_eq!(
            Kernel::new(KernelKind::SeparableQuartic, 5),
            Err(KernelError::QuarticTooSmall(5))
        );
    }
}
