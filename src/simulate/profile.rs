//! Generating profiles of the synthetic sets, each as a pixel-integrated ePSF (docs/method/simulation.md#profiles).
//!
//! Offsets (dx, dy) are those of the pixel centre from the star centre, so a pixel covers
//! [dx - 1/2, dx + 1/2] x [dy - 1/2, dy + 1/2] in the profile's own coordinates.

use std::sync::Arc;

use super::Error;
use crate::psf::{Epsf, FWHM_PER_SIGMA, PsfField, fiducial_weights};

/// Standard normal CDF, Phi(z) = (1 + erf(z / sqrt 2)) / 2.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// Set 1: a circular Gaussian PSF of standard deviation `sigma` px integrated over square pixels
/// of uniform response:
/// psi(dx, dy) = [Phi((dx+1/2)/s) - Phi((dx-1/2)/s)] * [Phi((dy+1/2)/s) - Phi((dy-1/2)/s)].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelGaussian {
    pub sigma: f64,
}

impl PixelGaussian {
    pub fn new(sigma: f64) -> Self {
        PixelGaussian { sigma }
    }

    fn axis(&self, d: f64) -> (f64, f64) {
        let s = self.sigma;
        let (a, b) = ((d + 0.5) / s, (d - 0.5) / s);
        let v = normal_cdf(a) - normal_cdf(b);
        let density = |z: f64| (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        (v, (density(a) - density(b)) / s)
    }
}

impl Epsf for PixelGaussian {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        self.axis(dx).0 * self.axis(dy).0
    }

    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        let (vx, gx) = self.axis(dx);
        let (vy, gy) = self.axis(dy);
        (vx * vy, gx * vy, vx * gy)
    }

    fn support_radius(&self) -> f64 {
        8.0 * self.sigma
    }
}

/// Gauss-Legendre nodes and weights of order 8 mapped to [-1/2, 1/2] (weights sum to 1).
const GL8_T: [f64; 8] = [
    -0.480_144_928_248_768_2,
    -0.398_333_238_706_813_4,
    -0.262_766_204_958_164_5,
    -0.091_717_321_247_824_9,
    0.091_717_321_247_824_9,
    0.262_766_204_958_164_5,
    0.398_333_238_706_813_4,
    0.480_144_928_248_768_2,
];
const GL8_W: [f64; 8] = [
    0.050_614_268_145_188_1,
    0.111_190_517_226_687_2,
    0.156_853_322_938_943_6,
    0.181_341_891_689_181,
    0.181_341_891_689_181,
    0.156_853_322_938_943_6,
    0.111_190_517_226_687_2,
    0.050_614_268_145_188_1,
];

/// Gauss-Legendre order 4 on [-1/2, 1/2], for pixels far from the Moffat's core.
const GL4_T: [f64; 4] = [
    -0.430_568_155_797_026_3,
    -0.169_990_521_792_428_15,
    0.169_990_521_792_428_15,
    0.430_568_155_797_026_3,
];
const GL4_W: [f64; 4] = [
    0.173_927_422_568_726_9,
    0.326_072_577_431_273_05,
    0.326_072_577_431_273_05,
    0.173_927_422_568_726_9,
];

/// Quadrature order by distance. Along a pixel the integrand's nearest complex singularity lies
/// about D = sqrt(d^2 + b^2) from it (d the pixel's distance from the centre, b the minor-axis
/// core radius), and an n-node Gauss-Legendre rule then errs as (4 D)^(-2n): 8 nodes below
/// D = 8 px, 4 nodes beyond. Measured against 8 x 8 (unit test): below 1e-10 of the peak pixel.
const GL4_FROM_PX: f64 = 8.0;

/// Fraction of a Moffat's flux left outside the radius that `support_radius` reports, for
/// untruncated profiles. Beyond it a star's pixels are far below any noise the sets use.
pub const MOFFAT_TAIL_FRACTION: f64 = 1e-3;

/// Shape of a Moffat PSF m = [1 + q]^(-beta), q = u^2/a^2 + v^2/b^2 with u along the position
/// angle. Ellipticity e = 1 - b/a with a = r0/sqrt(1-e), b = r0*sqrt(1-e), so a*b = r0^2 and the
/// total flux does not depend on e.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoffatShape {
    /// Core radius (px); the geometric mean of the two axes' radii when elliptical.
    pub r0: f64,
    pub beta: f64,
    /// 1 - b/a, in [0, 1).
    #[serde(default)]
    pub e: f64,
    /// Direction of the major axis, degrees from +x towards +y.
    #[serde(default)]
    pub pa_deg: f64,
    /// Truncation radius R_s (px): zero for pixel centres beyond it, and unit sum over the pixels
    /// whose centres lie within it at phase 0. `None`: analytic unit total flux (needs beta > 1).
    #[serde(default)]
    pub trunc_px: Option<f64>,
}

