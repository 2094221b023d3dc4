//! The `simulate` stage's parameters: a preset name plus optional overrides of its values.

use std::path::PathBuf;

use super::Error;
use super::night::NightConfig;
use super::night::sky::ClusterSpec;
use super::paper::SkyNoise;
use super::paper_run::PaperConfig;
use super::profile::paper_set2;
use super::spec::ProfileSpec;
use crate::params_check::{positive_finite, require};

/// Preset names (docs/pipeline-format.md#stage-simulate).
pub const PRESETS: [&str; 7] = [
    "ynao-1m-m35",
    "ynao-2.4m-ngc1664",
    "paper-set-1",
    "paper-set-2",
    "paper-set-3",
    "paper-set-4",
    "paper-set-5",
];

/// `[[stage]] stage = "simulate"`: `preset` plus any preset value overridden by a key of the
/// same name. Keys that only apply to nights are rejected for paper presets and vice versa.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub preset: String,
    // Both kinds.
    pub seed: Option<u64>,
    pub width: Option<usize>,
    pub height: Option<usize>,
    pub quantise: Option<bool>,
    /// Night: [min, max] (one value: fixed). Paper set 2: the list of FWHMs.
    pub fwhm_px: Option<Vec<f64>>,
    // Nights.
    pub frames: Option<usize>,
    pub object: Option<String>,
    pub telescop: Option<String>,
    pub observatory: Option<String>,
    pub scale_arcsec_per_px: Option<f64>,
    pub rotation_deg: Option<f64>,
    pub parity: Option<f64>,
    pub distortion_px: Option<f64>,
    pub ra_deg: Option<f64>,
    pub dec_deg: Option<f64>,
    pub dither_arcsec: Option<f64>,
    pub pointing_error_arcsec: Option<f64>,
    pub header_wcs: Option<bool>,
    pub date: Option<String>,
    pub exptime_s: Option<f64>,
    pub cadence_s: Option<f64>,
    pub beta: Option<Vec<f64>>,
    pub ellipticity_max: Option<f64>,
    pub psf_variation: Option<f64>,
    pub sky_adu: Option<f64>,
    /// Sets sky_adu so that the sky's std is this: sky = G (std^2 - (RN/G)^2).
    pub background_std_adu: Option<f64>,
    pub bias_adu: Option<f64>,
    pub gain: Option<f64>,
    pub read_noise_e: Option<f64>,
    pub saturation_adu: Option<f64>,
    pub zeropoint_g: Option<f64>,
    pub transparency_rms: Option<f64>,
    pub image_motion_mas: Option<f64>,
    pub image_motion_corr_arcsec: Option<f64>,
    pub image_motion_modes: Option<usize>,
    pub cosmic_rays: Option<usize>,
    pub hot_pixels: Option<usize>,
    pub catalog: Option<PathBuf>,
    pub n_stars: Option<usize>,
    pub member_fraction: Option<f64>,
    pub cluster_radius_arcmin: Option<f64>,
    pub cluster_pm_mas_yr: Option<[f64; 2]>,
    pub g_range: Option<[f64; 2]>,
    pub catalog_ref_epoch: Option<f64>,
    pub render_floor_adu: Option<f64>,
    // Paper sets.
    pub sigma_b: Option<Vec<f64>>,
    pub grid: Option<[usize; 2]>,
    pub pedestal_adu: Option<f64>,
    pub sky_noise: Option<SkyNoise>,
    pub noise_free: Option<bool>,
    pub clip_65535: Option<bool>,
    pub frames_per_level: Option<usize>,
    pub r_f_sigma: Option<f64>,
    pub levels: Option<Vec<usize>>,
    pub sampling_frames: Option<bool>,
    pub ovs: Option<usize>,
    /// Any generating profile (compact string), replacing the set's.
    pub profile: Option<String>,
}

/// A resolved simulation.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Resolved {
    Night(Box<NightConfig>),
    Paper(Box<PaperConfig>),
}

/// Copies every override that is given onto the field of the same name.
macro_rules! set {
    ($from:expr => $to:expr; $($f:ident),* $(,)?) => {
        $( if let Some(v) = &$from.$f { $to.$f = v.clone(); } )*
    };
}

