//! The paper's synthetic sets (docs/method/simulation.md#frame-layout): star grids with random pixel phase on a
//! pedestal, the flux ladder with its S/N < 5 stopping rule, and the sampling frame.

use std::sync::Arc;

use super::Error;
use super::noise::{PixelNoise, SnrTerms, merline_howell_snr, rng_for, uniform};
use super::profile::{disc_sum, disc_sum_with, psi_max};
use super::render::{Placed, add_star};
use super::spec::ProfileSpec;
use crate::image::Image;
use crate::params_check::require;
use crate::psf::{Epsf, PsfField};

/// Where the sky's noise comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkyNoise {
    /// Noiseless pedestal B0 plus Normal(0, sigma_B^2) (the paper's frames).
    #[default]
    Gaussian,
    /// Poisson(B0 + F psi): the pedestal is a Poisson sky and sigma_B is not added.
    Poisson,
}

/// One synthetic frame of a paper set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperFrameSpec {
    pub profile: ProfileSpec,
    /// Identifies the profile in the truth table (its index in the set's profile list).
    pub profile_id: u32,
    pub width: usize,
    pub height: usize,
    /// Stars per row and per column of the grid (15 x 15; 20 x 18 for set 5).
    pub grid_x: usize,
    pub grid_y: usize,
    /// Total flux F of every star (ADU).
    pub flux: f64,
    /// B0 (ADU).
    pub pedestal_adu: f64,
    /// sigma_B (ADU).
    pub sigma_b: f64,
    pub sky_noise: SkyNoise,
    /// Expected values only: no Poisson draw and no sigma_B (pixel-phase studies).
    pub noise_free: bool,
    pub quantise: bool,
    /// Clip at 65535 ADU.
    pub clip_65535: bool,
}

impl Default for PaperFrameSpec {
    fn default() -> Self {
        PaperFrameSpec {
            profile: ProfileSpec::Gaussian { sigma: 3.0 },
            profile_id: 0,
            width: 2048,
            height: 2048,
            grid_x: 15,
            grid_y: 15,
            flux: 1e5,
            pedestal_adu: 1000.0,
            sigma_b: 1.0,
            sky_noise: SkyNoise::Gaussian,
            noise_free: false,
            quantise: false,
            clip_65535: false,
        }
    }
}

/// The true parameters of one star. Coordinates are 0-based pixels (add 1 for FITS).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TruthStar {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    /// Total flux (ADU); for a truncated profile the flux inside R_s.
    pub flux: f64,
    pub profile_id: u32,
}

impl PaperFrameSpec {
    fn noise(&self) -> PixelNoise {
        let poisson_sky = self.sky_noise == SkyNoise::Poisson;
        PixelNoise {
            pedestal_adu: if poisson_sky { 0.0 } else { self.pedestal_adu },
            sky_adu: if poisson_sky { self.pedestal_adu } else { 0.0 },
            gain: 1.0,
            read_noise_adu: if self.noise_free || poisson_sky {
                0.0
            } else {
                self.sigma_b
            },
            poisson: !self.noise_free,
            clip_adu: self.clip_65535.then_some(65535.0),
            quantise: self.quantise,
        }
    }

    fn check(&self) -> Result<(), Error> {
        require(
            self.width > 0 && self.height > 0,
            "width",
            "frame size must be positive",
        )?;
        require(
            self.grid_x > 0 && self.grid_y > 0,
            "grid",
            "star grid must be at least 1 x 1",
        )?;
        require(
            self.flux.is_finite() && self.flux >= 0.0,
            "flux",
            format!("{} must be >= 0", self.flux),
        )?;
        require(
            self.sigma_b.is_finite() && self.sigma_b >= 0.0,
            "sigma_b",
            format!("{} must be >= 0", self.sigma_b),
        )?;
        Ok(())
    }
}

/// The local ePSF at the frame centre (set 5's central fiducial), which defines psi_max.
pub fn central_psf(field: &dyn PsfField, width: usize, height: usize) -> Arc<dyn Epsf> {
    field.at((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0)
}

/// Grid positions: star (a, b) at the centre of cell (a, b) of a grid_x x grid_y split of the
/// frame, plus a phase uniform in [-1/2, 1/2) on each axis.
fn grid_positions(
    width: usize,
    height: usize,
    gx: usize,
    gy: usize,
    n: usize,
    seed: u64,
) -> Vec<(f64, f64)> {
    let mut rng = rng_for(seed, 0);
    let (cw, ch) = (width as f64 / gx as f64, height as f64 / gy as f64);
    let mut out = Vec::with_capacity(n);
    'grid: for b in 0..gy {
        for a in 0..gx {
            if out.len() == n {
                break 'grid;
            }
            // Cell centre in 0-based pixel coordinates: (a + 1/2) * cell - 1/2.
            let x = (a as f64 + 0.5) * cw - 0.5 + uniform(&mut rng, -0.5, 0.5);
            let y = (b as f64 + 0.5) * ch - 0.5 + uniform(&mut rng, -0.5, 0.5);
            out.push((x, y));
        }
    }
    out
}