impl MoffatShape {
    /// Circular Moffat of the given FWHM: r0 = FWHM / (2 sqrt(2^(1/beta) - 1)).
    pub fn from_fwhm(fwhm_px: f64, beta: f64) -> Self {
        MoffatShape {
            r0: moffat_r0(fwhm_px, beta),
            beta,
            e: 0.0,
            pa_deg: 0.0,
            trunc_px: None,
        }
    }

    pub fn elliptical(mut self, e: f64, pa_deg: f64) -> Self {
        self.e = e;
        self.pa_deg = pa_deg;
        self
    }

    pub fn truncated(mut self, radius_px: f64) -> Self {
        self.trunc_px = Some(radius_px);
        self
    }

    /// FWHM (px) of the circular profile with this r0 (geometric mean FWHM when elliptical).
    pub fn fwhm(&self) -> f64 {
        2.0 * self.r0 * (2f64.powf(1.0 / self.beta) - 1.0).sqrt()
    }

    /// Why this shape cannot be built, if it cannot.
    pub fn check(&self) -> Result<(), Error> {
        let finite = [self.r0, self.beta, self.e, self.pa_deg]
            .iter()
            .all(|v| v.is_finite());
        if !finite || self.r0 <= 0.0 || self.beta <= 0.0 {
            return Err(shape(format!(
                "Moffat needs finite r0 > 0 and beta > 0 (r0 {}, beta {})",
                self.r0, self.beta
            )));
        }
        if !(0.0..1.0).contains(&self.e) {
            return Err(shape(format!(
                "Moffat ellipticity {} outside [0, 1)",
                self.e
            )));
        }
        match self.trunc_px {
            Some(t) if !(t.is_finite() && t >= 1.0) => Err(shape(format!(
                "Moffat truncation radius {t} must be >= 1 px"
            ))),
            None if self.beta <= 1.0 => Err(shape(format!(
                "Moffat with beta {} <= 1 has infinite flux: give a truncation radius",
                self.beta
            ))),
            _ => Ok(()),
        }
    }
}

fn shape(reason: String) -> Error {
    Error::Shape { reason }
}

/// r0 of a Moffat of the given FWHM and beta.
pub fn moffat_r0(fwhm_px: f64, beta: f64) -> f64 {
    fwhm_px / (2.0 * (2f64.powf(1.0 / beta) - 1.0).sqrt())
}

/// A Moffat PSF integrated over each pixel by Gauss-Legendre quadrature: 8 x 8 nodes in the
/// core, 4 x 4 far out where they agree with 8 x 8 to better than 1e-10 of the peak pixel (see
/// `GL4_FROM_PX`). The gradient is the exact derivative of that quadrature, so a fit sees a
/// consistent value and Jacobian.
#[derive(Debug, Clone, PartialEq)]
pub struct Moffat {
    shape: MoffatShape,
    /// q = cxx x^2 + 2 cxy x y + cyy y^2.
    cxx: f64,
    cxy: f64,
    cyy: f64,
    /// Squared minor-axis core radius (px^2).
    b2: f64,
    norm: f64,
    support: f64,
}

impl Moffat {
    /// Builds the profile; panics never, but an invalid shape gives NaN values, so callers
    /// taking user input go through `MoffatShape::check` (as `ProfileSpec::build` does).
    pub fn new(shape: MoffatShape) -> Self {
        let e = shape.e.clamp(0.0, 0.999);
        let a2 = shape.r0 * shape.r0 / (1.0 - e);
        let b2 = shape.r0 * shape.r0 * (1.0 - e);
        let (s, c) = shape.pa_deg.to_radians().sin_cos();
        let mut m = Moffat {
            shape,
            cxx: c * c / a2 + s * s / b2,
            cxy: c * s * (1.0 / a2 - 1.0 / b2),
            cyy: s * s / a2 + c * c / b2,
            b2,
            norm: 1.0,
            support: 0.0,
        };
        match shape.trunc_px {
            Some(rs) => {
                m.support = rs;
                m.norm = 1.0 / disc_sum_with(rs, |x, y| m.raw(x, y));
            }
            None => {
                let beta = shape.beta;
                m.norm = (beta - 1.0) / (std::f64::consts::PI * shape.r0 * shape.r0);
                // Flux outside radius R (along the major axis) is (1 + R^2/a^2)^(1 - beta).
                let x = MOFFAT_TAIL_FRACTION.powf(1.0 / (1.0 - beta)) - 1.0;
                m.support = a2.sqrt() * x.max(0.0).sqrt() + 1.0;
            }
        }
        m
    }

