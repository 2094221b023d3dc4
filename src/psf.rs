//! The effective PSF as the centering fits see it (Anderson & King 2000): the fraction of a
//! star's flux that falls in a pixel, as a function of the offset of the pixel centre from the
//! star centre. It already contains the pixel integration, so a pixel's model is
//! `f * psi(i - x_c, j - y_c)` with no further integration.
//!
//! Analytic profiles (simulator), gridded ePSF tables (builder) and spatially variable fields all
//! implement these traits, so `epsf` and `true_epsf` share one fitting routine.

/// FWHM / sigma of a Gaussian, 2 sqrt(2 ln 2).
pub const FWHM_PER_SIGMA: f64 = 2.354_820_045_030_949;

/// A pixel-integrated, unit-flux PSF as a function of offset (dx, dy) in pixels.
pub trait Epsf: Send + Sync {
    /// psi(dx, dy).
    fn value(&self, dx: f64, dy: f64) -> f64;

    /// (psi, dpsi/ddx, dpsi/ddy). The default uses central differences; implementations with
    /// analytic or spline derivatives override it.
    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        const H: f64 = 1e-4;
        let v = self.value(dx, dy);
        let gx = (self.value(dx + H, dy) - self.value(dx - H, dy)) / (2.0 * H);
        let gy = (self.value(dx, dy + H) - self.value(dx, dy - H)) / (2.0 * H);
        (v, gx, gy)
    }

    /// Radius (px) beyond which psi is zero or negligible.
    fn support_radius(&self) -> f64;

    /// For a separable table (interpolation weights along x times weights along y): the weights
    /// along one axis at offset `d`, which a fit's window shares along each pixel column and row,
    /// so that it computes them once per column and row instead of once per pixel. None for an
    /// ePSF that is not such a table.
    fn axis_weights(&self, _d: f64) -> Option<AxisWeights> {
        None
    }

    /// `value_grad` from the two axes' weights of `axis_weights`.
    fn value_grad_from(&self, _x: &AxisWeights, _y: &AxisWeights) -> (f64, f64, f64) {
        (0.0, 0.0, 0.0)
    }
}

/// A separable table's interpolation along one axis at one offset: the stencil's first node,
/// and the weights and their derivatives; None outside the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisWeights(pub Option<(usize, [f64; 4], [f64; 4])>);

/// An ePSF that may vary across the detector: the local ePSF of a star at (x, y), 0-based pixels.
pub trait PsfField: Send + Sync {
    fn at(&self, x: f64, y: f64) -> std::sync::Arc<dyn Epsf>;
}

/// A constant field: the same ePSF everywhere.
pub struct Constant(pub std::sync::Arc<dyn Epsf>);

impl PsfField for Constant {
    fn at(&self, _x: f64, _y: f64) -> std::sync::Arc<dyn Epsf> {
        self.0.clone()
    }
}

/// Bilinear weights of the fiducial grid (docs/method/epsf.md#spatially-variable-epsf) for a star at (x, y) on a frame of
/// `width` x `height` px split into `nx` x `ny` equal zones whose centres are the fiducial points.
/// Returns up to four (fiducial index k = row * nx + column, weight) pairs with positive weight,
/// summing to 1; positions beyond the outermost fiducial centres are clamped to them.
pub fn fiducial_weights(
    x: f64,
    y: f64,
    width: usize,
    height: usize,
    nx: usize,
    ny: usize,
) -> Vec<(usize, f64)> {
    let axis = |v: f64, size: usize, n: usize| -> (usize, usize, f64) {
        let zone = size as f64 / n as f64;
        // Fractional fiducial index: centre of zone k is at (k + 1/2) * zone - 1/2 (0-based pixels).
        let t = ((v + 0.5) / zone - 0.5).clamp(0.0, (n - 1) as f64);
        let k0 = (t.floor() as usize).min(n.saturating_sub(2));
        let k1 = (k0 + 1).min(n - 1);
        let f = if k1 == k0 { 0.0 } else { t - k0 as f64 };
        (k0, k1, f)
    };
    let (c0, c1, fx) = axis(x, width, nx);
    let (r0, r1, fy) = axis(y, height, ny);
    let mut out: Vec<(usize, f64)> = Vec::with_capacity(4);
    for (r, wy) in [(r0, 1.0 - fy), (r1, fy)] {
        for (c, wx) in [(c0, 1.0 - fx), (c1, fx)] {
            let w = wx * wy;
            if w <= 0.0 {
                continue;
            }
            let k = r * nx + c;
            match out.iter_mut().find(|(kk, _)| *kk == k) {
                Some(e) => e.1 += w,
                None => out.push((k, w)),
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fiducial_weights_at_centres_corners_and_between() {
        // 3 x 3 zones on 300 x 300: fiducial centres at 49.5, 149.5, 249.5.
        assert_eq!(
            fiducial_weights(149.5, 149.5, 300, 300, 3, 3),
            vec![(4, 1.0)]
        );
        assert_eq!(fiducial_weights(0.0, 0.0, 300, 300, 3, 3), vec![(0, 1.0)]);
        let w = fiducial_weights(99.5, 49.5, 300, 300, 3, 3);
        assert_eq!(w.len(), 2);
        assert!(
            w.iter()
                .all(|&(k, v)| (k == 0 || k == 1) && (v - 0.5).abs() < 1e-12)
        );
        let sum: f64 = fiducial_weights(123.0, 211.0, 300, 300, 3, 3)
            .iter()
            .map(|p| p.1)
            .sum();
        assert!((sum - 1.0).abs() < 1e-12);
    }
}