fn render(spec: &PaperFrameSpec, field: &dyn PsfField, stars: &[TruthStar], seed: u64) -> Image {
    let (w, h) = (spec.width, spec.height);
    let mut img = Image::filled(w, h, 0.0);
    for s in stars {
        let psf = field.at(s.x, s.y);
        add_star(
            &mut img.data,
            w,
            h,
            &Placed {
                x: s.x,
                y: s.y,
                flux: s.flux,
                psf: psf.as_ref(),
            },
            0.0,
        );
    }
    spec.noise().apply(&mut img.data, &mut rng_for(seed, 1));
    img
}

/// One frame of a paper set: grid_x * grid_y stars of flux F with random phases (positions from
/// the seed only, so frames that differ only in noise or flux share their stars).
pub fn frame(spec: &PaperFrameSpec, seed: u64) -> Result<(Image, Vec<TruthStar>), Error> {
    spec.check()?;
    let field = spec.profile.build()?;
    let n = spec.grid_x * spec.grid_y;
    let stars: Vec<TruthStar> =
        grid_positions(spec.width, spec.height, spec.grid_x, spec.grid_y, n, seed)
            .into_iter()
            .enumerate()
            .map(|(i, (x, y))| TruthStar {
                id: i as u32,
                x,
                y,
                flux: spec.flux,
                profile_id: spec.profile_id,
            })
            .collect();
    Ok((render(spec, field.as_ref(), &stars, seed), stars))
}

/// The sampling frame for ePSF construction: 15 * ovs stars on a grid, peaks log-uniform in
/// [2000, 50000] (F = peak / psi_max), same profile and noise as `spec` (whose flux is unused).
pub fn sampling_frame(
    spec: &PaperFrameSpec,
    ovs: usize,
    seed: u64,
) -> Result<(Image, Vec<TruthStar>), Error> {
    sampling_frame_of(spec, 15 * ovs.max(1), seed)
}

/// A sampling frame of `n` stars (how many an ePSF needs: docs/experiments.md).
pub fn sampling_frame_of(
    spec: &PaperFrameSpec,
    n: usize,
    seed: u64,
) -> Result<(Image, Vec<TruthStar>), Error> {
    spec.check()?;
    let field = spec.profile.build()?;
    let pmax = psi_max(central_psf(field.as_ref(), spec.width, spec.height).as_ref());
    let n = n.max(1);
    let gx = (n as f64).sqrt().ceil() as usize;
    let gy = n.div_ceil(gx);
    let mut rng = rng_for(seed, 2);
    let stars: Vec<TruthStar> = grid_positions(spec.width, spec.height, gx, gy, n, seed)
        .into_iter()
        .enumerate()
        .map(|(i, (x, y))| {
            let peak = (uniform(&mut rng, 2000f64.ln(), 50000f64.ln())).exp();
            TruthStar {
                id: i as u32,
                x,
                y,
                flux: peak / pmax,
                profile_id: spec.profile_id,
            }
        })
        .collect();
    Ok((render(spec, field.as_ref(), &stars, seed), stars))
}

/// One level of the flux ladder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Level {
    pub k: usize,
    /// P_k = 60000 * 10^(-0.2 k) (ADU).
    pub peak: f64,
    /// F = P_k / psi_max (ADU).
    pub flux: f64,
    /// S/N in the R_f aperture.
    pub snr: f64,
}

/// The flux ladder P_k = 60000 * 10^(-0.2 k) with F = P_k / psi_max, kept while the S/N in the
/// aperture of radius R_f (pixels within R_f of a phase-0 star) is >= 5. S/N reading of
/// docs/method/simulation.md#stopping-rule: N_star = F * (sum of psi inside R_f), n_B infinite, sigma_B as the read
/// noise, no sky. Returns the kept levels and the first k that fails.
pub fn ladder(psf: &dyn Epsf, r_f_px: f64, sigma_b: f64) -> (Vec<Level>, usize) {
    let pmax = psi_max(psf);
    let frac = disc_sum(psf, r_f_px);
    let terms = SnrTerms {
        n_pix: disc_sum_with(r_f_px, |_, _| 1.0),
        n_b: f64::INFINITY,
        sky_e: 0.0,
        dark_e: 0.0,
        read_e: sigma_b,
        gain: 1.0,
        sigma_f_adu: 0.0,
    };
    let mut out = Vec::new();
    for k in 0..1000 {
        let peak = 60000.0 * 10f64.powf(-0.2 * k as f64);
        let flux = peak / pmax;
        let snr = merline_howell_snr(flux * frac, &terms);
        if snr < 5.0 {
            return (out, k);
        }
        out.push(Level { k, peak, flux, snr });
    }
    (out, 1000)
}

