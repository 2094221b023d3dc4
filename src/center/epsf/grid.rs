//! The gridded ePSF table (docs/method/epsf.md#representation) and its interpolation.
//!
//! Nodes sit at offsets (u - c)/ovs, u = 0..N-1, c = R_E ovs, on both axes. The interpolant is
//! the tensor-product cubic spline through the node values with not-a-knot ends, held as
//! uniform cubic B-spline coefficients c_{-1..N} per axis (N + 2 of them): the N interpolation
//! conditions plus the two not-a-knot conditions (third derivative continuous across the second
//! and the second-to-last node) fix them. The spline is linear in the node values, so the
//! coefficient table is Q Z Q^T with one (N+2) x N matrix Q per grid size, computed once per
//! table; an evaluation then reads 16 coefficients, and its derivatives come from the same 16.

use crate::lsq::linalg::gauss_jordan_in_place;
use crate::psf::{AxisWeights, Epsf};

/// How the table is interpolated between nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Tensor-product cubic spline, not-a-knot ends (the default of docs/method/epsf.md#representation).
    #[default]
    Spline,
    /// Keys (1981) cubic convolution, a = -0.5: local, no solve, ~20x larger error.
    Keys,
}

/// Errors building a table.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error(
        "ePSF table of {len} values is not {n} x {n} with n = 2 R_E ovs + 1 (R_E {r_e}, ovs {ovs})"
    )]
    Shape {
        len: usize,
        n: usize,
        r_e: usize,
        ovs: usize,
    },
    #[error("ePSF oversampling must be at least 1 and R_E at least 1 (got ovs {ovs}, R_E {r_e})")]
    Size { ovs: usize, r_e: usize },
    #[error("ePSF table holds a non-finite value")]
    NonFinite,
}

/// An ePSF on a square grid with its interpolation coefficients.
#[derive(Debug, Clone)]
pub struct EpsfGrid {
    ovs: usize,
    r_e: usize,
    n: usize,
    values: Vec<f64>,
    interpolation: Interpolation,
    /// (N+2) x (N+2), row-major in y; entry (v+1, u+1) multiplies the basis function of node
    /// (u, v) (spline) or holds the padded node value (Keys).
    coef: Vec<f64>,
}

/// Oversampling of docs/method/epsf.md#oversampling: 4, or 6 when FWHM < 2.5 px.
pub fn auto_ovs(fwhm_px: f64) -> usize {
    if fwhm_px < UNDERSAMPLED_FWHM_PX { 6 } else { 4 }
}

/// Below this FWHM a frame is undersampled: the ePSF's defaults sample it finer (ovs 6) and
/// fit it within a wider window.
pub const UNDERSAMPLED_FWHM_PX: f64 = 2.5;

/// Half-size R_E = max(ceil(1.5 FWHM), ceil(R_f) + 3) px.
pub fn half_size_px(fwhm_px: f64, fit_radius_px: f64) -> usize {
    ((1.5 * fwhm_px).ceil().max(fit_radius_px.ceil() + 3.0)).max(1.0) as usize
}

impl EpsfGrid {
    /// Builds the interpolant of `values` (N x N, row-major in y, N = 2 r_e ovs + 1).
    pub fn new(
        values: Vec<f64>,
        ovs: usize,
        r_e: usize,
        interpolation: Interpolation,
    ) -> Result<Self, GridError> {
        if ovs == 0 || r_e == 0 {
            return Err(GridError::Size { ovs, r_e });
        }
        let n = 2 * r_e * ovs + 1;
        if values.len() != n * n {
            return Err(GridError::Shape {
                len: values.len(),
                n,
                r_e,
                ovs,
            });
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(GridError::NonFinite);
        }
        let coef = match interpolation {
            Interpolation::Spline => spline_coefficients(&values, n),
            Interpolation::Keys => keys_padding(&values, n),
        };
        Ok(EpsfGrid {
            ovs,
            r_e,
            n,
            values,
            interpolation,
            coef,
        })
    }