    pub fn shape(&self) -> &MoffatShape {
        &self.shape
    }

    /// The unnormalised PSF value at (x, y).
    #[inline]
    fn m(&self, x: f64, y: f64) -> f64 {
        let q = self.cxx * x * x + 2.0 * self.cxy * x * y + self.cyy * y * y;
        (-self.shape.beta * (1.0 + q).ln()).exp()
    }

    /// The quadrature rule for the pixel at offset (dx, dy).
    #[inline]
    fn rule(&self, dx: f64, dy: f64) -> (&'static [f64], &'static [f64]) {
        let d2 = dx * dx + dy * dy + self.b2;
        if d2 < GL4_FROM_PX * GL4_FROM_PX {
            (&GL8_T, &GL8_W)
        } else {
            (&GL4_T, &GL4_W)
        }
    }

    /// The unnormalised pixel integral.
    fn raw(&self, dx: f64, dy: f64) -> f64 {
        let (t, w) = self.rule(dx, dy);
        self.raw_with(dx, dy, t, w)
    }

    fn raw_with(&self, dx: f64, dy: f64, t: &[f64], w: &[f64]) -> f64 {
        let mut sum = 0.0;
        for (ty, wy) in t.iter().zip(w) {
            let y = dy + ty;
            let mut row = 0.0;
            for (tx, wx) in t.iter().zip(w) {
                row += wx * self.m(dx + tx, y);
            }
            sum += wy * row;
        }
        sum
    }

    #[inline]
    fn outside(&self, dx: f64, dy: f64) -> bool {
        matches!(self.shape.trunc_px, Some(rs) if dx * dx + dy * dy > rs * rs)
    }
}

impl Epsf for Moffat {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        if self.outside(dx, dy) {
            return 0.0;
        }
        self.norm * self.raw(dx, dy)
    }

    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        if self.outside(dx, dy) {
            return (0.0, 0.0, 0.0);
        }
        let beta = self.shape.beta;
        let (t, wts) = self.rule(dx, dy);
        let (mut v, mut gx, mut gy) = (0.0, 0.0, 0.0);
        for (ty, wy) in t.iter().zip(wts) {
            let y = dy + ty;
            for (tx, wx) in t.iter().zip(wts) {
                let x = dx + tx;
                let w = wx * wy;
                let q = self.cxx * x * x + 2.0 * self.cxy * x * y + self.cyy * y * y;
                let m = (-beta * (1.0 + q).ln()).exp();
                // dm/dq = -beta m / (1 + q).
                let dm = -beta * m / (1.0 + q);
                v += w * m;
                gx += w * dm * 2.0 * (self.cxx * x + self.cxy * y);
                gy += w * dm * 2.0 * (self.cxy * x + self.cyy * y);
            }
        }
        (self.norm * v, self.norm * gx, self.norm * gy)
    }

    fn support_radius(&self) -> f64 {
        self.support
    }
}

/// A sum of weighted, displaced ePSFs: psi = sum_k w_k psi_k(dx - ox_k, dy - oy_k). With
/// unit-flux components the weights are flux fractions (set 4: 0.8 and 0.2).
pub struct Mixture {
    parts: Vec<(f64, f64, f64, Arc<dyn Epsf>)>,
    support: f64,
}

impl Mixture {
    /// `parts`: (weight, offset x, offset y, component).
    pub fn new(parts: Vec<(f64, f64, f64, Arc<dyn Epsf>)>) -> Self {
        let support = parts
            .iter()
            .map(|(_, ox, oy, p)| p.support_radius() + ox.hypot(*oy))
            .fold(0.0, f64::max);
        Mixture { parts, support }
    }
}

