//! Seeded synthetic stamps for the ePSF tests: B0 + Poisson(F psi) + Normal(0, sigma_B^2),
//! Moffat profiles integrated over pixels, and the Cramer-Rao bound of science.md 6.1.
#![allow(dead_code)]

use crate::image::Image;
use crate::psf::{Epsf, PsfField};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal, Poisson};
use rand_pcg::Pcg64;

pub fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

/// A star of a synthetic frame.
#[derive(Clone, Copy, Debug)]
pub struct Truth {
    pub x: f64,
    pub y: f64,
    pub flux: f64,
}

/// Positions on an nx x ny grid of `cell` px cells with a uniform phase in [-1/2, 1/2).
pub fn grid_positions(nx: usize, ny: usize, cell: f64, rng: &mut Pcg64) -> Vec<(f64, f64)> {
    let mut v = Vec::with_capacity(nx * ny);
    for b in 0..ny {
        for a in 0..nx {
            let x = ((a as f64 + 0.5) * cell).round() + rng.random_range(-0.5..0.5);
            let y = ((b as f64 + 0.5) * cell).round() + rng.random_range(-0.5..0.5);
            v.push((x, y));
        }
    }
    v
}

/// Renders the stars within `radius_px` of each centre: B0 + Poisson(F psi) + N(0, sigma_B^2)
/// (or, with `poisson_sky`, Poisson(B0 + F psi) + N(0, sigma_B^2)).
#[allow(clippy::too_many_arguments)]
pub fn render(
    width: usize,
    height: usize,
    stars: &[Truth],
    field: &dyn PsfField,
    radius_px: f64,
    b0: f64,
    sigma_b: f64,
    poisson_sky: bool,
    seed: u64,
) -> Image {
    let mut r = rng(seed);
    let mut lam = vec![0.0; width * height];
    for s in stars {
        let psf = field.at(s.x, s.y);
        let (i0, i1) = (
            (s.x - radius_px).ceil().max(0.0) as usize,
            ((s.x + radius_px).floor() as usize).min(width - 1),
        );
        let (j0, j1) = (
            (s.y - radius_px).ceil().max(0.0) as usize,
            ((s.y + radius_px).floor() as usize).min(height - 1),
        );
        for j in j0..=j1 {
            for i in i0..=i1 {
                let (dx, dy) = (i as f64 - s.x, j as f64 - s.y);
                if dx * dx + dy * dy <= radius_px * radius_px {
                    lam[j * width + i] += s.flux * psf.value(dx, dy);
                }
            }
        }
    }
    let normal = Normal::new(0.0, sigma_b.max(1e-300)).unwrap();
    let mut img = Image::filled(width, height, b0);
    for k in 0..width * height {
        let mean = if poisson_sky { lam[k] + b0 } else { lam[k] };
        let p = if mean > 0.0 {
            Poisson::new(mean).unwrap().sample(&mut r)
        } else {
            0.0
        };
        let base = if poisson_sky { 0.0 } else { b0 };
        let noise = if sigma_b > 0.0 {
            normal.sample(&mut r)
        } else {
            0.0
        };
        img.data[k] = base + p + noise;
    }
    img
}

/// Noise-free rendering (B0 + F psi).
pub fn render_exact(
    width: usize,
    height: usize,
    stars: &[Truth],
    field: &dyn PsfField,
    radius_px: f64,
    b0: f64,
) -> Image {
    let mut img = Image::filled(width, height, b0);
    for s in stars {
        let psf = field.at(s.x, s.y);
        for j in 0..height {
            for i in 0..width {
                let (dx, dy) = (i as f64 - s.x, j as f64 - s.y);
                if dx * dx + dy * dy <= radius_px * radius_px {
                    img.data[j * width + i] += s.flux * psf.value(dx, dy);
                }
            }
        }
    }
    img
}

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
        let r = trunc_px.floor() as i64;
        let mut s = 0.0;
        for j in -r..=r {
            for i in -r..=r {
                if (i * i + j * j) as f64 <= trunc_px * trunc_px {
                    s += m.raw(i as f64, j as f64);
                }
            }
        }
        m.norm = 1.0 / s;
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

/// Sample std (N - 1).
pub fn std(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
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
