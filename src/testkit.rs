//! Support shared by the unit tests: the shared-data finder, and seeded frames of stars whose
//! expected counts come from the simulator's own renderer (`simulate::render::add_star`), so the
//! tests measure against the same pixels the simulator writes.

use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal, Poisson};
use rand_pcg::Pcg64;

use crate::detect::Detection;
use crate::image::Image;
use crate::psf::{Epsf, PsfField};
use crate::simulate::render::{Placed, add_star};

/// `shared/data/real`: the first ancestor of the crate root that holds it, so the tests find it
/// from a worktree as well as from the main checkout. Panics when there is none: the real-data
/// tests are acceptance tests and must not pass by skipping.
pub fn shared_real() -> PathBuf {
    let mut dir = Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf();
    loop {
        let cand = dir.join("shared/data/real");
        if cand.is_dir() {
            return cand;
        }
        if !dir.pop() {
            panic!("no shared/data/real above {}", env!("CARGO_MANIFEST_DIR"));
        }
    }
}

/// A file or folder below `shared/data/real`.
pub fn real(rel: &str) -> PathBuf {
    shared_real().join(rel)
}

/// B0 of the grid frames (ADU).
pub const PEDESTAL: f64 = 1000.0;

/// Detection `id` at (x, y) on a frame of pedestal `PEDESTAL`, as detection would hand it to
/// centering: its peak above the pedestal at the nearest pixel, no flags.
pub fn detection(img: &Image, id: usize, x: f64, y: f64) -> Detection {
    Detection {
        id,
        x,
        y,
        flux: 0.0,
        peak: img.get(x.round() as usize, y.round() as usize) - PEDESTAL,
        background: PEDESTAL,
        npix: 0,
        segment: 0,
        flags: 0,
        snr: f64::INFINITY,
    }
}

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

/// Positions on an nx x ny grid of `cell` px cells with a uniform phase in [-1/2, 1/2), drawn
/// x then y, star by star.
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

/// The stars of `grid_positions`, all of flux `flux`.
pub fn grid_stars(nx: usize, ny: usize, cell: f64, flux: f64, rng: &mut Pcg64) -> Vec<Truth> {
    grid_positions(nx, ny, cell, rng)
        .into_iter()
        .map(|(x, y)| Truth { x, y, flux })
        .collect()
}

/// A profile rendered out to `.1` px from the centre, whatever its own support: the tests choose
/// how far each star's light reaches.
struct Reach<'a>(&'a dyn Epsf, f64);

impl Epsf for Reach<'_> {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        self.0.value(dx, dy)
    }
    fn support_radius(&self) -> f64 {
        self.1
    }
}

/// Stars of a field on a frame, each lit out to `radius_px` from its centre, on a pedestal B0.
pub struct Scene<'a> {
    width: usize,
    height: usize,
    stars: &'a [Truth],
    field: &'a dyn PsfField,
    radius_px: f64,
    b0: f64,
}

impl<'a> Scene<'a> {
    /// The scene on the pedestal `PEDESTAL`.
    pub fn new(
        width: usize,
        height: usize,
        stars: &'a [Truth],
        field: &'a dyn PsfField,
        radius_px: f64,
    ) -> Self {
        Scene {
            width,
            height,
            stars,
            field,
            radius_px,
            b0: PEDESTAL,
        }
    }

    pub fn pedestal(self, b0: f64) -> Self {
        Scene { b0, ..self }
    }

    /// Noise-free: B0 + F psi.
    pub fn exact(&self) -> Image {
        let mut img = Image::filled(self.width, self.height, self.b0);
        self.add_stars(&mut img.data);
        img
    }

    /// B0 + Poisson(F psi) + N(0, sigma_B^2).
    pub fn noisy(&self, sigma_b: f64, seed: u64) -> Image {
        self.draw(sigma_b, false, seed)
    }

    /// Poisson(B0 + F psi) + N(0, sigma_B^2): the pedestal is a Poisson sky.
    pub fn poisson_sky(&self, sigma_b: f64, seed: u64) -> Image {
        self.draw(sigma_b, true, seed)
    }