/// `(key, given)` for each named override, for `Params::reject`.
macro_rules! given {
    ($from:expr; $($f:ident),* $(,)?) => { [$((stringify!($f), $from.$f.is_some())),*] };
}

fn range(key: &str, v: &[f64]) -> Result<[f64; 2], Error> {
    match v {
        [a] => Ok([*a, *a]),
        [a, b] if a <= b => Ok([*a, *b]),
        _ => Err(Error::Param {
            key: key.into(),
            msg: format!("{v:?}: give [min, max] or one value"),
        }),
    }
}

/// The night presets' values.
pub fn night_preset(name: &str) -> Option<NightConfig> {
    match name {
        "ynao-1m-m35" => Some(NightConfig {
            object: "M35".into(),
            telescop: "YNAO 1-m".into(),
            observatory: "286".into(),
            frames: 54,
            seed: 1,
            width: 2048,
            height: 2048,
            scale_arcsec_per_px: 0.209,
            rotation_deg: 0.3,
            parity: -1.0,
            distortion_px: 0.5,
            ra_deg: 92.225,
            dec_deg: 24.333,
            dither_arcsec: 3.0,
            pointing_error_arcsec: 20.0,
            header_wcs: true,
            date: "2011-02-24T12:30:00".into(),
            // The paper's 18-30 s; the zeropoint is the 60 s one's 28.0 scaled to it.
            exptime_s: 24.0,
            cadence_s: 90.0,
            fwhm_px: [5.6, 8.2],
            beta: [2.9, 4.8],
            ellipticity_max: 0.05,
            psf_variation: 0.0,
            // std sqrt(43.5 / 1.6 + (6 / 1.6)^2) = 6.42 ADU.
            sky_adu: 43.5,
            bias_adu: 0.0,
            gain: 1.6,
            read_noise_e: 6.0,
            saturation_adu: 63000.0,
            zeropoint_g: 27.0,
            transparency_rms: 0.02,
            // First premium bin (40-50") at the paper's 7.0 mas for gauss (docs/premium.md).
            image_motion_mas: 23.0,
            image_motion_corr_arcsec: 90.0,
            image_motion_modes: 32,
            cosmic_rays: 20,
            hot_pixels: 30,
            catalog: None,
            cluster: ClusterSpec {
                n_stars: 323,
                member_fraction: 0.5,
                cluster_radius_arcmin: 8.0,
                cluster_pm_mas_yr: [2.29, -2.91],
                cluster_pm_sigma_mas_yr: 0.15,
                cluster_parallax_mas: 1.13,
                g_range: [10.0, 18.5],
                // A flat members' luminosity function: about 55 unsaturated stars under G = 14
                // per frame, 33 bins of 20 pairs for the paper's cut (docs/premium.md).
                member_lf_slope: 0.05,
                field_lf_slope: 0.3,
                source_id_base: 3_426_000_000_000_000_000,
                ..Default::default()
            },
            catalog_ref_epoch: 2015.5,
            render_floor_adu: 0.064,
            quantise: true,
        }),
        "ynao-2.4m-ngc1664" => Some(NightConfig {
            object: "NGC 1664".into(),
            telescop: "YNAO 2.4-m".into(),
            observatory: "O44".into(),
            frames: 44,
            seed: 1,
            width: 1900,
            height: 1900,
            scale_arcsec_per_px: 0.286,
            rotation_deg: -0.2,
            parity: -1.0,
            distortion_px: 1.0,
            ra_deg: 72.77,
            dec_deg: 43.68,
            dither_arcsec: 3.0,
            pointing_error_arcsec: 20.0,
            header_wcs: true,
            date: "2011-01-03T12:00:00".into(),
            exptime_s: 40.0,
            cadence_s: 70.0,
            fwhm_px: [4.3, 5.9],
            beta: [2.0, 2.5],
            ellipticity_max: 0.05,
            psf_variation: 0.05,
            // std sqrt(2588 / 1 + 8^2) = 51.5 ADU.
            sky_adu: 2588.0,
            bias_adu: 0.0,
            gain: 1.0,
            read_noise_e: 8.0,
            saturation_adu: 700000.0,
            zeropoint_g: 29.6,
            transparency_rms: 0.02,
            image_motion_mas: 20.0,
            image_motion_corr_arcsec: 90.0,
            image_motion_modes: 32,
            cosmic_rays: 20,
            hot_pixels: 30,
            catalog: None,
            cluster: ClusterSpec {
                n_stars: 945,
                member_fraction: 0.35,
                cluster_radius_arcmin: 6.0,
                cluster_pm_mas_yr: [1.66, -5.78],
                cluster_pm_sigma_mas_yr: 0.12,
                cluster_parallax_mas: 0.77,
                g_range: [11.0, 19.5],
                // As the 1-m preset: about 90 stars under G = 14, a rising curve from 20".
                member_lf_slope: 0.05,
                field_lf_slope: 0.3,
                source_id_base: 200_500_000_000_000_000,
                ..Default::default()
            },
            catalog_ref_epoch: 2015.5,
            render_floor_adu: 0.5,
            quantise: true,
        }),
        _ => None,
    }
}

