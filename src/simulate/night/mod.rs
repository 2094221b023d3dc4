//! A synthetic observing night: N frames of a cluster field through a telescope model, with
//! per-frame pointing, seeing, sky, noise, image motion, cosmic rays and hot pixels.

pub mod sky;
pub mod telescope;
pub mod time;

use std::path::PathBuf;
use std::sync::Arc;

use crate::catalog;
use crate::image::{Card, Image};
use crate::params_check::{positive_finite, require};
use crate::simulate::Error;
use crate::simulate::noise::{PixelNoise, normal, rng_for, uniform};
use crate::simulate::output::TruthRow;
use crate::simulate::profile::MoffatShape;
use crate::simulate::render::{Placed, add_star};
use crate::simulate::spec::ProfileSpec;
use sky::{ClusterSpec, SkyStar};
use telescope::{ImageMotion, Telescope};

/// Every value of a night, resolved (a preset plus overrides).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NightConfig {
    /// FITS OBJECT; also the stem of the frame file names.
    pub object: String,
    pub telescop: String,
    /// IAU observatory code (OBSERVAT).
    pub observatory: String,
    pub frames: usize,
    pub seed: u64,
    pub width: usize,
    pub height: usize,
    pub scale_arcsec_per_px: f64,
    pub rotation_deg: f64,
    /// -1: north up, east left at rotation 0; +1 mirrored.
    pub parity: f64,
    /// Field distortion at the detector corner (px).
    pub distortion_px: f64,
    /// Field centre (deg).
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// Per-frame pointing offsets, rms per axis (arcsec).
    pub dither_arcsec: f64,
    /// Error of the RA/DEC written in the header, rms per axis (arcsec).
    pub pointing_error_arcsec: f64,
    /// Write the TAN WCS an observatory would: the nominal scale, rotation and parity, centred
    /// on the header pointing (so with its error), no distortion.
    #[serde(default = "yes")]
    pub header_wcs: bool,
    /// Start of the first exposure (UTC, ISO).
    pub date: String,
    pub exptime_s: f64,
    /// Start-to-start interval of the frames (s).
    pub cadence_s: f64,
    /// Per-frame FWHM (px), uniform in this range.
    pub fwhm_px: [f64; 2],
    /// Per-frame Moffat beta, uniform in this range.
    pub beta: [f64; 2],
    /// Per-frame ellipticity, uniform in [0, this], position angle uniform.
    pub ellipticity_max: f64,
    /// Variation across the detector: the FWHM grows by this fraction and the ellipticity by
    /// this amount at the corners (a 3 x 3 Moffat shape field, interpolated per star); 0 gives
    /// one profile per frame.
    pub psf_variation: f64,
    /// Sky level (ADU).
    pub sky_adu: f64,
    /// Noiseless bias level (ADU).
    pub bias_adu: f64,
    /// e-/ADU.
    pub gain: f64,
    /// e- rms.
    pub read_noise_e: f64,
    /// Pixels are clipped here (ADU, bias included).
    pub saturation_adu: f64,
    /// G magnitude giving 1 ADU total in one exposure.
    pub zeropoint_g: f64,
    /// Frame-to-frame transparency variation, relative rms.
    pub transparency_rms: f64,
    /// Image motion: rms displacement per axis (mas), correlation length (arcsec), modes.
    pub image_motion_mas: f64,
    pub image_motion_corr_arcsec: f64,
    pub image_motion_modes: usize,
    /// Cosmic-ray hits per frame.
    pub cosmic_rays: usize,
    /// Hot pixels (the same on every frame).
    pub hot_pixels: usize,
    /// Gaia-format catalogue to simulate instead of a generated cluster.
    pub catalog: Option<PathBuf>,
    pub cluster: ClusterSpec,
    /// Reference epoch of the generated catalogue (Julian year; DR2 2015.5).
    pub catalog_ref_epoch: f64,
    /// Star pixels adding less than this (ADU) are not rendered (far below the noise).
    pub render_floor_adu: f64,
    /// Round pixel values to whole ADU.
    pub quantise: bool,
}

impl NightConfig {
    pub fn telescope(&self) -> Telescope {
        Telescope {
            width: self.width,
            height: self.height,
            scale_arcsec_per_px: self.scale_arcsec_per_px,
            rotation_deg: self.rotation_deg,
            parity: self.parity,
            distortion_px: self.distortion_px,
        }
    }