    /// Adds F psi of every star to the pixels whose centres lie within `radius_px` of it.
    fn add_stars(&self, buf: &mut [f64]) {
        for s in self.stars {
            let psf = self.field.at(s.x, s.y);
            let star = Placed {
                x: s.x,
                y: s.y,
                flux: s.flux,
                psf: &Reach(psf.as_ref(), self.radius_px),
            };
            add_star(buf, self.width, self.height, &star, 0.0);
        }
    }

    /// The noise is drawn pixel by pixel, Poisson then normal, with `Poisson::new` even for
    /// sky-only pixels: the seeded numbers the ePSF tests assert rest on that order, which
    /// `simulate::noise::PixelNoise` does not keep.
    fn draw(&self, sigma_b: f64, poisson_sky: bool, seed: u64) -> Image {
        let mut r = rng(seed);
        let mut lam = vec![0.0; self.width * self.height];
        self.add_stars(&mut lam);
        let b0 = self.b0;
        let normal = Normal::new(0.0, sigma_b.max(1e-300)).unwrap();
        let mut img = Image::filled(self.width, self.height, b0);
        for (v, &lam) in img.data.iter_mut().zip(&lam) {
            let mean = if poisson_sky { lam + b0 } else { lam };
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
            *v = base + p + noise;
        }
        img
    }
}

/// A frame of `n` x `n` isolated stars of flux `flux` spaced `spacing` px apart, each at a
/// uniform random pixel phase: M = B0 + Poisson(F psi) + Normal(0, sigma_b^2) (noise-free when
/// `noisy` is false). Each star lights only its own `spacing` x `spacing` tile, and the Poisson
/// draws go tile by tile before the normal ones pixel by pixel: the order the centering tests'
/// seeded figures were recorded with. Returns the frame and the true centres (0-based).
pub fn grid_frame(
    psf: &dyn Epsf,
    flux: f64,
    sigma_b: f64,
    n: usize,
    spacing: f64,
    seed: u64,
    noisy: bool,
) -> (Image, Vec<(f64, f64)>) {
    let size = (n as f64 * spacing).round() as usize;
    let mut rng = rng(seed);
    let truth = grid_positions(n, n, spacing, &mut rng);
    let half = (spacing / 2.0).floor() as i64;
    let side = 2 * half as usize;
    // The tile's far corners, at any phase.
    let reach = Reach(psf, (half as f64 + 1.0) * std::f64::consts::SQRT_2);
    let mut img = Image::filled(size, size, PEDESTAL);
    let mut tile = vec![0.0; side * side];
    for &(x, y) in &truth {
        let (i0, j0) = (x.round() as i64 - half, y.round() as i64 - half);
        tile.fill(0.0);
        // x - i0 is exact, so every pixel sees the same offset as in frame coordinates.
        let star = Placed {
            x: x - i0 as f64,
            y: y - j0 as f64,
            flux,
            psf: &reach,
        };
        add_star(&mut tile, side, side, &star, 0.0);
        for (k, &lambda) in tile.iter().enumerate() {
            let (i, j) = (i0 + (k % side) as i64, j0 + (k / side) as i64);
            if i < 0 || j < 0 || i >= size as i64 || j >= size as i64 {
                continue;
            }
            let v = if noisy && lambda > 0.0 {
                Poisson::new(lambda).map_or(lambda, |p| p.sample(&mut rng))
            } else {
                lambda
            };
            img.data[j as usize * size + i as usize] += v;
        }
    }
    if noisy && sigma_b > 0.0 {
        let nd = Normal::new(0.0, sigma_b).expect("positive sigma");
        for v in img.data.iter_mut() {
            *v += nd.sample(&mut rng);
        }
    }
    (img, truth)
}

/// The index of the true star nearest to (x, y), if within `max_px`.
pub fn nearest(truth: &[(f64, f64)], x: f64, y: f64, max_px: f64) -> Option<usize> {
    truth
        .iter()
        .enumerate()
        .map(|(k, &(tx, ty))| (k, (tx - x).hypot(ty - y)))
        .filter(|&(_, d)| d <= max_px)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, _)| k)
}

pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Sample standard deviation (N - 1).
pub fn std(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)).sqrt()
}

/// Sample standard deviation (N - 1) and mean.
pub fn std_mean(v: &[f64]) -> (f64, f64) {
    (std(v), mean(v))
}