impl Epsf for Mixture {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        self.parts
            .iter()
            .map(|(w, ox, oy, p)| w * p.value(dx - ox, dy - oy))
            .sum()
    }

    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        let mut out = (0.0, 0.0, 0.0);
        for (w, ox, oy, p) in &self.parts {
            let (v, gx, gy) = p.value_grad(dx - ox, dy - oy);
            out.0 += w * v;
            out.1 += w * gx;
            out.2 += w * gy;
        }
        out
    }

    fn support_radius(&self) -> f64 {
        self.support
    }
}

/// Sum of psi over the pixels within the support of a star at phase 0.
pub fn phase0_sum(psf: &dyn Epsf) -> f64 {
    disc_sum(psf, psf.support_radius())
}

/// Sum of psi over the pixels whose centres lie within `r` px of a star at phase 0.
pub fn disc_sum(psf: &dyn Epsf, r: f64) -> f64 {
    disc_sum_with(r, |x, y| psf.value(x, y))
}

/// Sum of `f(x, y)` over the integer offsets within `r` px of the origin, row by row.
pub fn disc_sum_with(r: f64, f: impl Fn(f64, f64) -> f64) -> f64 {
    let n = r.floor() as i64;
    let mut sum = 0.0;
    for j in -n..=n {
        for i in -n..=n {
            let (x, y) = (i as f64, j as f64);
            if x * x + y * y <= r * r {
                sum += f(x, y);
            }
        }
    }
    sum
}

/// The largest pixel value of the profile at phase 0 (docs/method/simulation.md#stopping-rule: peak = F * psi_max).
/// Searches the pixels within 5 px of the centre, which holds the maximum of every profile here.
pub fn psi_max(psf: &dyn Epsf) -> f64 {
    let mut best = 0.0f64;
    for j in -5..=5 {
        for i in -5..=5 {
            best = best.max(psf.value(i as f64, j as f64));
        }
    }
    best
}

/// A spatially variable ePSF: `nx` x `ny` fiducial ePSFs at the zone centres of a
/// `width` x `height` frame, bilinearly interpolated (docs/method/epsf.md#spatially-variable-epsf) and renormalised to a
/// unit phase-0 pixel sum over the disc of the largest table support (the same disc for every
/// table, so the blend of any four sums to exactly 1 there).
pub struct FiducialField {
    pub width: usize,
    pub height: usize,
    pub nx: usize,
    pub ny: usize,
    tables: Vec<Arc<dyn Epsf>>,
    sums: Vec<f64>,
}

impl FiducialField {
    /// `tables` in row-major fiducial order (k = row * nx + column); must hold nx * ny entries.
    pub fn new(
        width: usize,
        height: usize,
        nx: usize,
        ny: usize,
        tables: Vec<Arc<dyn Epsf>>,
    ) -> Self {
        let r = tables
            .iter()
            .map(|t| t.support_radius())
            .fold(0.0, f64::max);
        let sums = tables.iter().map(|t| disc_sum(t.as_ref(), r)).collect();
        FiducialField {
            width,
            height,
            nx,
            ny,
            tables,
            sums,
        }
    }

    pub fn tables(&self) -> &[Arc<dyn Epsf>] {
        &self.tables
    }
}

impl PsfField for FiducialField {
    fn at(&self, x: f64, y: f64) -> Arc<dyn Epsf> {
        let w = fiducial_weights(x, y, self.width, self.height, self.nx, self.ny);
        let z: f64 = w.iter().map(|&(k, wk)| wk * self.sums[k]).sum();
        let parts = w
            .iter()
            .map(|&(k, wk)| (wk / z, 0.0, 0.0, self.tables[k].clone()))
            .collect();
        Arc::new(Mixture::new(parts))
    }
}

/// A Moffat whose shape varies across the frame: r0, beta and the ellipticity components
/// (e cos 2 pa, e sin 2 pa) are interpolated bilinearly between nx x ny fiducial shapes at the
/// zone centres (weights of docs/method/epsf.md#spatially-variable-epsf), and each star gets one Moffat of the interpolated
/// shape. Cheaper than blending four tables per pixel, and a real PSF at every position.
pub struct MoffatShapeField {
    pub width: usize,
    pub height: usize,
    pub nx: usize,
    pub ny: usize,
    shapes: Vec<MoffatShape>,
}

impl MoffatShapeField {
    /// `shapes` row-major (k = row * nx + column), nx * ny of them, untruncated.
    pub fn new(
        width: usize,
        height: usize,
        nx: usize,
        ny: usize,
        shapes: Vec<MoffatShape>,
    ) -> Self {
        MoffatShapeField {
            width,
            height,
            nx,
            ny,
            shapes,
        }
    }

