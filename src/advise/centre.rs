//! Method `auto` (docs/advise.md): a frame advised, then centred with the setting
//! the advice ranks best.

use super::{Advice, Error, Predicted, frame};
use crate::center::{self, Center, FrameCenters, FrameNoise, Method, MethodReport};
use crate::detect::DetectOutput;
use crate::image::Image;

/// What `auto` measured on one frame.
pub struct Chosen {
    /// The advice, its `choice` the setting whose centres these are.
    pub advice: Advice,
    /// Aligned with the detections, as any method's centres.
    pub centres: Vec<Center>,
    /// The chosen setting's report, under `auto`.
    pub report: MethodReport,
}

/// The advice, then the chosen setting's centres. A chosen ePSF setting rebuilds its table with
/// its own window and weights, and can fail where the run's own build did not: the next-best
/// setting is then taken, so that the frame keeps a choice the advice ranked. `known`: the
/// run's own fits with `base`, reused by the advice.
pub fn centre(
    image: &Image,
    det: &DetectOutput,
    noise: &FrameNoise,
    base: &center::Params,
    known: Option<&FrameCenters>,
) -> Result<Chosen, Error> {
    let mut advice = frame(image, det, noise, base, known)?;
    let mut ranked: Vec<Predicted> = advice
        .predicted
        .iter()
        .filter(|p| p.std_px.is_finite())
        .copied()
        .collect();
    ranked.sort_by(|a, b| a.std_px.total_cmp(&b.std_px));
    let mut last = None;
    for choice in ranked {
        let setting = choice.setting;
        let mut out = center::run(image, det, noise, &setting.apply(base))?;
        let mut report = out.reports.remove(0);
        if let Some(e) = report.unavailable.take() {
            last = Some(e);
            continue;
        }
        let centres = out
            .centers
            .get(setting.method)
            .map(<[Center]>::to_vec)
            .unwrap_or_default();
        report.method = Method::Auto;
        advice.choice = choice;
        return Ok(Chosen {
            advice,
            centres,
            report,
        });
    }
    Err(last.map_or(
        Error::NoStars {
            detections: det.detections.len(),
        },
        Error::from,
    ))
}