    /// File name of frame k (0-based).
    pub fn frame_name(&self, k: usize) -> String {
        let stem: String = self
            .object
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() {
                    c.to_ascii_lowercase()
                } else {
                    '_'
                }
            })
            .collect();
        format!("{stem}_{:03}.fits", k + 1)
    }

    pub fn check(&self) -> Result<(), Error> {
        require(self.frames > 0, "frames", "must be at least 1")?;
        require(
            self.width >= 8 && self.height >= 8,
            "width",
            format!("{}x{} too small", self.width, self.height),
        )?;
        positive_finite(
            "scale_arcsec_per_px",
            self.scale_arcsec_per_px,
            "must be > 0",
        )?;
        let [fwhm_lo, fwhm_hi] = self.fwhm_px;
        require(
            fwhm_lo > 0.0 && fwhm_lo.is_finite() && fwhm_hi >= fwhm_lo,
            "fwhm_px",
            format!("{:?} is not a range > 0", self.fwhm_px),
        )?;
        require(
            self.beta[0] > 1.0 && self.beta[1] >= self.beta[0],
            "beta",
            format!("{:?} is not a range > 1", self.beta),
        )?;
        require(
            (0.0..0.9).contains(&self.ellipticity_max),
            "ellipticity_max",
            "must be in [0, 0.9)",
        )?;
        require(
            (0.0..1.0).contains(&self.psf_variation),
            "psf_variation",
            "must be in [0, 1)",
        )?;
        positive_finite("gain", self.gain, "must be > 0")?;
        require(
            self.sky_adu >= 0.0 && self.read_noise_e >= 0.0,
            "sky_adu",
            "sky and read noise must be >= 0",
        )?;
        positive_finite("saturation_adu", self.saturation_adu, "must be > 0")?;
        require(self.parity.abs() == 1.0, "parity", "must be -1 or +1")?;
        require(
            time::parse_utc(&self.date).is_some(),
            "date",
            format!("'{}' is not YYYY-MM-DDThh:mm:ss", self.date),
        )?;
        require(
            self.exptime_s >= 0.0 && self.cadence_s >= 0.0,
            "exptime_s",
            "times must be >= 0",
        )?;
        require(
            self.dec_deg.abs() <= 90.0 && self.ra_deg.is_finite(),
            "dec_deg",
            "pointing out of range",
        )?;
        Ok(())
    }
}

/// The random choices of one frame (drawn in frame order from the seed's setup stream).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSetup {
    pub fwhm_px: f64,
    pub beta: f64,
    pub e: f64,
    pub pa_deg: f64,
    /// Pointing offset of the true frame centre (arcsec, xi and eta).
    pub dither_arcsec: (f64, f64),
    /// Error of the header pointing (arcsec, xi and eta).
    pub pointing_error_arcsec: (f64, f64),
    pub transparency: f64,
}

fn yes() -> bool {
    true
}

/// Everything the frames of a night share.
pub struct Night {
    pub config: NightConfig,
    pub sky: Vec<SkyStar>,
    pub ref_epoch: f64,
    pub setups: Vec<FrameSetup>,
    /// (column, row, ADU added).
    pub hot: Vec<(usize, usize, f64)>,
}

/// One simulated frame before it is written.
pub struct NightFrame {
    pub name: String,
    pub image: Image,
    pub cards: Vec<Card>,
    pub truth: Vec<TruthRow>,
    pub profile: ProfileSpec,
}