    /// Tabulates an analytic ePSF at the nodes (no normalisation).
    pub fn tabulate(
        psf: &dyn Epsf,
        ovs: usize,
        r_e: usize,
        interpolation: Interpolation,
    ) -> Result<Self, GridError> {
        let n = 2 * r_e * ovs + 1;
        let c = (r_e * ovs) as f64;
        let mut v = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                v[j * n + i] = psf.value((i as f64 - c) / ovs as f64, (j as f64 - c) / ovs as f64);
            }
        }
        EpsfGrid::new(v, ovs, r_e, interpolation)
    }

    pub fn ovs(&self) -> usize {
        self.ovs
    }
    /// Half-size R_E in pixels.
    pub fn half_size_px(&self) -> usize {
        self.r_e
    }
    /// Nodes per axis, N = 2 R_E ovs + 1.
    pub fn size(&self) -> usize {
        self.n
    }
    /// Node values, N x N row-major in y.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }
    /// Offset (px) of node index u from the centre.
    pub fn node_offset(&self, u: usize) -> f64 {
        (u as f64 - (self.r_e * self.ovs) as f64) / self.ovs as f64
    }
    /// Sum of the nodes divided by ovs^2: 1 for a normalised table.
    pub fn normalisation(&self) -> f64 {
        self.values.iter().sum::<f64>() / (self.ovs * self.ovs) as f64
    }
    /// The interpolation coefficients, (N+2) x (N+2); a linear combination of tables with weights
    /// summing to 1 has the same combination of coefficients (both interpolants are linear).
    pub(crate) fn coefficients(&self) -> &[f64] {
        &self.coef
    }

    /// A table from precomputed coefficients of the same layout (bilinear fiducial mixtures).
    pub(crate) fn from_parts(
        values: Vec<f64>,
        coef: Vec<f64>,
        ovs: usize,
        r_e: usize,
        interpolation: Interpolation,
    ) -> Self {
        let n = 2 * r_e * ovs + 1;
        debug_assert_eq!(values.len(), n * n);
        debug_assert_eq!(coef.len(), (n + 2) * (n + 2));
        EpsfGrid {
            ovs,
            r_e,
            n,
            values,
            interpolation,
            coef,
        }
    }

    /// Position in node units and the base index of the 4-coefficient stencil; None outside.
    #[inline]
    fn locate(&self, d: f64) -> Option<(usize, f64)> {
        let t = d * self.ovs as f64 + (self.r_e * self.ovs) as f64;
        let last = (self.n - 1) as f64;
        if !(0.0..=last).contains(&t) {
            return None;
        }
        let i = (t.floor() as usize).min(self.n - 2);
        Some((i, t - i as f64))
    }

    #[inline]
    fn axis(&self, d: f64) -> AxisWeights {
        AxisWeights(self.locate(d).map(|(i, u)| {
            let (b, db) = self.basis(u);
            (i, b, db)
        }))
    }

    #[inline]
    fn basis(&self, u: f64) -> ([f64; 4], [f64; 4]) {
        match self.interpolation {
            Interpolation::Spline => bspline_basis(u),
            Interpolation::Keys => keys_basis(u),
        }
    }

    #[inline]
    fn combine(&self, ix: usize, iy: usize, bx: &[f64; 4], by: &[f64; 4]) -> f64 {
        let m = self.n + 2;
        let mut s = 0.0;
        for (b, wy) in by.iter().enumerate() {
            let row = &self.coef[(iy + b) * m + ix..(iy + b) * m + ix + 4];
            s += wy * (row[0] * bx[0] + row[1] * bx[1] + row[2] * bx[2] + row[3] * bx[3]);
        }
        s
    }
}

