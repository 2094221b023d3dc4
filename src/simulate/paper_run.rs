//! A whole paper set: every profile x sigma_B x flux level x repeat as frames, plus one sampling
//! frame per profile and sigma_B.

use std::path::Path;

use rayon::prelude::*;

use super::Error;
use super::noise::derive_seed;
use super::output::{TruthRow, write_frame};
use super::paper::{
    PaperFrameSpec, SkyNoise, TruthStar, central_psf, frame, ladder, sampling_frame,
};
use super::profile::{SET5_COMA, paper_set2, paper_set3, paper_set4, paper_set5, psi_max};
use super::spec::{Part, ProfileSpec};
use crate::image::Card;

/// Every value of a paper-set run, resolved.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperConfig {
    /// 1..5 (docs/method/simulation.md#profiles).
    pub set: u8,
    pub seed: u64,
    pub width: usize,
    pub height: usize,
    /// Stars per row and column.
    pub grid: [usize; 2],
    /// The set's profiles (set 2 has three); the index is the truth table's profile_id.
    pub profiles: Vec<ProfileSpec>,
    pub sigma_b: Vec<f64>,
    pub pedestal_adu: f64,
    pub sky_noise: SkyNoise,
    pub noise_free: bool,
    pub quantise: bool,
    pub clip_65535: bool,
    /// Frames per flux level (docs/method/bounds.md#set-1-reference-figures pools >= 4).
    pub frames_per_level: usize,
    /// R_f of the stopping rule, in sigma_P.
    pub r_f_sigma: f64,
    /// Only these ladder levels k (None: every level the S/N rule keeps).
    pub levels: Option<Vec<usize>>,
    pub sampling_frames: bool,
    /// ePSF oversampling for the sampling frame's 15 * ovs stars (None: 4, or 6 if FWHM < 2.5).
    pub ovs: Option<usize>,
}

impl PaperConfig {
    /// The defaults of set `set` (1..5) on a frame of the given size.
    pub fn preset(set: u8, width: usize, height: usize) -> Result<PaperConfig, Error> {
        let moffats = |v: Vec<super::profile::MoffatShape>| -> Vec<ProfileSpec> {
            v.into_iter().map(ProfileSpec::Moffat).collect()
        };
        let (profiles, sigma_b, grid) = match set {
            1 => (
                vec![ProfileSpec::Gaussian { sigma: 3.0 }],
                vec![1.0, 10.0, 100.0],
                [15, 15],
            ),
            2 => (
                moffats(vec![paper_set2(2.0), paper_set2(2.5), paper_set2(5.0)]),
                vec![1.0, 10.0, 100.0],
                [15, 15],
            ),
            3 => (
                moffats(vec![paper_set3()]),
                vec![1.0, 10.0, 100.0],
                [15, 15],
            ),
            4 => (vec![set4_spec()], vec![1.0, 10.0, 100.0], [15, 15]),
            5 => (vec![set5_spec(width, height)], vec![1.0, 10.0], [20, 18]),
            _ => {
                return Err(Error::Param {
                    key: "preset".into(),
                    msg: format!("paper-set-{set} does not exist (1..5)"),
                });
            }
        };
        Ok(PaperConfig {
            set,
            seed: 1,
            width,
            height,
            grid,
            profiles,
            sigma_b,
            pedestal_adu: 1000.0,
            sky_noise: SkyNoise::Gaussian,
            noise_free: false,
            quantise: false,
            clip_65535: false,
            frames_per_level: 1,
            r_f_sigma: 2.5,
            levels: None,
            sampling_frames: true,
            ovs: None,
        })
    }

    /// sigma_P of profile `pid`: exactly 3 for set 1 (docs/method/simulation.md#profiles), else by definition.
    pub fn sigma_p(&self, pid: usize) -> Result<f64, Error> {
        match &self.profiles[pid] {
            ProfileSpec::Gaussian { sigma } if self.set == 1 => Ok(*sigma),
            p => p.sigma_p(),
        }
    }