impl Params {
    /// The preset with every given override applied and checked.
    pub fn resolve(&self) -> Result<Resolved, Error> {
        // Counts that size the frames, the sky and the loops (issue 15), before any preset.
        for (key, v) in [
            ("width", self.width),
            ("height", self.height),
            ("frames", self.frames),
            ("n_stars", self.n_stars),
            ("image_motion_modes", self.image_motion_modes),
            ("cosmic_rays", self.cosmic_rays),
            ("hot_pixels", self.hot_pixels),
            ("frames_per_level", self.frames_per_level),
            ("ovs", self.ovs),
        ] {
            if let Some(n) = v {
                crate::params_check::within_count("simulate", key, n)?;
            }
        }
        if let Some(n) = night_preset(&self.preset) {
            return self.resolve_night(n).map(|c| Resolved::Night(Box::new(c)));
        }
        if let Some(set) = self
            .preset
            .strip_prefix("paper-set-")
            .and_then(|s| s.parse::<u8>().ok())
            .filter(|s| (1..=5).contains(s))
        {
            return self
                .resolve_paper(set)
                .map(|c| Resolved::Paper(Box::new(c)));
        }
        Err(Error::Param {
            key: "preset".into(),
            msg: format!(
                "unknown preset '{}' (one of {})",
                self.preset,
                PRESETS.join(", ")
            ),
        })
    }

    fn reject(&self, names: &[(&str, bool)]) -> Result<(), Error> {
        match names.iter().find(|n| n.1) {
            Some((k, _)) => Err(Error::Param {
                key: (*k).into(),
                msg: format!("does not apply to preset '{}'", self.preset),
            }),
            None => Ok(()),
        }
    }