impl Epsf for EpsfGrid {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        let (Some((ix, ux)), Some((iy, uy))) = (self.locate(dx), self.locate(dy)) else {
            return 0.0;
        };
        let (bx, _) = self.basis(ux);
        let (by, _) = self.basis(uy);
        self.combine(ix, iy, &bx, &by)
    }

    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        self.value_grad_from(&self.axis(dx), &self.axis(dy))
    }

    fn axis_weights(&self, d: f64) -> Option<AxisWeights> {
        Some(self.axis(d))
    }

    fn value_grad_from(&self, x: &AxisWeights, y: &AxisWeights) -> (f64, f64, f64) {
        let (Some((ix, bx, dbx)), Some((iy, by, dby))) = (x.0, y.0) else {
            return (0.0, 0.0, 0.0);
        };
        let m = self.n + 2;
        let (mut v, mut gx, mut gy) = (0.0, 0.0, 0.0);
        for b in 0..4 {
            let row = &self.coef[(iy + b) * m + ix..(iy + b) * m + ix + 4];
            let rv = row[0] * bx[0] + row[1] * bx[1] + row[2] * bx[2] + row[3] * bx[3];
            let rd = row[0] * dbx[0] + row[1] * dbx[1] + row[2] * dbx[2] + row[3] * dbx[3];
            v += by[b] * rv;
            gx += by[b] * rd;
            gy += dby[b] * rv;
        }
        let s = self.ovs as f64;
        (v, gx * s, gy * s)
    }

    fn support_radius(&self) -> f64 {
        self.r_e as f64
    }
}

/// Uniform cubic B-spline weights of coefficients i-1..i+2 at fraction u of interval [i, i+1],
/// and their derivatives with respect to the node coordinate.
#[inline]
fn bspline_basis(u: f64) -> ([f64; 4], [f64; 4]) {
    let v = 1.0 - u;
    let u2 = u * u;
    let u3 = u2 * u;
    (
        [
            v * v * v / 6.0,
            (3.0 * u3 - 6.0 * u2 + 4.0) / 6.0,
            (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) / 6.0,
            u3 / 6.0,
        ],
        [
            -0.5 * v * v,
            0.5 * (3.0 * u2 - 4.0 * u),
            0.5 * (-3.0 * u2 + 2.0 * u + 1.0),
            0.5 * u2,
        ],
    )
}

const KEYS_A: f64 = -0.5;

#[inline]
fn keys_kernel(s: f64) -> (f64, f64) {
    let a = KEYS_A;
    let x = s.abs();
    let sign = if s < 0.0 { -1.0 } else { 1.0 };
    if x <= 1.0 {
        (
            (a + 2.0) * x * x * x - (a + 3.0) * x * x + 1.0,
            sign * (3.0 * (a + 2.0) * x * x - 2.0 * (a + 3.0) * x),
        )
    } else if x < 2.0 {
        (
            a * x * x * x - 5.0 * a * x * x + 8.0 * a * x - 4.0 * a,
            sign * (3.0 * a * x * x - 10.0 * a * x + 8.0 * a),
        )
    } else {
        (0.0, 0.0)
    }
}

/// Keys weights of nodes i-1..i+2 at fraction u, and their derivatives.
#[inline]
fn keys_basis(u: f64) -> ([f64; 4], [f64; 4]) {
    let mut w = [0.0; 4];
    let mut d = [0.0; 4];
    for k in 0..4 {
        // Node i-1+k lies at distance u - (k - 1) from the evaluation point.
        let (kv, kd) = keys_kernel(u - (k as f64 - 1.0));
        w[k] = kv;
        d[k] = kd;
    }
    (w, d)
}

/// Node values padded by one on each side with Keys' boundary condition
/// f_{-1} = 3 f_0 - 3 f_1 + f_2 (exact for quadratics).
fn keys_padding(values: &[f64], n: usize) -> Vec<f64> {
    let m = n + 2;
    let mut out = vec![0.0; m * m];
    let pad = |line: &[f64]| -> Vec<f64> {
        let k = line.len();
        let mut p = Vec::with_capacity(k + 2);
        p.push(3.0 * line[0] - 3.0 * line[1] + line[2]);
        p.extend_from_slice(line);
        p.push(3.0 * line[k - 1] - 3.0 * line[k - 2] + line[k - 3]);
        p
    };
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(n);
    for j in 0..n {
        rows.push(pad(&values[j * n..(j + 1) * n]));
    }
    for i in 0..m {
        let col: Vec<f64> = rows.iter().map(|r| r[i]).collect();
        let p = pad(&col);
        for j in 0..m {
            out[j * m + i] = p[j];
        }
    }
    out
}