    /// Every frame of the run: (file name, spec, seed, ladder level or None for sampling, peak).
    pub fn jobs(&self) -> Result<Vec<Job>, Error> {
        let mut jobs = Vec::new();
        for (pid, profile) in self.profiles.iter().enumerate() {
            let field = profile.build()?;
            let psf = central_psf(field.as_ref(), self.width, self.height);
            let r_f = self.r_f_sigma * self.sigma_p(pid)?;
            let ovs = self
                .ovs
                .unwrap_or(if profile.fwhm_px() < 2.5 { 6 } else { 4 });
            for &sb in &self.sigma_b {
                let base = PaperFrameSpec {
                    profile: profile.clone(),
                    profile_id: pid as u32,
                    width: self.width,
                    height: self.height,
                    grid_x: self.grid[0],
                    grid_y: self.grid[1],
                    flux: 0.0,
                    pedestal_adu: self.pedestal_adu,
                    sigma_b: sb,
                    sky_noise: self.sky_noise,
                    noise_free: self.noise_free,
                    quantise: self.quantise,
                    clip_65535: self.clip_65535,
                };
                let stem = format!("set{}_p{pid}_sb{sb}", self.set);
                let (levels, _) = ladder(psf.as_ref(), r_f, sb);
                for lv in levels {
                    if self.levels.as_ref().is_some_and(|l| !l.contains(&lv.k)) {
                        continue;
                    }
                    for rep in 0..self.frames_per_level {
                        jobs.push(Job {
                            name: format!("{stem}_k{:02}_{rep:02}.fits", lv.k),
                            spec: PaperFrameSpec {
                                flux: lv.flux,
                                ..base.clone()
                            },
                            seed: 0,
                            level: Some(lv.k),
                            peak: lv.peak,
                            ovs,
                        });
                    }
                }
                if self.sampling_frames {
                    jobs.push(Job {
                        name: format!("{stem}_sampling.fits"),
                        spec: base.clone(),
                        seed: 0,
                        level: None,
                        peak: 0.0,
                        ovs,
                    });
                }
            }
        }
        for (i, j) in jobs.iter_mut().enumerate() {
            j.seed = derive_seed(self.seed, i as u64);
        }
        Ok(jobs)
    }

    /// Writes every frame into `out_dir` (in parallel; each frame depends only on its seed) and
    /// returns the frame paths and the truth rows in job order.
    pub fn write(&self, out_dir: &Path) -> Result<(Vec<std::path::PathBuf>, Vec<TruthRow>), Error> {
        let jobs = self.jobs()?;
        let results: Vec<(std::path::PathBuf, Vec<TruthRow>)> = jobs
            .par_iter()
            .map(|job| {
                let (img, stars) = match job.level {
                    Some(_) => frame(&job.spec, job.seed)?,
                    None => sampling_frame(&job.spec, job.ovs, job.seed)?,
                };
                let path = out_dir.join(&job.name);
                write_frame(&path, &img, &self.cards(job)?)?;
                Ok((path, truth_rows(&job.name, &stars)))
            })
            .collect::<Result<_, Error>>()?;
        Ok(super::output::paths_and_rows(results))
    }