    /// The interpolated shape at (x, y).
    pub fn shape_at(&self, x: f64, y: f64) -> MoffatShape {
        let w = fiducial_weights(x, y, self.width, self.height, self.nx, self.ny);
        let (mut r0, mut beta, mut c, mut s) = (0.0, 0.0, 0.0, 0.0);
        for &(k, wk) in &w {
            let sh = &self.shapes[k];
            let (s2, c2) = (2.0 * sh.pa_deg.to_radians()).sin_cos();
            r0 += wk * sh.r0;
            beta += wk * sh.beta;
            c += wk * sh.e * c2;
            s += wk * sh.e * s2;
        }
        let e = c.hypot(s);
        let pa = if e > 0.0 {
            0.5 * s.atan2(c).to_degrees()
        } else {
            0.0
        };
        MoffatShape {
            r0,
            beta,
            e,
            pa_deg: pa,
            trunc_px: None,
        }
    }
}

impl PsfField for MoffatShapeField {
    fn at(&self, x: f64, y: f64) -> Arc<dyn Epsf> {
        Arc::new(Moffat::new(self.shape_at(x, y)))
    }
}

/// sigma_P of docs/method/simulation.md#sigma-p: the sigma of the circular Gaussian A exp(-r^2 / 2 s^2) (no
/// baseline) that best fits, unweighted, the pixel-integrated profile at phase 0 with the centre
/// fixed, over the pixels with r <= 2.5 s; iterated from s = FWHM / 2.35482 until s is stable.
pub fn sigma_p(psf: &dyn Epsf, fwhm_px: f64) -> f64 {
    let mut s = fwhm_px / FWHM_PER_SIGMA;
    let radius = 8.0 * s + 30.0;
    let n = radius.ceil() as i64;
    let mut pix: Vec<(f64, f64)> = Vec::new();
    for j in -n..=n {
        for i in -n..=n {
            let r2 = (i * i + j * j) as f64;
            pix.push((r2, psf.value(i as f64, j as f64)));
        }
    }
    for _ in 0..200 {
        let rmax2 = (2.5 * s) * (2.5 * s);
        let set: Vec<(f64, f64)> = pix.iter().copied().filter(|p| p.0 <= rmax2).collect();
        // With A eliminated, the residual is sum p^2 - (sum p g)^2 / sum g^2: maximise the ratio.
        let score = |t: f64| {
            let (mut pg, mut gg) = (0.0, 0.0);
            for &(r2, p) in &set {
                let g = (-r2 / (2.0 * t * t)).exp();
                pg += p * g;
                gg += g * g;
            }
            pg * pg / gg
        };
        let next = golden_max(score, 0.5 * s, 2.0 * s);
        let done = (next - s).abs() < 1e-12 * s;
        s = next;
        if done {
            break;
        }
    }
    s
}