    fn resolve_night(&self, mut c: NightConfig) -> Result<NightConfig, Error> {
        self.reject(&given!(self;
            sigma_b, grid, pedestal_adu, sky_noise, noise_free, clip_65535, frames_per_level,
            r_f_sigma, levels, sampling_frames, ovs, profile
        ))?;
        set!(self => c;
            seed, width, height, quantise, frames, object, telescop, observatory,
            scale_arcsec_per_px, rotation_deg, parity, distortion_px, ra_deg, dec_deg,
            dither_arcsec, pointing_error_arcsec, header_wcs, date, exptime_s, cadence_s, ellipticity_max,
            psf_variation, sky_adu, bias_adu, gain, read_noise_e, saturation_adu, zeropoint_g,
            transparency_rms, image_motion_mas, image_motion_corr_arcsec, image_motion_modes,
            cosmic_rays, hot_pixels, catalog_ref_epoch, render_floor_adu
        );
        if let Some(v) = &self.fwhm_px {
            c.fwhm_px = range("fwhm_px", v)?;
        }
        if let Some(v) = &self.beta {
            c.beta = range("beta", v)?;
        }
        if self.catalog.is_some() {
            c.catalog = self.catalog.clone();
        }
        set!(self => c.cluster;
            n_stars, member_fraction, cluster_radius_arcmin, cluster_pm_mas_yr, g_range
        );
        if let Some(std) = self.background_std_adu {
            if self.sky_adu.is_some() {
                return Err(Error::Param {
                    key: "background_std_adu".into(),
                    msg: "give sky_adu or background_std_adu, not both".into(),
                });
            }
            let rn = c.read_noise_e / c.gain;
            let sky = c.gain * (std * std - rn * rn);
            if !sky.is_finite() || sky < 0.0 {
                return Err(Error::Param {
                    key: "background_std_adu".into(),
                    msg: format!("{std} is below the read noise {rn} ADU"),
                });
            }
            c.sky_adu = sky;
        }
        if self.render_floor_adu.is_none()
            && (self.sky_adu.is_some()
                || self.background_std_adu.is_some()
                || self.gain.is_some()
                || self.read_noise_e.is_some())
        {
            // Keep the floor at 1 % of the sky noise.
            let rn = c.read_noise_e / c.gain;
            c.render_floor_adu = 0.01 * (c.sky_adu / c.gain + rn * rn).sqrt();
        }
        if !(0.0..=1.0).contains(&c.cluster.member_fraction) {
            return Err(Error::Param {
                key: "member_fraction".into(),
                msg: "must be in [0, 1]".into(),
            });
        }
        let g = c.cluster.g_range;
        if !(g[0].is_finite() && g[1] >= g[0]) {
            return Err(Error::Param {
                key: "g_range".into(),
                msg: format!("{g:?} is not a range"),
            });
        }
        c.check()?;
        Ok(c)
    }