impl Night {
    /// Builds the sky (generated or read), the per-frame setups and the hot pixels.
    pub fn new(config: &NightConfig) -> Result<Night, Error> {
        config.check()?;
        let c = config;
        let (sky, ref_epoch) = match &c.catalog {
            Some(path) => sky::read(path)?,
            None => {
                let hw = c.width as f64 * c.scale_arcsec_per_px / 2.0;
                let hh = c.height as f64 * c.scale_arcsec_per_px / 2.0;
                let margin = 60.0 + 4.0 * c.dither_arcsec + 0.05 * hw.max(hh);
                let stars = sky::generate(
                    &c.cluster,
                    c.ra_deg,
                    c.dec_deg,
                    hw,
                    hh,
                    margin,
                    &mut rng_for(c.seed, 0),
                );
                (stars, c.catalog_ref_epoch)
            }
        };
        let mut rng = rng_for(c.seed, 1);
        let setups = (0..c.frames)
            .map(|_| FrameSetup {
                fwhm_px: uniform(&mut rng, c.fwhm_px[0], c.fwhm_px[1]),
                beta: uniform(&mut rng, c.beta[0], c.beta[1]),
                e: uniform(&mut rng, 0.0, c.ellipticity_max),
                pa_deg: uniform(&mut rng, 0.0, 180.0),
                dither_arcsec: (
                    c.dither_arcsec * normal(&mut rng),
                    c.dither_arcsec * normal(&mut rng),
                ),
                pointing_error_arcsec: (
                    c.pointing_error_arcsec * normal(&mut rng),
                    c.pointing_error_arcsec * normal(&mut rng),
                ),
                transparency: (1.0 + c.transparency_rms * normal(&mut rng)).max(0.1),
            })
            .collect();
        let mut rng = rng_for(c.seed, 2);
        let hot = (0..c.hot_pixels)
            .map(|_| {
                let i = (uniform(&mut rng, 0.0, c.width as f64) as usize).min(c.width - 1);
                let j = (uniform(&mut rng, 0.0, c.height as f64) as usize).min(c.height - 1);
                let v = (uniform(&mut rng, 500f64.ln(), 20000f64.ln())).exp();
                (i, j, v)
            })
            .collect();
        Ok(Night {
            config: c.clone(),
            sky,
            ref_epoch,
            setups,
            hot,
        })
    }

    /// The generating profile of frame k.
    pub fn profile(&self, k: usize) -> ProfileSpec {
        let s = &self.setups[k];
        let c = &self.config;
        let base = MoffatShape::from_fwhm(s.fwhm_px, s.beta).elliptical(s.e, s.pa_deg);
        if c.psf_variation <= 0.0 {
            return ProfileSpec::Moffat(base);
        }
        let mut shapes = Vec::with_capacity(9);
        for r in 0..3 {
            for q in 0..3 {
                let (u, v) = (q as f64 - 1.0, r as f64 - 1.0);
                let rho2 = (u * u + v * v) / 2.0;
                shapes.push(
                    MoffatShape::from_fwhm(s.fwhm_px * (1.0 + c.psf_variation * rho2), s.beta)
                        .elliptical((s.e + c.psf_variation * rho2.sqrt()).min(0.5), s.pa_deg),
                );
            }
        }
        ProfileSpec::ShapeField {
            width: c.width,
            height: c.height,
            nx: 3,
            ny: 3,
            shapes,
        }
    }

    /// Start time and mid-exposure Julian epoch (TT) of frame k.
    pub fn times(&self, k: usize) -> (chrono::NaiveDateTime, f64) {
        let c = &self.config;
        // `check` has parsed the date already.
        let t0 = time::parse_utc(&c.date).unwrap_or_default();
        let start = time::add_seconds(t0, k as f64 * c.cadence_s);
        let mid = time::add_seconds(start, c.exptime_s / 2.0);
        (start, time::julian_epoch_tt(mid))
    }

    /// True frame centre (deg) of frame k.
    pub fn pointing(&self, k: usize) -> (f64, f64) {
        let c = &self.config;
        let rad = std::f64::consts::PI / (180.0 * 3600.0);
        let (dx, dy) = self.setups[k].dither_arcsec;
        let (a, d) = catalog::projection::deproject(
            dx * rad,
            dy * rad,
            c.ra_deg.to_radians(),
            c.dec_deg.to_radians(),
        );
        (a.to_degrees(), d.to_degrees())
    }

    /// Renders frame k; depends only on the night and k (its own noise stream).
    pub fn frame(&self, k: usize) -> Result<NightFrame, Error> {
        let c = &self.config;
        if k >= self.setups.len() {
            return Err(Error::Param {
                key: "frames".into(),
                msg: format!("frame {k} asked of a night of {} frames", self.setups.len()),
            });
        }
        let mut rng = rng_for(c.seed, 1000 + k as u64);
        let spec = self.profile(k);
        // The image-motion field draws from the frame's stream before the pixel noise does.
        let motion = ImageMotion::new(
            c.image_motion_mas,
            c.image_motion_corr_arcsec,
            c.image_motion_modes,
            c.scale_arcsec_per_px,
            &mut rng,
        );
        let name = c.frame_name(k);
        let (mut lambda, truth) = self.render_stars(k, &spec, &motion, &name)?;
        self.add_detector(&mut lambda, &mut rng);
        let image = Image {
            width: c.width,
            height: c.height,
            data: lambda,
            mask: Vec::new(),
        };
        Ok(NightFrame {
            name,
            image,
            cards: self.header_cards(k, &spec),
            truth,
            profile: spec,
        })
    }

