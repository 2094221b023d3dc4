//! What the ePSF tests add to `crate::testkit`'s seeded frames: Moffat profiles integrated over
//! pixels, mixtures, a crude centroid and the Cramer-Rao bound of docs/method/bounds.md#cramer-rao-bound.
#![allow(dead_code)]

use super::build::SamplingStar;
use crate::image::Image;
use crate::psf::Epsf;
use crate::simulate::profile::disc_sum_with;
use rand::RngExt;

pub use crate::testkit::{Scene, Truth, grid_positions, grid_stars, rng, std};

const GL8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

/// An elliptical Moffat [1 + q(x, y)/r0^2]^-beta integrated over pixels by 8 x 8 Gauss-Legendre,
/// normalised to unit sum over the pixels whose centres lie within `trunc_px` (phase 0), with
/// axis ratio 1 - ellipticity at position angle `pa_rad`, centred at (cx, cy) relative to the
/// star position.
#[derive(Clone, Copy, Debug)]
pub struct PixelMoffat {
    pub r0: f64,
    pub beta: f64,
    pub ellipticity: f64,
    pub pa_rad: f64,
    pub cx: f64,
    pub cy: f64,
    pub trunc_px: f64,
    norm: f64,
}

impl PixelMoffat {
    pub fn new(r0: f64, beta: f64, trunc_px: f64) -> Self {
        Self::elliptical(r0, beta, 0.0, 0.0, trunc_px)
    }
    pub fn from_fwhm(fwhm: f64, beta: f64, trunc_px: f64) -> Self {
        Self::new(
            fwhm / (2.0 * (2f64.powf(1.0 / beta) - 1.0).sqrt()),
            beta,
            trunc_px,
        )
    }
    pub fn elliptical(r0: f64, beta: f64, ellipticity: f64, pa_rad: f64, trunc_px: f64) -> Self {
        let mut m = PixelMoffat {
            r0,
            beta,
            ellipticity,
            pa_rad,
            cx: 0.0,
            cy: 0.0,
            trunc_px,
            norm: 1.0,
        };
        m.norm = 1.0 / disc_sum_with(trunc_px, |x, y| m.raw(x, y));
        m
    }
    pub fn shifted(mut self, cx: f64, cy: f64) -> Self {
        self.cx = cx;
        self.cy = cy;
        self
    }
    fn raw(&self, dx: f64, dy: f64) -> f64 {
        let (s, c) = self.pa_rad.sin_cos();
        let q = 1.0 - self.ellipticity;
        let mut acc = 0.0;
        for (ax, wx) in GL8 {
            let x = dx - self.cx + 0.5 * ax;
            for (ay, wy) in GL8 {
                let y = dy - self.cy + 0.5 * ay;
                let u = c * x + s * y;
                let v = (-s * x + c * y) / q;
                acc += wx * wy * (1.0 + (u * u + v * v) / (self.r0 * self.r0)).powf(-self.beta);
            }
        }
        acc * 0.25
    }
}

impl Epsf for PixelMoffat {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        self.norm * self.raw(dx, dy)
    }
    fn support_radius(&self) -> f64 {
        self.trunc_px
    }
}

/// A flux-weighted sum of profiles (set 4: two Moffat components).
pub struct Mixture(pub Vec<(f64, Box<dyn Epsf>)>);

impl Epsf for Mixture {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        self.0.iter().map(|(w, p)| w * p.value(dx, dy)).sum()
    }
    fn support_radius(&self) -> f64 {
        self.0
            .iter()
            .map(|(_, p)| p.support_radius())
            .fold(0.0, f64::max)
    }
}

/// Full Cramer-Rao bound of x_c (px) for parameters (x_c, y_c, f), V = F psi + sigma_B^2, over
/// the disc R_f about the true centre, averaged in variance over pixel phases.
pub fn cramer_rao_x(
    psf: &dyn Epsf,
    flux: f64,
    sigma_b: f64,
    fit_radius_px: f64,
    phases: usize,
) -> f64 {
    let mut var = 0.0;
    let mut r = rng(99);
    for _ in 0..phases {
        let (px, py): (f64, f64) = (r.random_range(-0.5..0.5), r.random_range(-0.5..0.5));
        let mut fm = [[0.0; 3]; 3];
        let rr = fit_radius_px.ceil() as i64 + 1;
        for j in -rr..=rr {
            for i in -rr..=rr {
                let (dx, dy) = (i as f64 - px, j as f64 - py);
                if dx * dx + dy * dy > fit_radius_px * fit_radius_px {
                    continue;
                }
                let (v, gx, gy) = psf.value_grad(dx, dy);
                let d = [-flux * gx, -flux * gy, v];
                let vv = flux * v + sigma_b * sigma_b;
                for a in 0..3 {
                    for b in 0..3 {
                        fm[a][b] += d[a] * d[b] / vv;
                    }
                }
            }
        }
        let inv = crate::lsq::linalg::spd_inverse(&fm).unwrap();
        var += inv[0][0];
    }
    (var / phases as f64).sqrt()
}

/// Sampling stars started `(dx, dy)` px off the truth, on the known pedestal of 1000.
pub fn offset_starts(truth: &[Truth], (dx, dy): (f64, f64)) -> Vec<SamplingStar> {
    truth
        .iter()
        .map(|t| SamplingStar {
            x: t.x + dx,
            y: t.y + dy,
            background: 1000.0,
            flux: None,
        })
        .collect()
}

/// Intensity-weighted centroid in a (2 h + 1) box about the brightest pixel near (x, y): a crude
/// start, as a detection stage would give before its G fit.
pub fn centroid(img: &Image, x: f64, y: f64, h: i64, b: f64) -> (f64, f64) {
    let (ic, jc) = (x.round() as i64, y.round() as i64);
    let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for j in jc - h..=jc + h {
        for i in ic - h..=ic + h {
            let v = (img.get(i as usize, j as usize) - b).max(0.0);
            s += v;
            sx += v * i as f64;
            sy += v * j as f64;
        }
    }
    (sx / s, sy / s)
}
