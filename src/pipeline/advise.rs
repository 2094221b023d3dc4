//! `astroplate advise FRAME... [--pipeline FILE]`: each frame read, detected and advised on (docs/advise.md); one CSV row and one table line per frame.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::PipelineFile;
use super::error::PipelineError;
use super::frames::{FrameInput, from_paths};
use super::job;
use super::plan::Plan;
use super::products::write_csv;
use crate::advise::{self, Advice};
use crate::center::{self, Method};
use crate::detect;

/// The methods a row predicts for, in column order.
const METHODS: [Method; 4] = [Method::Gauss, Method::Wgauss, Method::Moffat, Method::Epsf];

/// One frame's row of the advice CSV (docs/advise.md#products); a run with method `auto` keeps
/// it in the frame's checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub frame: String,
    pub method: String,
    pub window_sigma: f64,
    pub weights: String,
    pub predicted_std_px_gauss: Option<f64>,
    pub predicted_std_px_wgauss: Option<f64>,
    pub predicted_std_px_moffat: Option<f64>,
    pub predicted_std_px_epsf: Option<f64>,
    pub fwhm_px: f64,
    pub beta: Option<f64>,
    pub sigma_bg_adu: f64,
    pub stars: usize,
    pub snr_p10: f64,
    pub snr_p50: f64,
    pub snr_p90: f64,
    pub sampling_stars: usize,
    pub stars_per_phase: f64,
    pub ellipticity: Option<f64>,
    pub note: String,
}

pub const HEADER: [&str; 19] = [
    "frame",
    "method",
    "window_sigma",
    "weights",
    "predicted_std_px_gauss",
    "predicted_std_px_wgauss",
    "predicted_std_px_moffat",
    "predicted_std_px_epsf",
    "fwhm_px",
    "beta",
    "sigma_bg_adu",
    "stars",
    "snr_p10",
    "snr_p50",
    "snr_p90",
    "sampling_stars",
    "stars_per_phase",
    "ellipticity",
    "note",
];

impl Row {
    /// The predicted error of `method`'s best setting, px.
    pub fn predicted_std_px(&self, method: &str) -> Option<f64> {
        match method {
            "gauss" => self.predicted_std_px_gauss,
            "wgauss" => self.predicted_std_px_wgauss,
            "moffat" => self.predicted_std_px_moffat,
            "epsf" => self.predicted_std_px_epsf,
            _ => None,
        }
    }

    /// How much larger `method`'s predicted error is than the choice's, percent.
    pub fn loss_percent(&self, method: &str) -> Option<f64> {
        let best = self.predicted_std_px(&self.method)?;
        Some(100.0 * (self.predicted_std_px(method)? / best - 1.0))
    }

    /// Each other method's predicted loss against the choice, percent.
    pub fn losses(&self) -> Vec<(&'static str, f64)> {
        METHODS
            .iter()
            .map(|m| m.name())
            .filter(|&m| m != self.method)
            .filter_map(|m| Some((m, self.loss_percent(m)?)))
            .collect()
    }

    /// The losses as the log and the report show them: `gauss +1.2 %, wgauss +0.8 %`.
    pub fn losses_text(&self) -> String {
        let parts: Vec<String> = self
            .losses()
            .into_iter()
            .map(|(m, l)| format!("{m} {l:+.1} %"))
            .collect();
        parts.join(", ")
    }

    pub fn new(frame: String, a: &Advice) -> Self {
        let best = |m| a.best_of(m).map(|p| p.std_px);
        let m = &a.measures;
        Row {
            frame,
            method: a.choice.setting.method.name().into(),
            window_sigma: a.choice.setting.window_sigma,
            weights: a.choice.setting.weights.name().into(),
            predicted_std_px_gauss: best(Method::Gauss),
            predicted_std_px_wgauss: best(Method::Wgauss),
            predicted_std_px_moffat: best(Method::Moffat),
            predicted_std_px_epsf: best(Method::Epsf),
            fwhm_px: m.fwhm_px,
            beta: m.beta,
            sigma_bg_adu: m.sigma_bg,
            stars: a.star_ids.len(),
            snr_p10: m.snr[0],
            snr_p50: m.snr[1],
            snr_p90: m.snr[2],
            sampling_stars: m.sampling_stars,
            stars_per_phase: m.stars_per_phase,
            ellipticity: Some(m.ellipticity).filter(|e| e.is_finite()),
            note: a
                .epsf_unavailable
                .as_ref()
                .map_or(String::new(), |e| format!("epsf cannot run: {e}")),
        }
    }
}