    /// The expected counts of every star of the sky that reaches frame k, and the truth rows of
    /// those whose centre falls on it.
    fn render_stars(
        &self,
        k: usize,
        spec: &ProfileSpec,
        motion: &ImageMotion,
        name: &str,
    ) -> Result<(Vec<f64>, Vec<TruthRow>), Error> {
        let c = &self.config;
        let field = spec.build()?;
        let tel = c.telescope();
        let (_, jyear) = self.times(k);
        let (ra_c, dec_c) = self.pointing(k);
        let (a0, d0) = (ra_c.to_radians(), dec_c.to_radians());
        let (w, h) = (c.width, c.height);
        // Stars off the frame whose wings reach it are rendered too.
        let margin = (0..9)
            .map(|q| {
                let (u, v) = ((q % 3) as f64 / 2.0, (q / 3) as f64 / 2.0);
                field
                    .at(u * (w as f64 - 1.0), v * (h as f64 - 1.0))
                    .support_radius()
            })
            .fold(0.0, f64::max)
            + 1.0;
        let mut lambda = vec![0.0; w * h];
        let mut truth = Vec::new();
        // Stars are rendered in catalogue order; a psf is built per star only for a field.
        let constant: Option<Arc<dyn crate::psf::Epsf>> = match spec {
            ProfileSpec::Fiducial { .. } | ProfileSpec::ShapeField { .. } => None,
            _ => Some(spec.build_epsf()?),
        };
        let transparency = self.setups[k].transparency;
        for s in &self.sky {
            let (ra, dec) = catalog::propagate::propagate(
                s.ra_deg,
                s.dec_deg,
                s.pmra,
                s.pmdec,
                jyear - self.ref_epoch,
            );
            let Some((xi, eta)) =
                catalog::projection::project(ra.to_radians(), dec.to_radians(), a0, d0)
            else {
                continue;
            };
            let (x0, y0) = tel.to_pixel(xi, eta);
            if x0 < -margin || y0 < -margin || x0 > w as f64 + margin || y0 > h as f64 + margin {
                continue;
            }
            let (mx, my) = motion.offset_mas(x0, y0);
            let x = x0 + mx / (1000.0 * c.scale_arcsec_per_px);
            let y = y0 + my / (1000.0 * c.scale_arcsec_per_px);
            let flux = 10f64.powf(-0.4 * (s.g - c.zeropoint_g)) * transparency;
            let local;
            let psf: &dyn crate::psf::Epsf = match &constant {
                Some(p) => p.as_ref(),
                None => {
                    local = field.at(x, y);
                    local.as_ref()
                }
            };
            add_star(
                &mut lambda,
                w,
                h,
                &Placed { x, y, flux, psf },
                c.render_floor_adu,
            );
            if x >= -0.5 && y >= -0.5 && x < w as f64 - 0.5 && y < h as f64 - 0.5 {
                truth.push(TruthRow {
                    frame: name.to_string(),
                    source_id: s.source_id,
                    x: x + 1.0,
                    y: y + 1.0,
                    flux,
                    g: Some(s.g),
                    dx_motion_mas: mx,
                    dy_motion_mas: my,
                    profile_id: 0,
                    ra_dec_deg: Some((ra, dec)),
                });
            }
        }
        Ok((lambda, truth))
    }

    /// Sky, bias, photon and read noise, then hot pixels, cosmic rays, saturation and the ADC.
    fn add_detector(&self, lambda: &mut [f64], rng: &mut rand_pcg::Pcg64) {
        let c = &self.config;
        let noise = PixelNoise {
            pedestal_adu: c.bias_adu,
            sky_adu: c.sky_adu,
            gain: c.gain,
            read_noise_adu: c.read_noise_e / c.gain,
            poisson: true,
            clip_adu: None,
            quantise: false,
        };
        noise.apply(lambda, rng);
        for &(i, j, v) in &self.hot {
            lambda[j * c.width + i] += v;
        }
        add_cosmic_rays(lambda, c.width, c.height, c.cosmic_rays, rng);
        for p in lambda.iter_mut() {
            *p = p.min(c.saturation_adu);
            if c.quantise {
                *p = crate::simulate::noise::round_fast(*p);
            }
        }
    }