/// Maximum of a unimodal function on [a, b] by golden-section search, to ~1e-13 relative.
fn golden_max(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    while (b - a) > 1e-13 * (a.abs() + b.abs()) {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    0.5 * (a + b)
}

/// The set-2 profile: Moffat beta = 1.2 of the given FWHM truncated at R_s = 25 px.
pub fn paper_set2(fwhm_px: f64) -> MoffatShape {
    MoffatShape::from_fwhm(fwhm_px, 1.2).truncated(25.0)
}

/// The set-3 stand-in: Moffat beta = 3.5, FWHM 6.44 px.
pub fn paper_set3() -> MoffatShape {
    MoffatShape::from_fwhm(6.44, 3.5)
}

/// The set-4 stand-in: 0.8 Moffat(r0 3.6, beta 2.8) + 0.2 Moffat(r0 5.4, beta 2.8) displaced by
/// (+1.2, +0.6) px, unit-flux components. (weight, offset x, offset y, shape).
pub fn paper_set4() -> Vec<(f64, f64, f64, MoffatShape)> {
    let c = |r0: f64| MoffatShape {
        r0,
        beta: 2.8,
        e: 0.0,
        pa_deg: 0.0,
        trunc_px: None,
    };
    vec![(0.8, 0.0, 0.0, c(3.6)), (0.2, 1.2, 0.6, c(5.4))]
}

/// The set-5 stand-in's coma: each fiducial is its core shape plus a copy of weight
/// `SET5_COMA.0` displaced outwards by `SET5_COMA.1` px per grid unit from the central fiducial
/// (0.57 px at a corner), so that the light's centre, and with it any symmetric model's, moves
/// with position while the true position (the core's centre) does not.
pub const SET5_COMA: (f64, f64) = (0.2, 0.2);

/// The set-5 stand-in's nine fiducial core shapes (row-major): Moffat beta 2.2, FWHM 4.05 px,
/// the ellipticity growing from 0 at the centre to 0.15 at the corners and the major axis
/// radial, as field astigmatism would make it; `SET5_COMA` adds the asymmetry.
pub fn paper_set5() -> Vec<MoffatShape> {
    let mut out = Vec::with_capacity(9);
    for r in 0..3 {
        for c in 0..3 {
            let (u, v) = (c as f64 - 1.0, r as f64 - 1.0);
            let e = 0.15 * u.hypot(v) / std::f64::consts::SQRT_2;
            let pa = v.atan2(u).to_degrees();
            out.push(
                MoffatShape::from_fwhm(4.05, 2.2).elliptical(e, if e > 0.0 { pa } else { 0.0 }),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_gaussian_sums_to_one_and_has_known_peak() {
        let g = PixelGaussian::new(3.0);
        let mut sum = 0.0;
        for j in -30..=30 {
            for i in -30..=30 {
                sum += g.value(i as f64, j as f64);
            }
        }
        assert!((sum - 1.0).abs() < 1e-12, "sum {sum}");
        // docs/method/simulation.md#stopping-rule: the largest pixel value at phase 0 for sigma = 3.
        assert!((g.value(0.0, 0.0) - 0.0175212).abs() < 5e-8);
    }

    #[test]
    fn pixel_gaussian_gradient_matches_differences() {
        let g = PixelGaussian::new(1.3);
        let (_, gx, gy) = g.value_grad(0.37, -0.81);
        let h = 1e-6;
        let nx = (g.value(0.37 + h, -0.81) - g.value(0.37 - h, -0.81)) / (2.0 * h);
        let ny = (g.value(0.37, -0.81 + h) - g.value(0.37, -0.81 - h)) / (2.0 * h);
        assert!((gx - nx).abs() < 1e-8 && (gy - ny).abs() < 1e-8);
    }

    #[test]
    fn moffat_r0_of_table() {
        // docs/method/simulation.md#moffat-width: r0 1.131, 1.414, 2.828 for FWHM 2.0, 2.5, 5.0 at beta 1.2.
        for (fwhm, r0) in [(2.0, 1.131), (2.5, 1.414), (5.0, 2.828)] {
            assert!((moffat_r0(fwhm, 1.2) - r0).abs() < 6e-4, "{fwhm}");
            assert!((MoffatShape::from_fwhm(fwhm, 1.2).fwhm() - fwhm).abs() < 1e-12);
        }
    }

    #[test]
    fn sigma_p_table() {
        // docs/method/simulation.md#sigma-p: sigma_P of the set-2 Moffats, set 3 and set 4.
        for (fwhm, want) in [(2.0, 1.1989), (2.5, 1.5114), (5.0, 2.9415)] {
            let m = Moffat::new(paper_set2(fwhm));
            let s = sigma_p(&m, fwhm);
            assert!((s - want).abs() < 1.5e-4, "FWHM {fwhm}: sigma_P {s}");
        }
        let m3 = Moffat::new(paper_set3());
        let s3 = sigma_p(&m3, 6.44);
        assert!((s3 - 3.0).abs() < 0.01, "set 3 sigma_P {s3}");
        let m4 = set4();
        let s4 = sigma_p(&m4, paper_set4()[0].3.fwhm());
        assert!((s4 - 1.944).abs() < 1.5e-3, "set 4 sigma_P {s4}");
        // Set 1 by the definition itself (docs/method/simulation.md#sigma-p: 3.0139).
        let s1 = sigma_p(&PixelGaussian::new(3.0), 3.0 * 2.354_820_045);
        assert!((s1 - 3.0139).abs() < 1.5e-4, "set 1 {s1}");
    }

    fn set4() -> Mixture {
        Mixture::new(
            paper_set4()
                .into_iter()
                .map(|(w, ox, oy, s)| (w, ox, oy, Arc::new(Moffat::new(s)) as Arc<dyn Epsf>))
                .collect(),
        )
    }

    #[test]
    fn truncated_moffat_sums_to_one_at_phase_0_and_is_symmetric() {
        for fwhm in [2.0, 5.0] {
            let m = Moffat::new(paper_set2(fwhm));
            assert!((phase0_sum(&m) - 1.0).abs() < 1e-13);
            assert_eq!(m.value(25.5, 0.0), 0.0);
            assert!(m.value(25.0, 0.0) > 0.0);
            let (mut mx, mut my) = (0.0, 0.0);
            for j in -25i64..=25 {
                for i in -25i64..=25 {
                    let v = m.value(i as f64, j as f64);
                    mx += i as f64 * v;
                    my += j as f64 * v;
                }
            }
            assert!(mx.abs() < 1e-13 && my.abs() < 1e-13, "{mx} {my}");
        }
    }

    #[test]
    fn untruncated_moffats_have_unit_flux() {
        // Sum over a large area against the analytic tail (1 + R^2/r0^2)^(1-beta) outside R.
        let s = MoffatShape::from_fwhm(6.44, 3.5);
        let m = Moffat::new(s);
        let mut sum = 0.0;
        let n = 150i64;
        for j in -n..=n {
            for i in -n..=n {
                sum += m.value(i as f64, j as f64);
            }
        }
        let tail = (1.0 + (n as f64 / s.r0).powi(2)).powf(1.0 - s.beta);
        assert!((sum + tail - 1.0).abs() < 2e-6, "{sum} {tail}");
        // Elliptical: the flux does not depend on e.
        let e = Moffat::new(s.elliptical(0.15, 30.0));
        let mut sum_e = 0.0;
        for j in -n..=n {
            for i in -n..=n {
                sum_e += e.value(i as f64, j as f64);
            }
        }
        assert!((sum_e - sum).abs() < 1e-5, "{sum_e} {sum}");
        // Set 4: unit-flux components, so the mixture is unit flux too.
        let m4 = set4();
        assert!((phase0_sum(&m4) - 1.0).abs() < 2e-3);
    }

    #[test]
    fn moffat_quadrature_is_converged() {
        // Against 8 x 8 Gauss-Legendre on each of 4 x 4 sub-pixels.
        let s = MoffatShape::from_fwhm(2.0, 1.2).elliptical(0.1, 20.0);
        let m = Moffat::new(s.truncated(25.0));
        for &(dx, dy) in &[(0.0, 0.0), (0.3, -0.2), (1.0, 0.5), (2.7, 1.9)] {
            let mut fine = 0.0;
            for qy in 0..4 {
                for qx in 0..4 {
                    let ox = -0.375 + 0.25 * qx as f64;
                    let oy = -0.375 + 0.25 * qy as f64;
                    let mut sub = 0.0;
                    for l in 0..8 {
                        for k in 0..8 {
                            sub += GL8_W[k]
                                * GL8_W[l]
                                * m.m(dx + ox + GL8_T[k] / 4.0, dy + oy + GL8_T[l] / 4.0);
                        }
                    }
                    fine += sub / 16.0;
                }
            }
            let coarse = m.raw(dx, dy);
            assert!(
                (coarse - fine).abs() < 1e-9 * fine,
                "{dx},{dy}: {coarse} {fine}"
            );
        }
    }

    #[test]
    fn reduced_quadrature_far_out_agrees_with_8x8() {
        // At and beyond the switch radii the cheaper rules match 8 x 8 nodes to 1e-10 of the
        // peak pixel.
        for shape in [
            paper_set2(2.0),
            MoffatShape::from_fwhm(2.0, 4.8).elliptical(0.15, 40.0),
            MoffatShape::from_fwhm(8.2, 2.9),
        ] {
            let m = Moffat::new(shape);
            for r in [7.0, 8.0, 10.0, 16.0, 24.0, 32.0, 48.0, 80.0] {
                for (dx, dy) in [(r, 0.0), (0.6 * r, 0.8 * r), (-0.7 * r, 0.7 * r)] {
                    let d2 = dx * dx + dy * dy + m.b2;
                    if d2 < GL4_FROM_PX * GL4_FROM_PX {
                        continue;
                    }
                    let fine = m.raw_with(dx, dy, &GL8_T, &GL8_W);
                    let used = m.raw(dx, dy);
                    let peak = m.raw(0.0, 0.0);
                    assert!(
                        (used - fine).abs() < 1e-10 * peak,
                        "{shape:?} at ({dx},{dy}): {used} vs {fine}"
                    );
                }
            }
        }
    }

    #[test]
    fn moffat_gradient_matches_differences() {
        let m = Moffat::new(MoffatShape::from_fwhm(4.0, 2.5).elliptical(0.12, 35.0));
        for &(dx, dy) in &[(0.37, -0.81), (-2.2, 1.4), (0.0, 0.0)] {
            let (v, gx, gy) = m.value_grad(dx, dy);
            assert!((v - m.value(dx, dy)).abs() < 1e-16);
            let h = 1e-5;
            let nx = (m.value(dx + h, dy) - m.value(dx - h, dy)) / (2.0 * h);
            let ny = (m.value(dx, dy + h) - m.value(dx, dy - h)) / (2.0 * h);
            assert!(
                (gx - nx).abs() < 1e-9 && (gy - ny).abs() < 1e-9,
                "{gx} {nx} {gy} {ny}"
            );
        }
    }

    #[test]
    fn elliptical_moffat_major_axis_along_position_angle() {
        let m = Moffat::new(MoffatShape::from_fwhm(4.0, 2.5).elliptical(0.15, 90.0));
        assert!(m.value(0.0, 3.0) > m.value(3.0, 0.0));
        let m = Moffat::new(MoffatShape::from_fwhm(4.0, 2.5).elliptical(0.15, 0.0));
        assert!(m.value(3.0, 0.0) > m.value(0.0, 3.0));
    }

    #[test]
    fn set4_first_moment_is_displaced_by_the_second_component() {
        let m4 = set4();
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for j in -60i64..=60 {
            for i in -60i64..=60 {
                let v = m4.value(i as f64, j as f64);
                sx += i as f64 * v;
                sy += j as f64 * v;
                s += v;
            }
        }
        // 0.2 * (1.2, 0.6) = (0.24, 0.12), up to the truncated wings of the far components.
        assert!(
            (sx / s - 0.24).abs() < 5e-3 && (sy / s - 0.12).abs() < 5e-3,
            "{sx} {sy}"
        );
    }

    #[test]
    fn shape_field_interpolates_shapes() {
        let mut shapes = vec![MoffatShape::from_fwhm(4.0, 2.5); 9];
        shapes[1] = MoffatShape::from_fwhm(5.0, 2.5).elliptical(0.1, 30.0);
        let f = MoffatShapeField::new(300, 300, 3, 3, shapes.clone());
        // At a fiducial centre: its own shape (up to the angle's round trip).
        let s1 = f.shape_at(149.5, 49.5);
        assert!((s1.r0 - shapes[1].r0).abs() < 1e-12 && (s1.e - 0.1).abs() < 1e-12);
        assert!((s1.pa_deg - 30.0).abs() < 1e-9);
        // Halfway to fiducial 0: mean r0, half the ellipticity vector.
        let h = f.shape_at(99.5, 49.5);
        assert!((h.r0 - 0.5 * (shapes[0].r0 + shapes[1].r0)).abs() < 1e-12);
        assert!((h.e - 0.05).abs() < 1e-12 && (h.pa_deg - 30.0).abs() < 1e-9);
        let psf = f.at(99.5, 49.5);
        assert_eq!(psf.value(0.4, 1.0), Moffat::new(h).value(0.4, 1.0));
    }

    #[test]
    fn set5_field_interpolates_and_renormalises() {
        let tables: Vec<Arc<dyn Epsf>> = paper_set5()
            .into_iter()
            .map(|s| Arc::new(Moffat::new(s)) as Arc<dyn Epsf>)
            .collect();
        let centre = tables[4].clone();
        let f = FiducialField::new(300, 300, 3, 3, tables);
        let z4 = f.sums[4];
        let at_centre = f.at(149.5, 149.5);
        assert!((at_centre.value(0.3, 0.2) - centre.value(0.3, 0.2) / z4).abs() < 1e-16);
        for (x, y) in [(99.5, 123.0), (0.0, 0.0), (280.0, 17.0)] {
            let b = f.at(x, y);
            assert!((phase0_sum(b.as_ref()) - 1.0).abs() < 1e-12);
        }
        // Halfway between fiducials 0 and 1 the blend is their mean.
        let half = f.at(99.5, 49.5);
        let t = f.tables();
        let want = (t[0].value(1.0, 2.0) + t[1].value(1.0, 2.0)) / (f.sums[0] + f.sums[1]);
        assert!((half.value(1.0, 2.0) - want).abs() < 1e-16);
        let s = sigma_p(centre.as_ref(), 4.05);
        assert!((s - 2.0).abs() < 0.03, "set 5 sigma_P {s}");
    }
}