    fn resolve_paper(&self, set: u8) -> Result<PaperConfig, Error> {
        self.reject(&given!(self;
            frames, object, telescop, observatory, scale_arcsec_per_px, rotation_deg, parity,
            distortion_px, ra_deg, dec_deg, dither_arcsec, pointing_error_arcsec, header_wcs, date,
            exptime_s, cadence_s, beta, ellipticity_max, psf_variation, sky_adu,
            background_std_adu, bias_adu, gain, read_noise_e, saturation_adu, zeropoint_g,
            transparency_rms, image_motion_mas, image_motion_corr_arcsec, image_motion_modes,
            cosmic_rays, hot_pixels, catalog, n_stars, member_fraction, cluster_radius_arcmin,
            cluster_pm_mas_yr, g_range, catalog_ref_epoch, render_floor_adu
        ))?;
        let width = self.width.unwrap_or(2048);
        let height = self.height.unwrap_or(2048);
        let mut c = PaperConfig::preset(set, width, height)?;
        set!(self => c;
            seed, quantise, sigma_b, grid, pedestal_adu, sky_noise, noise_free, clip_65535,
            frames_per_level, r_f_sigma, sampling_frames
        );
        if self.levels.is_some() {
            c.levels = self.levels.clone();
        }
        if self.ovs.is_some() {
            c.ovs = self.ovs;
        }
        if let Some(f) = &self.fwhm_px {
            if set != 2 {
                return Err(Error::Param {
                    key: "fwhm_px".into(),
                    msg: "only set 2 takes a list of FWHMs (use `profile` otherwise)".into(),
                });
            }
            c.profiles = f
                .iter()
                .map(|&w| ProfileSpec::Moffat(paper_set2(w)))
                .collect();
        }
        if let Some(p) = &self.profile {
            c.profiles = vec![p.parse()?];
        }
        require(width >= 8 && height >= 8, "width", "frame too small")?;
        require(
            c.grid[0] > 0 && c.grid[1] > 0,
            "grid",
            "must be at least [1, 1]",
        )?;
        require(
            !c.sigma_b.is_empty() && c.sigma_b.iter().all(|s| s.is_finite() && *s >= 0.0),
            "sigma_b",
            "needs one or more values >= 0",
        )?;
        require(!c.profiles.is_empty(), "fwhm_px", "no profile left")?;
        positive_finite("r_f_sigma", c.r_f_sigma, "must be > 0")?;
        for p in &c.profiles {
            p.build()?;
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Params, toml::de::Error> {
        toml::from_str(s)
    }

    #[test]
    fn presets_resolve_with_their_values() {
        let Resolved::Night(n) = parse("preset = \"ynao-1m-m35\"")
            .unwrap()
            .resolve()
            .unwrap()
        else {
            panic!("night expected")
        };
        assert_eq!((n.frames, n.width, n.height), (54, 2048, 2048));
        assert_eq!(n.fwhm_px, [5.6, 8.2]);
        let std = (n.sky_adu / n.gain + (n.read_noise_e / n.gain).powi(2)).sqrt();
        assert!((std - 6.4).abs() < 0.05, "{std}");
        let Resolved::Night(n) = parse("preset = \"ynao-2.4m-ngc1664\"")
            .unwrap()
            .resolve()
            .unwrap()
        else {
            panic!("night expected")
        };
        let std = (n.sky_adu / n.gain + (n.read_noise_e / n.gain).powi(2)).sqrt();
        assert!((std - 51.5).abs() < 0.05, "{std}");
        assert_eq!((n.frames, n.width, n.cluster.n_stars), (44, 1900, 945));
        for set in 1..=5 {
            let p = parse(&format!(
                "preset = \"paper-set-{set}\"\nwidth = 256\nheight = 256"
            ))
            .unwrap();
            let Resolved::Paper(c) = p.resolve().unwrap() else {
                panic!("paper expected")
            };
            assert_eq!(c.set, set);
            assert_eq!(c.grid, if set == 5 { [20, 18] } else { [15, 15] });
        }
    }

    #[test]
    fn sizes_outside_their_ranges_are_refused_naming_the_key() {
        for (text, key) in [
            ("preset = \"ynao-1m-m35\"\nwidth = 1000000", "width"),
            (
                "preset = \"paper-set-1\"\nheight = 18446744073709551615",
                "height",
            ),
            ("preset = \"ynao-1m-m35\"\nframes = 1000000000", "frames"),
            ("preset = \"paper-set-5\"\novs = 1000", "ovs"),
        ] {
            let e = parse(text).unwrap().resolve().unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("must lie in"), "{text}: {e}");
        }
    }

    #[test]
    fn overrides_apply_and_misfits_are_errors() {
        let p = parse(
            "preset = \"ynao-1m-m35\"\nframes = 3\nseed = 9\nfwhm_px = [3.0, 4.0]\n\
             background_std_adu = 10.0\nn_stars = 50",
        )
        .unwrap();
        let Resolved::Night(n) = p.resolve().unwrap() else {
            panic!()
        };
        assert_eq!(
            (n.frames, n.seed, n.fwhm_px, n.cluster.n_stars),
            (3, 9, [3.0, 4.0], 50)
        );
        let std = (n.sky_adu / n.gain + (n.read_noise_e / n.gain).powi(2)).sqrt();
        assert!((std - 10.0).abs() < 1e-12);
        assert!(parse("preset = \"ynao-1m-m35\"\nframez = 3").is_err());
        let e = parse("preset = \"ynao-1m-m35\"\nsigma_b = [1.0]")
            .unwrap()
            .resolve()
            .unwrap_err();
        assert!(e.to_string().contains("sigma_b"), "{e}");
        let e = parse("preset = \"paper-set-1\"\nframes = 3")
            .unwrap()
            .resolve()
            .unwrap_err();
        assert!(e.to_string().contains("frames"), "{e}");
        assert!(parse("preset = \"nope\"").unwrap().resolve().is_err());
        assert!(
            parse("preset = \"ynao-1m-m35\"\nfwhm_px = [5.0, 4.0]")
                .unwrap()
                .resolve()
                .is_err()
        );
        let p = parse("preset = \"paper-set-2\"\nfwhm_px = [3.0]\nsigma_b = [1.0]").unwrap();
        let Resolved::Paper(c) = p.resolve().unwrap() else {
            panic!()
        };
        assert_eq!(c.profiles, vec![ProfileSpec::Moffat(paper_set2(3.0))]);
    }
}