/// The (N+2) x N matrix mapping node values to not-a-knot B-spline coefficients.
fn not_a_knot_operator(n: usize) -> Vec<f64> {
    let m = n + 2;
    // Unknown k (0..m) is coefficient c_{k-1}.
    let mut a = vec![0.0; m * m];
    // Not-a-knot at node 1: c_{-1} - 4c_0 + 6c_1 - 4c_2 + c_3 = 0.
    for (k, w) in [1.0, -4.0, 6.0, -4.0, 1.0].iter().enumerate() {
        a[k] = *w;
    }
    for i in 0..n {
        let row = i + 1;
        a[row * m + i] = 1.0;
        a[row * m + i + 1] = 4.0;
        a[row * m + i + 2] = 1.0;
    }
    // Not-a-knot at node N-2: c_{N-4} - 4c_{N-3} + 6c_{N-2} - 4c_{N-1} + c_N = 0.
    for (k, w) in [1.0, -4.0, 6.0, -4.0, 1.0].iter().enumerate() {
        a[(m - 1) * m + (m - 5 + k)] = *w;
    }
    // Right-hand sides: 6 z_i in rows 1..=n, i.e. the columns 1..=n of 6 A^-1.
    let mut rhs = vec![0.0; m * n];
    for i in 0..n {
        rhs[(i + 1) * n + i] = 6.0;
    }
    gauss_jordan_in_place(&mut a, m, &mut rhs, n);
    rhs
}

/// C = Q Z Q^T for the node table Z (n x n, row-major in y).
fn spline_coefficients(values: &[f64], n: usize) -> Vec<f64> {
    let q = not_a_knot_operator(n);
    let m = n + 2;
    // Along x: t[v][k] = sum_u Q[k][u] Z[v][u].
    let mut t = vec![0.0; n * m];
    for v in 0..n {
        let z = &values[v * n..(v + 1) * n];
        for k in 0..m {
            let qk = &q[k * n..(k + 1) * n];
            t[v * m + k] = qk.iter().zip(z).map(|(a, b)| a * b).sum();
        }
    }
    // Along y: c[l][k] = sum_v Q[l][v] t[v][k].
    let mut c = vec![0.0; m * m];
    for l in 0..m {
        let ql = &q[l * n..(l + 1) * n];
        let out = &mut c[l * m..(l + 1) * m];
        for (v, &w) in ql.iter().enumerate() {
            if w == 0.0 {
                continue;
            }
            let tv = &t[v * m..(v + 1) * m];
            for k in 0..m {
                out[k] += w * tv[k];
            }
        }
    }
    c
}

impl crate::report::epsf_plots::NodeTable for EpsfGrid {
    fn size(&self) -> usize {
        EpsfGrid::size(self)
    }
    fn values(&self) -> &[f64] {
        EpsfGrid::values(self)
    }
    fn half_size_px(&self) -> usize {
        EpsfGrid::half_size_px(self)
    }
    fn ovs(&self) -> usize {
        EpsfGrid::ovs(self)
    }
    fn node_offset(&self, u: usize) -> f64 {
        EpsfGrid::node_offset(self, u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::profile::PixelGaussian;

    fn max_interp_error(psf: &dyn Epsf, ovs: usize, r_e: usize, interp: Interpolation) -> f64 {
        let g = EpsfGrid::tabulate(psf, ovs, r_e, interp).unwrap();
        let peak = psf.value(0.0, 0.0);
        let mut worst: f64 = 0.0;
        // Off-node points (irrational-ish fractions) over the whole table.
        let steps = 4 * r_e * ovs;
        for a in 0..steps {
            let dx = -(r_e as f64) + (a as f64 + 0.37) * (2.0 * r_e as f64) / steps as f64;
            for b in (0..steps).step_by(3) {
                let dy = -(r_e as f64) + (b as f64 + 0.61) * (2.0 * r_e as f64) / steps as f64;
                worst = worst.max((g.value(dx, dy) - psf.value(dx, dy)).abs());
            }
        }
        worst / peak
    }

    #[test]
    fn spline_reproduces_nodes_and_cubics() {
        // A cubic polynomial is reproduced exactly by a not-a-knot spline.
        let (ovs, r_e) = (2, 2);
        let n = 2 * r_e * ovs + 1;
        let f = |x: f64, y: f64| 0.3 + x - 0.2 * x * x * x + 0.5 * y * y - 0.1 * x * y * y * y;
        let c = (r_e * ovs) as f64;
        let mut v = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                v[j * n + i] = f((i as f64 - c) / ovs as f64, (j as f64 - c) / ovs as f64);
            }
        }
        let g = EpsfGrid::new(v, ovs, r_e, Interpolation::Spline).unwrap();
        for &(x, y) in &[(0.13, -1.7), (1.99, 0.4), (-2.0, 2.0), (0.0, 0.0)] {
            assert!((g.value(x, y) - f(x, y)).abs() < 1e-12, "{x} {y}");
            let (_, gx, gy) = g.value_grad(x, y);
            let fx = 1.0 - 0.6 * x * x - 0.1 * y * y * y;
            let fy = y - 0.3 * x * y * y;
            assert!((gx - fx).abs() < 1e-11 && (gy - fy).abs() < 1e-11);
        }
        assert_eq!(g.value(2.01, 0.0), 0.0);
    }

