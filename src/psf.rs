//! The effective PSF as the centering fits see it (Anderson & King 2000): the fraction of a
//! star's flux that falls in a pixel, as a function of the offset of the pixel centre from the
//! star centre. It already contains the pixel integration, so a pixel's model is
//! `f * psi(i - x_c, j - y_c)` with no further integration.
//!
//! Analytic profiles (simulator), gridded ePSF tables (builder) and spatially variable fields all
//! implement these traits, so `epsf` and `true_epsf` share one fitting routine.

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
}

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
