//! The telescope model (standard coordinates to pixels) and the per-frame image-motion field.

use rand_pcg::Pcg64;

use crate::simulate::noise::{normal, uniform};

/// Maps standard coordinates (xi, eta) about the frame's tangent point to 0-based pixels:
/// (u0, v0) = (parity * xi, eta) / scale, rotated by `rotation_deg`, plus a fixed polynomial
/// distortion of degree <= 4, about the detector centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telescope {
    pub width: usize,
    pub height: usize,
    pub scale_arcsec_per_px: f64,
    pub rotation_deg: f64,
    /// -1: east to the left of north up (the sky as seen); +1: mirrored.
    pub parity: f64,
    /// Size of the distortion at the detector corner (px).
    pub distortion_px: f64,
}

impl Telescope {
    pub fn centre(&self) -> (f64, f64) {
        (
            (self.width as f64 - 1.0) / 2.0,
            (self.height as f64 - 1.0) / 2.0,
        )
    }

    /// Distance (px) of the corner from the centre, the distortion's unit length.
    fn corner(&self) -> f64 {
        let (cx, cy) = self.centre();
        cx.hypot(cy).max(1.0)
    }

    /// Distortion (du, dv) px at ideal offsets (u, v) px from the centre. With s = u/rc, t = v/rc:
    /// du = d (0.7 s rho^2 + 0.2 (s^2 - t^2) + 0.4 s^2 t^2), dv = d (0.7 t rho^2 + 0.4 s t +
    /// 0.4 s t^3): a radial cubic (the usual optical term) with smaller second- and fourth-order
    /// parts, |(du, dv)| ~ d at the corners.
    pub fn distortion(&self, u: f64, v: f64) -> (f64, f64) {
        let rc = self.corner();
        let (s, t) = (u / rc, v / rc);
        let rho2 = s * s + t * t;
        let d = self.distortion_px;
        (
            d * (0.7 * s * rho2 + 0.2 * (s * s - t * t) + 0.4 * s * s * t * t),
            d * (0.7 * t * rho2 + 0.4 * s * t + 0.4 * s * t * t * t),
        )
    }

    /// 0-based pixel position of standard coordinates (radians).
    pub fn to_pixel(&self, xi_rad: f64, eta_rad: f64) -> (f64, f64) {
        let as_per_rad = 180.0 * 3600.0 / std::f64::consts::PI;
        let u0 = self.parity * xi_rad * as_per_rad / self.scale_arcsec_per_px;
        let v0 = eta_rad * as_per_rad / self.scale_arcsec_per_px;
        let (sn, cs) = self.rotation_deg.to_radians().sin_cos();
        let u = u0 * cs - v0 * sn;
        let v = u0 * sn + v0 * cs;
        let (du, dv) = self.distortion(u, v);
        let (cx, cy) = self.centre();
        (cx + u + du, cy + v + dv)
    }
}

/// A smooth random displacement field imitating atmospheric image motion: for each axis a sum
/// of M cosine modes A sqrt(2/M) cos(k.p + phi) with wave vectors drawn from N(0, 1/L^2) per
/// component, so that the covariance is A^2 exp(-|dp|^2 / (2 L^2)) (L the correlation length)
/// and the rms displacement per axis is A.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMotion {
    /// (kx, ky, phase, axis) with k in rad/arcsec; axis 0 = x, 1 = y.
    modes: Vec<(f64, f64, f64, usize)>,
    amp_mas: f64,
    scale_arcsec_per_px: f64,
}

impl ImageMotion {
    pub fn new(
        amplitude_mas: f64,
        corr_arcsec: f64,
        n_modes: usize,
        scale_arcsec_per_px: f64,
        rng: &mut Pcg64,
    ) -> Self {
        let n = if amplitude_mas > 0.0 && corr_arcsec > 0.0 {
            n_modes.max(1)
        } else {
            0
        };
        let mut modes = Vec::with_capacity(2 * n);
        for axis in 0..2 {
            for _ in 0..n {
                let kx = normal(rng) / corr_arcsec;
                let ky = normal(rng) / corr_arcsec;
                let ph = uniform(rng, 0.0, std::f64::consts::TAU);
                modes.push((kx, ky, ph, axis));
            }
        }
        ImageMotion {
            amp_mas: if n > 0 {
                amplitude_mas * (2.0 / n as f64).sqrt()
            } else {
                0.0
            },
            modes,
            scale_arcsec_per_px,
        }
    }

    /// Displacement (dx, dy) in mas along the pixel axes at pixel (x, y).
    pub fn offset_mas(&self, x: f64, y: f64) -> (f64, f64) {
        let (px, py) = (x * self.scale_arcsec_per_px, y * self.scale_arcsec_per_px);
        let mut d = [0.0; 2];
        for &(kx, ky, ph, axis) in &self.modes {
            d[axis] += (kx * px + ky * py + ph).cos();
        }
        (self.amp_mas * d[0], self.amp_mas * d[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::noise::rng_for;

    #[test]
    fn scale_rotation_parity_and_distortion() {
        let t = Telescope {
            width: 2049,
            height: 2049,
            scale_arcsec_per_px: 0.5,
            rotation_deg: 90.0,
            parity: -1.0,
            distortion_px: 0.0,
        };
        let rad = std::f64::consts::PI / (180.0 * 3600.0);
        // 10" east (xi > 0): with parity -1 it goes to -x before rotation, -y after 90 deg.
        let (x, y) = t.to_pixel(10.0 * rad, 0.0);
        assert!(
            (x - 1024.0).abs() < 1e-9 && (y - 1004.0).abs() < 1e-9,
            "{x} {y}"
        );
        let d = Telescope {
            distortion_px: 2.0,
            ..t
        };
        // No distortion at the centre; about d at a corner.
        assert_eq!(d.distortion(0.0, 0.0), (0.0, 0.0));
        let (du, dv) = d.distortion(1024.0, 1024.0);
        let at_corner = du.hypot(dv);
        assert!(at_corner > 1.0 && at_corner < 4.0, "{at_corner}");
    }

    #[test]
    fn image_motion_has_the_asked_rms_and_correlation_length() {
        // Over many realisations: rms per axis A; correlation at separation L about exp(-1/2).
        let (a, l, scale) = (30.0, 20.0, 0.2);
        let (mut s00, mut s01, mut n) = (0.0, 0.0, 0.0);
        for k in 0..400 {
            let m = ImageMotion::new(a, l, 64, scale, &mut rng_for(9, k));
            let p0 = m.offset_mas(100.0, 100.0);
            let p1 = m.offset_mas(100.0 + l / scale, 100.0);
            s00 += p0.0 * p0.0 + p0.1 * p0.1;
            s01 += p0.0 * p1.0 + p0.1 * p1.1;
            n += 2.0;
        }
        let rms = (s00 / n).sqrt();
        let corr = s01 / s00;
        assert!((rms - a).abs() < 0.1 * a, "rms {rms}");
        assert!((corr - (-0.5f64).exp()).abs() < 0.1, "corr {corr}");
        let zero = ImageMotion::new(0.0, l, 64, scale, &mut rng_for(1, 1));
        assert_eq!(zero.offset_mas(5.0, 6.0), (0.0, 0.0));
    }
}