/// Advises on one frame with `plan`'s `[instrument]` values and detection and centering
/// parameters (the defaults where the plan has no such stage).
pub fn frame(input: &FrameInput, plan: &Plan) -> Result<Advice, PipelineError> {
    let (image, ctx, truth) = job::read(plan, input)?;
    let default_detect = detect::Params::default();
    let det = detect::run(
        &image,
        ctx.saturation_adu,
        plan.detect.unwrap_or(&default_detect),
    )
    .map_err(|e| job::fail(input, "detect", e))?;
    let noise = center::FrameNoise {
        gain_e_per_adu: ctx.gain_e_per_adu,
        read_noise_e: ctx.read_noise_e,
        truth: Some(&truth),
    };
    let default_center = center::Params::default();
    advise::frame(
        &image,
        &det,
        &noise,
        plan.center.unwrap_or(&default_center),
        None,
    )
    .map_err(|e| job::fail(input, "advise", e))
}

/// The terminal table: the choice and each method's predicted error and loss.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<28} {:<8} {:>6} {:<7}",
        "frame", "choice", "R_f/s", "weights"
    );
    for m in METHODS {
        s.push_str(&format!(" {:>16}", format!("{} px (loss)", m.name())));
    }
    s.push('\n');
    for r in rows {
        s.push_str(&format!(
            "{:<28} {:<8} {:>6.1} {:<7}",
            r.frame, r.method, r.window_sigma, r.weights
        ));
        for m in METHODS {
            let cell = match (r.predicted_std_px(m.name()), r.loss_percent(m.name())) {
                (Some(p), Some(l)) => format!("{p:.4} ({l:+.0}%)"),
                _ => "-".into(),
            };
            s.push_str(&format!(" {cell:>16}"));
        }
        s.push('\n');
    }
    s
}

/// Advises on every frame (in path order), with the `[instrument]`, `detect` and `center`
/// settings of `pipeline` when given; writes the CSV when `out` is given. A frame that cannot be read or
/// advised on stops the command with its one-line error; no file is written then.
pub fn run(
    frames: &[PathBuf],
    pipeline: Option<&Path>,
    out: Option<&Path>,
) -> Result<String, PipelineError> {
    let file = match pipeline {
        Some(p) => super::cli::load(p)?,
        None => PipelineFile::parse("", Path::new("(defaults)"))?,
    };
    let plan = Plan::resolve(&file, None, PathBuf::new())?;
    // Named as a run names its frames, so that two frames of one file name stay apart.
    let rows = from_paths(frames.to_vec())
        .iter()
        .map(|f| Ok(Row::new(f.name.clone(), &frame(f, &plan)?)))
        .collect::<Result<Vec<Row>, PipelineError>>()?;
    if let Some(out) = out {
        write_csv(out, &HEADER, &rows)?;
    }
    Ok(table(&rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row() -> Row {
        Row {
            frame: "f.fits".into(),
            method: "wgauss".into(),
            window_sigma: 3.5,
            weights: "counts".into(),
            predicted_std_px_gauss: Some(0.1),
            predicted_std_px_wgauss: Some(0.09),
            predicted_std_px_moffat: Some(0.095),
            predicted_std_px_epsf: None,
            fwhm_px: 3.2,
            beta: None,
            sigma_bg_adu: 5.0,
            stars: 12,
            snr_p10: f64::NAN,
            snr_p50: 20.0,
            snr_p90: 300.0,
            sampling_stars: 0,
            stars_per_phase: 0.0,
            ellipticity: None,
            note: "epsf cannot run: 4 sampling stars".into(),
        }
    }

    /// The CSV's columns are the row's fields in order, and a row with empty and NaN values
    /// comes back from the checkpoint's TOML as it went in.
    #[test]
    fn the_header_is_the_row_and_the_row_survives_the_checkpoint() {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(row()).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text.lines().next().unwrap(), HEADER.join(","));
        #[derive(Serialize, Deserialize)]
        struct Holder {
            advice: Option<Row>,
        }
        let toml = toml::to_string(&Holder {
            advice: Some(row()),
        })
        .unwrap();
        let back: Holder = toml::from_str(&toml).unwrap();
        let (a, b) = (back.advice.unwrap(), row());
        assert!(a.snr_p10.is_nan());
        assert_eq!(
            Row { snr_p10: 0.0, ..a },
            Row {
                snr_p10: 0.0,
                ..b.clone()
            }
        );
        assert_eq!(
            b.losses(),
            vec![
                ("gauss", 100.0 * (0.1 / 0.09 - 1.0)),
                ("moffat", 100.0 * (0.095 / 0.09 - 1.0))
            ]
        );
    }
}