#[cfg(test)]
mod tests {
    use super::super::profile::{Moffat, PixelGaussian, paper_set2};
    use super::*;

    #[test]
    fn set1_ladder_stops_at_24_19_14() {
        // docs/method/simulation.md#stopping-rule (ref. calc.): R_f = 2.5 sigma = 7.5 px, 177 pixels.
        let g = PixelGaussian::new(3.0);
        for (sb, stop) in [(1.0, 24), (10.0, 19), (100.0, 14)] {
            let (levels, k) = ladder(&g, 7.5, sb);
            assert_eq!(k, stop, "sigma_B {sb}");
            assert_eq!(levels.len(), stop);
            assert!((levels[0].peak - 60000.0).abs() < 1e-9);
            // F_top = 60000 / psi_max = 3.4244e6 for the sigma = 3 Gaussian.
            assert!((levels[0].flux / 3.4244e6 - 1.0).abs() < 1e-4);
        }
    }

    #[test]
    fn frame_has_grid_stars_with_phases_and_known_sums() {
        let spec = PaperFrameSpec {
            width: 300,
            height: 300,
            grid_x: 5,
            grid_y: 5,
            flux: 1e5,
            noise_free: true,
            profile: ProfileSpec::Gaussian { sigma: 3.0 },
            ..Default::default()
        };
        let (img, truth) = frame(&spec, 11).unwrap();
        assert_eq!(truth.len(), 25);
        // Noise-free: each star's pixel sum above the pedestal equals F to 1e-6 relative and its
        // first moment equals the truth to 1e-4 px (symmetric profile, cells of 60 px).
        for t in &truth {
            let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for j in (t.y as i64 - 28)..=(t.y as i64 + 28) {
                for i in (t.x as i64 - 28)..=(t.x as i64 + 28) {
                    let v = img.get(i as usize, j as usize) - 1000.0;
                    s += v;
                    sx += v * i as f64;
                    sy += v * j as f64;
                }
            }
            assert!((s / t.flux - 1.0).abs() < 1e-6, "{s}");
            assert!((sx / s - t.x).abs() < 1e-4 && (sy / s - t.y).abs() < 1e-4);
        }
        // Phases cover [-1/2, 1/2); cell centres at (a + 1/2) * 60 - 1/2.
        for (i, t) in truth.iter().enumerate() {
            let cx = ((i % 5) as f64 + 0.5) * 60.0 - 0.5;
            assert!((t.x - cx).abs() <= 0.5);
        }
        // Same seed, noisy: same positions.
        let (_, t2) = frame(
            &PaperFrameSpec {
                noise_free: false,
                sigma_b: 10.0,
                ..spec.clone()
            },
            11,
        )
        .unwrap();
        assert_eq!(truth, t2);
    }

    #[test]
    fn truncated_moffat_frame_pixels_are_f_psi() {
        let spec = PaperFrameSpec {
            width: 120,
            height: 120,
            grid_x: 2,
            grid_y: 1,
            flux: 1e6,
            noise_free: true,
            profile: ProfileSpec::Moffat(paper_set2(2.0)),
            ..Default::default()
        };
        let (img, truth) = frame(&spec, 3).unwrap();
        // Rendered pixels are exactly F psi within R_s.
        let m = Moffat::new(paper_set2(2.0));
        let t = truth[0];
        let (i, j) = (t.x.round() as usize + 3, t.y.round() as usize - 2);
        let want = 1e6 * m.value(i as f64 - t.x, j as f64 - t.y) + 1000.0;
        assert!((img.get(i, j) - want).abs() < 1e-9);
    }

    #[test]
    fn sampling_frame_peaks_are_log_uniform_in_range() {
        let spec = PaperFrameSpec {
            width: 400,
            height: 400,
            ..Default::default()
        };
        let (_, truth) = sampling_frame(&spec, 4, 5).unwrap();
        assert_eq!(truth.len(), 60);
        let pmax = psi_max(&PixelGaussian::new(3.0));
        assert!(
            truth
                .iter()
                .all(|t| (2000.0..=50000.0).contains(&(t.flux * pmax)))
        );
        let distinct: std::collections::BTreeSet<u64> =
            truth.iter().map(|t| t.flux.to_bits()).collect();
        assert_eq!(distinct.len(), 60);
    }
}
