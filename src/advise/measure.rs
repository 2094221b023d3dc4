//! What a frame is, in the terms the choice of centering depends on (docs/advise.md#measures).

use crate::center::Center;
use crate::center::epsf::FrameEpsf;
use crate::center::epsf::build::StarStatus;
use crate::detect::DetectOutput;
use crate::flags;
use crate::stats::median;

/// S/N above which a star's Moffat fit is taken for the frame's beta.
const BETA_MIN_SNR: f64 = 30.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measures {
    pub fwhm_px: f64,
    /// Median fitted Moffat beta of the unflagged stars above S/N 30 (of all unflagged stars
    /// when none is that bright); `None` when none was fitted.
    pub beta: Option<f64>,
    /// Background noise (ADU).
    pub sigma_bg: f64,
    /// Unflagged stars the gauss fit measured.
    pub stars: usize,
    /// 10th, 50th and 90th percentiles of their S/N (of the gauss fit, Merline & Howell).
    pub snr: [f64; 3],
    /// Sampling stars the ePSF was built from (0 without one).
    pub sampling_stars: usize,
    /// Sampling stars per sub-pixel phase bin of the ePSF grid (per ovs^2).
    pub stars_per_phase: f64,
    /// |e| of the ePSF's second moments, (Ixx - Iyy, 2 Ixy) / (Ixx + Iyy); NaN without one.
    pub ellipticity: f64,
}

impl Measures {
    pub fn new(
        det: &DetectOutput,
        gauss: &[Center],
        moffat: &[Center],
        epsf: Option<&FrameEpsf>,
    ) -> Self {
        let clean = |c: &&Center| c.flags & flags::UNUSABLE == 0 && c.snr.is_finite();
        let mut snr: Vec<f64> = gauss.iter().filter(clean).map(|c| c.snr).collect();
        snr.sort_by(f64::total_cmp);
        let pct = |q: f64| match snr.len() {
            0 => f64::NAN,
            n => snr[((n - 1) as f64 * q).round() as usize],
        };
        let betas = |min_snr: f64| -> Vec<f64> {
            moffat
                .iter()
                .filter(clean)
                .filter(|c| c.snr >= min_snr)
                .filter_map(|c| c.beta)
                .filter(|b| b.is_finite())
                .collect()
        };
        let bright = betas(BETA_MIN_SNR);
        let beta = match bright.is_empty() {
            false => Some(median(&bright)),
            true => Some(median(&betas(0.0))).filter(|b| b.is_finite()),
        };
        let (sampling_stars, stars_per_phase, ellipticity) = match epsf {
            Some(f) => {
                let t = f.tables();
                let used: usize = t
                    .iter()
                    .map(|b| {
                        b.stars
                            .iter()
                            .filter(|s| s.status == StarStatus::Used)
                            .count()
                    })
                    .sum();
                let ovs = t[0].ovs() as f64;
                (used, used as f64 / (ovs * ovs), ellipticity(t[0]))
            }
            None => (0, 0.0, f64::NAN),
        };
        Measures {
            fwhm_px: det.fwhm_px,
            beta,
            sigma_bg: det.background.sigma_bg,
            stars: snr.len(),
            snr: [pct(0.1), pct(0.5), pct(0.9)],
            sampling_stars,
            stars_per_phase,
            ellipticity,
        }
    }
}

/// |e| of the table's second moments over its positive nodes.
fn ellipticity(b: &crate::center::epsf::build::BuiltEpsf) -> f64 {
    let g = &b.grid;
    let n = g.size();
    let (mut s, mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0, 0.0);
    for (k, &v) in g.values().iter().enumerate() {
        if v <= 0.0 {
            continue;
        }
        let (dx, dy) = (g.node_offset(k % n), g.node_offset(k / n));
        s += v;
        xx += v * dx * dx;
        yy += v * dy * dy;
        xy += v * dx * dy;
    }
    if s <= 0.0 {
        return f64::NAN;
    }
    ((xx - yy).powi(2) + (2.0 * xy).powi(2)).sqrt() / (xx + yy)
}