    /// The header an observatory would write (with the pointing error), and the truth the
    /// simulator keeps in SIM* keys.
    fn header_cards(&self, k: usize, spec: &ProfileSpec) -> Vec<Card> {
        let c = &self.config;
        let setup = &self.setups[k];
        let (start, jyear) = self.times(k);
        let (ra_c, dec_c) = self.pointing(k);
        let (a0, d0) = (ra_c.to_radians(), dec_c.to_radians());
        let rad = std::f64::consts::PI / (180.0 * 3600.0);
        let (ex, ey) = setup.pointing_error_arcsec;
        let (ra_h, dec_h) = catalog::projection::deproject(ex * rad, ey * rad, a0, d0);
        let mut cards = vec![
            Card::str(
                "DATE-OBS",
                &time::format_utc(start),
                "UTC start of exposure",
            ),
            Card::float("EXPTIME", c.exptime_s, "s"),
            Card::float("RA", ra_h.to_degrees(), "deg, approximate pointing"),
            Card::float("DEC", dec_h.to_degrees(), "deg, approximate pointing"),
            Card::float("EQUINOX", 2000.0, ""),
            Card::float("GAIN", c.gain, "e-/ADU"),
            Card::float("RDNOISE", c.read_noise_e, "e-"),
            Card::float("SATURATE", c.saturation_adu, "ADU"),
            Card::str("OBJECT", &c.object, ""),
            Card::str("TELESCOP", &c.telescop, ""),
            Card::str("OBSERVAT", &c.observatory, "IAU code"),
            Card::float("PIXSCALE", c.scale_arcsec_per_px, "arcsec/px, nominal"),
            Card::int("SIMSEED", c.seed as i64, "master seed of the simulation"),
            Card::int("SIMFRAME", k as i64, "frame index, 0-based"),
            Card::float("SIMFWHM", setup.fwhm_px, "px, generating FWHM"),
            Card::float("SIMBETA", setup.beta, "generating Moffat beta"),
            Card::float("SIMSKY", c.sky_adu, "ADU"),
            Card::float("SIMBIAS", c.bias_adu, "ADU"),
            Card::float("SIMRA", ra_c, "deg, true frame centre"),
            Card::float("SIMDEC", dec_c, "deg, true frame centre"),
            Card::float("SIMEPOCH", jyear, "Julian epoch TT, mid-exposure"),
        ];
        if c.header_wcs {
            // Pixel (u, v) = R(rotation) diag(parity, 1) (xi, eta) / scale about the centre
            // (telescope.rs), so (xi, eta) = scale diag(parity, 1) R(-rotation) (u, v).
            let d = c.scale_arcsec_per_px / 3600.0;
            let (sn, cs) = c.rotation_deg.to_radians().sin_cos();
            let cd = [[d * c.parity * cs, d * c.parity * sn], [-d * sn, d * cs]];
            let (cx, cy) = c.telescope().centre();
            let wcs = crate::image::Wcs::tan(
                [ra_h.to_degrees(), dec_h.to_degrees()],
                [cx + 1.0, cy + 1.0],
                cd,
            );
            cards.extend(wcs.to_cards());
        }
        for (key, val) in spec.header_cards("SIMPSF") {
            cards.push(Card::str(&key, &val, "generating profile"));
        }
        cards
    }
}

/// Cosmic-ray hits: short straight tracks of 1-6 px at a random angle, 300-5000 ADU per pixel.
fn add_cosmic_rays(buf: &mut [f64], w: usize, h: usize, n: usize, rng: &mut rand_pcg::Pcg64) {
    for _ in 0..n {
        let x = uniform(rng, 0.0, w as f64);
        let y = uniform(rng, 0.0, h as f64);
        let len = uniform(rng, 1.0, 6.0);
        let th = uniform(rng, 0.0, std::f64::consts::PI);
        let e = (uniform(rng, 300f64.ln(), 5000f64.ln())).exp();
        let steps = len.ceil() as usize;
        for s in 0..steps {
            let (i, j) = (x + s as f64 * th.cos(), y + s as f64 * th.sin());
            if i >= 0.0 && j >= 0.0 && (i as usize) < w && (j as usize) < h {
                buf[j as usize * w + i as usize] += e;
            }
        }
    }
}
