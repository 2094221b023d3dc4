//! `astroplate advise FRAME... [--pipeline FILE]`: each frame read, detected and advised on (docs/advise.md); one CSV row and one table line per frame.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::PipelineFile;
use super::context::FrameContext;
use super::error::{PipelineError, StageError};
use super::plan::Plan;
use super::products::write_csv;
use crate::advise::{self, Advice};
use crate::center::{self, Method, SimulatedTruth};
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

    /// Each other method's predicted loss against the choice, percent.
    pub fn losses(&self) -> Vec<(&'static str, f64)> {
        let best = self.predicted_std_px(&self.method).unwrap_or(f64::NAN);
        METHODS
            .iter()
            .map(|m| m.name())
            .filter(|&m| m != self.method)
            .filter_map(|m| Some((m, 100.0 * (self.predicted_std_px(m)? / best - 1.0))))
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

fn frame_error(path: &Path, stage: &str, e: impl Into<StageError>) -> PipelineError {
    PipelineError::Frame {
        frame: path.display().to_string(),
        stage: stage.into(),
        source: Box::new(e.into()),
    }
}

/// Advises on one frame with `plan`'s `[instrument]` values and detection and centering
/// parameters (the defaults where the plan has no such stage).
pub fn frame(path: &Path, plan: &Plan) -> Result<Advice, PipelineError> {
    let (image, header) = crate::image::read_image(path, plan.hdu.clone())
        .map_err(|e| frame_error(path, "read", e))?;
    let ctx =
        FrameContext::new(path, &header, &image, plan).map_err(|e| frame_error(path, "read", e))?;
    let truth = SimulatedTruth::from_header(&header).map_err(|e| frame_error(path, "read", e))?;
    let default_detect = detect::Params::default();
    let det = detect::run(
        &image,
        ctx.saturation_adu,
        plan.detect.unwrap_or(&default_detect),
    )
    .map_err(|e| frame_error(path, "detect", e))?;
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
    .map_err(|e| frame_error(path, "advise", e))
}

/// The terminal table: the choice and each method's predicted error and loss.
pub fn table(rows: &[(String, Advice)]) -> String {
    let mut s = format!(
        "{:<28} {:<8} {:>6} {:<7}",
        "frame", "choice", "R_f/s", "weights"
    );
    for m in METHODS {
        s.push_str(&format!(" {:>16}", format!("{} px (loss)", m.name())));
    }
    s.push('\n');
    for (name, a) in rows {
        let c = a.choice.setting;
        s.push_str(&format!(
            "{:<28} {:<8} {:>6.1} {:<7}",
            name,
            c.method.name(),
            c.window_sigma,
            c.weights.name()
        ));
        for m in METHODS {
            let cell = match (a.best_of(m), a.loss_percent(m)) {
                (Some(p), Some(l)) => format!("{:.4} ({:+.0}%)", p.std_px, l),
                _ => "-".into(),
            };
            s.push_str(&format!(" {cell:>16}"));
        }
        s.push('\n');
    }
    s
}

/// Advises on every frame, with the `[instrument]`, `detect` and `center` settings of
/// `pipeline` when given; writes the CSV when `out` is given. A frame that cannot be read or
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
    let mut done = Vec::with_capacity(frames.len());
    for path in frames {
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into(),
        );
        done.push((name, frame(path, &plan)?));
    }
    if let Some(out) = out {
        let rows: Vec<Row> = done.iter().map(|(n, a)| Row::new(n.clone(), a)).collect();
        write_csv(out, &HEADER, &rows)?;
    }
    Ok(table(&done))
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