    fn cards(&self, job: &Job) -> Result<Vec<Card>, Error> {
        let s = &job.spec;
        let poisson = s.sky_noise == SkyNoise::Poisson;
        let mut cards = vec![
            Card::str("DATE-OBS", "2000-01-01T00:00:00.000", "nominal (synthetic)"),
            Card::float("EXPTIME", 1.0, "s, nominal"),
            Card::str("OBJECT", &format!("paper-set-{}", self.set), ""),
            Card::str("TELESCOP", "astroplate simulate", ""),
            Card::float("GAIN", 1.0, "e-/ADU"),
            Card::float(
                "RDNOISE",
                if poisson || s.noise_free {
                    0.0
                } else {
                    s.sigma_b
                },
                "e-: sigma_B",
            ),
            Card::float("SATURATE", if s.clip_65535 { 65535.0 } else { 1e30 }, "ADU"),
            Card::int("SIMSEED", job.seed as i64, "seed of this frame"),
            Card::int("SIMSET", self.set as i64, "paper set"),
            Card::int("SIMPID", s.profile_id as i64, "profile id"),
            Card::float(
                "SIMSIGP",
                self.sigma_p(s.profile_id as usize)?,
                "px, sigma_P",
            ),
            Card::float("PEDESTAL", s.pedestal_adu, "ADU, B0"),
            Card::float("SIGMAB", s.sigma_b, "ADU"),
            Card::str("SKYNOISE", if poisson { "poisson" } else { "gaussian" }, ""),
            Card::bool("NOISEFRE", s.noise_free, "noise-free stars"),
        ];
        match job.level {
            Some(k) => {
                cards.push(Card::int("SIMK", k as i64, "ladder level"));
                cards.push(Card::float("SIMPEAK", job.peak, "ADU, P_k"));
                cards.push(Card::float("SIMFLUX", s.flux, "ADU, F per star"));
            }
            None => cards.push(Card::int(
                "SIMOVS",
                job.ovs as i64,
                "sampling frame for ovs",
            )),
        }
        for (key, val) in s.profile.header_cards("SIMPSF") {
            cards.push(Card::str(&key, &val, "generating profile"));
        }
        Ok(cards)
    }
}

/// One frame of a paper run.
#[derive(Debug, Clone)]
pub struct Job {
    pub name: String,
    pub spec: PaperFrameSpec,
    pub seed: u64,
    /// Ladder level k; None for the sampling frame.
    pub level: Option<usize>,
    pub peak: f64,
    pub ovs: usize,
}

fn truth_rows(name: &str, stars: &[TruthStar]) -> Vec<TruthRow> {
    stars
        .iter()
        .map(|t| TruthRow {
            frame: name.to_string(),
            source_id: t.id as i64,
            x: t.x + 1.0,
            y: t.y + 1.0,
            flux: t.flux,
            g: None,
            dx_motion_mas: 0.0,
            dy_motion_mas: 0.0,
            profile_id: t.profile_id,
            ra_dec_deg: None,
        })
        .collect()
}

/// The set-4 stand-in as a spec.
pub fn set4_spec() -> ProfileSpec {
    ProfileSpec::Mixture {
        parts: paper_set4()
            .into_iter()
            .map(|(weight, dx, dy, s)| Part {
                weight,
                dx,
                dy,
                profile: ProfileSpec::Moffat(s),
            })
            .collect(),
    }
}

/// The set-5 stand-in field on a width x height frame: each fiducial's core with its coma
/// (`SET5_COMA`, docs/simulate.md), the true position at the core's centre.
pub fn set5_spec(width: usize, height: usize) -> ProfileSpec {
    let (weight, shift) = SET5_COMA;
    let tables = paper_set5()
        .into_iter()
        .enumerate()
        .map(|(k, core)| {
            let (u, v) = ((k % 3) as f64 - 1.0, (k / 3) as f64 - 1.0);
            ProfileSpec::Mixture {
                parts: vec![
                    Part {
                        weight: 1.0 - weight,
                        dx: 0.0,
                        dy: 0.0,
                        profile: ProfileSpec::Moffat(core),
                    },
                    Part {
                        weight,
                        dx: shift * u,
                        dy: shift * v,
                        profile: ProfileSpec::Moffat(core),
                    },
                ],
            }
        })
        .collect();
    ProfileSpec::Fiducial {
        width,
        height,
        nx: 3,
        ny: 3,
        tables,
    }
}

/// psi_max of a spec at the frame centre (peak = F * psi_max).
pub fn spec_psi_max(spec: &ProfileSpec, width: usize, height: usize) -> Result<f64, Error> {
    let field = spec.build()?;
    Ok(psi_max(central_psf(field.as_ref(), width, height).as_ref()))
}