    #[test]
    fn interpolation_errors_of_section_5_1() {
        // Set 1 Gaussian at ovs 4: below 1e-6 of the peak (spec: 7.4e-7 measured).
        let e = max_interp_error(&PixelGaussian::new(3.0), 4, 11, Interpolation::Spline);
        assert!(e < 1e-6, "sigma 3 ovs 4 spline {e:e}");
        // Gaussian sigma 1.2 at ovs 6: below 1e-5.
        let e2 = max_interp_error(&PixelGaussian::new(1.2), 6, 6, Interpolation::Spline);
        assert!(e2 < 1e-5, "sigma 1.2 ovs 6 spline {e2:e}");
        // Keys: ~2e-5 and ~1e-4 (acceptable fallback); check it is worse but bounded.
        let k1 = max_interp_error(&PixelGaussian::new(3.0), 4, 11, Interpolation::Keys);
        let k2 = max_interp_error(&PixelGaussian::new(1.2), 6, 6, Interpolation::Keys);
        // The FWHM 2.0 Moffat (beta 1.2, sigma_P 1.2) at ovs 6: docs/method/epsf.md#representation quotes 2.9e-5.
        let m = crate::center::epsf::testutil::PixelMoffat::from_fwhm(2.0, 1.2, 25.0);
        let e3 = max_interp_error(&m, 6, 6, Interpolation::Spline);
        assert!(e3 < 5e-5, "Moffat FWHM 2 ovs 6 spline {e3:e}");
        eprintln!(
            "interpolation error / peak: spline sigma 3 ovs 4 {e:e}, sigma 1.2 ovs 6 {e2:e}, Moffat FWHM 2 ovs 6 {e3:e}; keys {k1:e}, {k2:e}"
        );
        assert!(k1 < 5e-5 && k1 > 1e-6, "keys sigma 3 {k1:e}");
        assert!(k2 < 3e-4 && k2 > 1e-5, "keys sigma 1.2 {k2:e}");
    }

    #[test]
    fn spline_gradient_matches_differences() {
        let g = EpsfGrid::tabulate(&PixelGaussian::new(1.5), 4, 6, Interpolation::Spline).unwrap();
        let (x, y, h) = (0.3711, -0.912, 1e-6);
        let (_, gx, gy) = g.value_grad(x, y);
        let nx = (g.value(x + h, y) - g.value(x - h, y)) / (2.0 * h);
        let ny = (g.value(x, y + h) - g.value(x, y - h)) / (2.0 * h);
        assert!((gx - nx).abs() < 1e-7 && (gy - ny).abs() < 1e-7);
        let k = EpsfGrid::tabulate(&PixelGaussian::new(1.5), 4, 6, Interpolation::Keys).unwrap();
        let (_, gx, _) = k.value_grad(x, y);
        let nx = (k.value(x + h, y) - k.value(x - h, y)) / (2.0 * h);
        assert!((gx - nx).abs() < 1e-7);
    }

    #[test]
    fn shape_errors_are_reported() {
        assert!(matches!(
            EpsfGrid::new(vec![0.0; 10], 4, 1, Interpolation::Spline),
            Err(GridError::Shape { n: 9, .. })
        ));
    }
}
