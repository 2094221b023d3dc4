//! Adding stars' expected counts to a frame: only the pixels within each star's profile support
//! are touched, never the whole frame per star.

use crate::psf::Epsf;

/// One star to render: centre (0-based px), flux (ADU) and its local ePSF.
pub struct Placed<'a> {
    pub x: f64,
    pub y: f64,
    pub flux: f64,
    pub psf: &'a dyn Epsf,
}

/// Radius (px) beyond which the star adds less than `floor_adu` to any pixel, found by stepping
/// outwards along eight directions (the profiles here decrease outwards); at most the support.
pub fn render_radius(psf: &dyn Epsf, flux: f64, floor_adu: f64) -> f64 {
    let support = psf.support_radius();
    if floor_adu <= 0.0 {
        return support;
    }
    const H: f64 = std::f64::consts::FRAC_1_SQRT_2;
    const DIRS: [(f64, f64); 8] = [
        (1.0, 0.0),
        (-1.0, 0.0),
        (0.0, 1.0),
        (0.0, -1.0),
        (H, H),
        (-H, H),
        (H, -H),
        (-H, -H),
    ];
    let mut r = 1.0;
    while r < support {
        let most = DIRS
            .iter()
            .map(|(u, v)| psf.value(r * u, r * v))
            .fold(0.0, f64::max);
        if flux * most < floor_adu {
            return r + 1.0;
        }
        r += 1.0;
    }
    support
}

/// Adds F * psi(i - x, j - y) to every pixel (i, j) of the row-major `width` x `height` buffer
/// whose centre lies within the render radius of the star (the support when `floor_adu` <= 0).
/// Returns the number of pixels touched.
pub fn add_star(buf: &mut [f64], width: usize, height: usize, s: &Placed, floor_adu: f64) -> usize {
    if !(s.x.is_finite() && s.y.is_finite() && s.flux.is_finite()) {
        return 0;
    }
    let r = render_radius(s.psf, s.flux, floor_adu);
    let j0 = (s.y - r).ceil().max(0.0);
    let j1 = (s.y + r).floor().min(height as f64 - 1.0);
    let mut touched = 0;
    if j0 > j1 || !(s.x + r >= 0.0 && s.x - r <= width as f64 - 1.0) {
        return 0;
    }
    for j in j0 as usize..=j1 as usize {
        let dy = j as f64 - s.y;
        let half = (r * r - dy * dy).max(0.0).sqrt();
        let i0 = (s.x - half).ceil().max(0.0);
        let i1 = (s.x + half).floor().min(width as f64 - 1.0);
        if i0 > i1 {
            continue;
        }
        let row = &mut buf[j * width..(j + 1) * width];
        for i in i0 as usize..=i1 as usize {
            row[i] += s.flux * s.psf.value(i as f64 - s.x, dy);
        }
        touched += (i1 - i0) as usize + 1;
    }
    touched
}

#[cfg(test)]
mod tests {
    use super::super::profile::{Moffat, MoffatShape, PixelGaussian};
    use super::*;

    #[test]
    fn gaussian_star_matches_the_analytic_integral() {
        // Every rendered pixel equals F times the product of normal-CDF differences to 1e-6
        // relative of the peak, and the pixel sum equals F to 1e-6 relative at any phase.
        let g = PixelGaussian::new(1.7);
        let (w, h) = (64, 64);
        let (x, y, f) = (30.37, 31.81, 2.5e5);
        let mut buf = vec![0.0; w * h];
        add_star(
            &mut buf,
            w,
            h,
            &Placed {
                x,
                y,
                flux: f,
                psf: &g,
            },
            0.0,
        );
        let cdf = super::super::profile::normal_cdf;
        let axis = |d: f64| cdf((d + 0.5) / 1.7) - cdf((d - 0.5) / 1.7);
        let peak = f * axis(0.0).powi(2);
        let mut sum = 0.0;
        let (mut mx, mut my) = (0.0, 0.0);
        for j in 0..h {
            for i in 0..w {
                let want = f * axis(i as f64 - x) * axis(j as f64 - y);
                let got = buf[j * w + i];
                assert!((got - want).abs() < 1e-6 * peak, "{i},{j}: {got} {want}");
                sum += got;
                mx += got * i as f64;
                my += got * j as f64;
            }
        }
        assert!((sum / f - 1.0).abs() < 1e-6, "sum {sum}");
        assert!((mx / sum - x).abs() < 1e-4 && (my / sum - y).abs() < 1e-4);
    }

    #[test]
    fn render_radius_follows_brightness() {
        let m = Moffat::new(MoffatShape::from_fwhm(6.0, 3.0));
        let faint = render_radius(&m, 1e3, 0.05);
        let bright = render_radius(&m, 1e7, 0.05);
        assert!(faint < bright && bright <= m.support_radius());
        // Just outside the radius the star adds less than the floor.
        assert!(1e3 * m.value(faint, 0.0) < 0.05);
    }
}
