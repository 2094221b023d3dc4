use std::collections::HashMap;

use super::Params;
use crate::stats::median;

/// One matched, unflagged star's plate residual on one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    /// Index of the frame within the run.
    pub frame: usize,
    pub source_id: i64,
    pub dxi_mas: f64,
    pub deta_mas: f64,
}

/// Catalogue position of a star at the mean epoch of the run, and its magnitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StarInfo {
    pub ra_deg: f64,
    pub dec_deg: f64,
    pub g_mag: f64,
}

/// Per-pair scatter of the separation residual over the frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairStat {
    pub a: i64,
    pub b: i64,
    pub sep_arcsec: f64,
    pub n_frames: usize,
    pub sigma_xi_mas: f64,
    pub sigma_eta_mas: f64,
    /// sqrt((sigma_xi^2 + sigma_eta^2) / 2).
    pub sigma_mas: f64,
    /// The std of the scalar form, rho_obs - rho_cat: the separation residual along the pair.
    pub sigma_rho_mas: f64,
    /// Frames left out of this pair as outliers of its separation series.
    pub n_rejected: usize,
}

/// One separation bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    pub sep_lo_arcsec: f64,
    pub sep_hi_arcsec: f64,
    pub n_pairs: usize,
    /// Median of sigma over the pairs (the bin's value, `std_mas` in premium.csv).
    pub median_mas: f64,
    /// Its standard error by the bootstrap over frames (`std_err_mas`); NaN when not computed.
    pub err_mas: f64,
    pub mean_mas: f64,
    pub median_xi_mas: f64,
    pub median_eta_mas: f64,
    /// Median of the scalar form's std over the pairs (`std_rho_mas`).
    pub median_rho_mas: f64,
    /// Pair-frames left out as outliers, summed over the bin's pairs.
    pub n_rejected: usize,
}

/// Angular separation (arcsec) by the haversine formula, accurate at small separations.
pub fn separation_arcsec(a: &StarInfo, b: &StarInfo) -> f64 {
    let (d1, d2) = (a.dec_deg.to_radians(), b.dec_deg.to_radians());
    let dd = d2 - d1;
    let da = (b.ra_deg - a.ra_deg).to_radians();
    let h = (dd / 2.0).sin().powi(2) + d1.cos() * d2.cos() * (da / 2.0).sin().powi(2);
    2.0 * h.sqrt().min(1.0).asin().to_degrees() * 3600.0
}

/// Sample std (N - 1) per axis of the differences a_k - b_k over the frames where both exist
/// but those in `skip` (the pair's outliers), frame k counted `counts[k]` times (as the
/// bootstrap's draws need); N is the frames so counted.
pub(super) fn pair_std(
    a: &[Option<(f64, f64)>],
    b: &[Option<(f64, f64)>],
    skip: &[usize],
    counts: &[u32],
) -> (usize, f64, f64) {
    counted_std(
        a.iter()
            .zip(b)
            .enumerate()
            .filter_map(|(k, pair)| match pair {
                (Some(p), Some(q)) if !skip.contains(&k) => Some((counts[k], p.0 - q.0, p.1 - q.1)),
                _ => None,
            }),
    )
}

/// A pair's separation residuals D_k = a_k - b_k, (frame, dxi, deta), on the frames where both
/// stars were measured.
fn separation_series(a: &[Option<(f64, f64)>], b: &[Option<(f64, f64)>]) -> Vec<(usize, f64, f64)> {
    a.iter()
        .zip(b)
        .enumerate()
        .filter_map(|(k, pair)| match pair {
            (Some(p), Some(q)) => Some((k, p.0 - q.0, p.1 - q.1)),
            _ => None,
        })
        .collect()
}

/// A frame whose separation residual lies further than this many robust sigmas from the pair's
/// median on either axis is left out of the pair (docs/method/premium.md#pairs): far enough
/// that a clean pair keeps its frames (measured: < 0.05 % of 5-frame pairs twice as noisy as
/// their bin lose one), near enough to catch a mismatch or a hit star.
pub const CLIP_SIGMA: f64 = 8.0;

/// (median, MAD) of one axis of a series.
fn median_mad(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = v.collect();
    let m = median(&v);
    let mad = median(&v.iter().map(|x| (x - m).abs()).collect::<Vec<_>>());
    (m, mad)
}

/// Sample std (N - 1) per axis of differences each counted `c` times: (N, std_x, std_y).
pub(super) fn counted_std(diffs: impl Iterator<Item = (u32, f64, f64)>) -> (usize, f64, f64) {
    let (mut n, mut mx, mut my, mut sx, mut sy) = (0usize, 0.0, 0.0, 0.0, 0.0);
    for (c, dx, dy) in diffs {
        if c == 0 {
            continue;
        }
        n += c as usize;
        let c = f64::from(c);
        // Welford (weighted by the count): the per-pair mean (catalogue and static errors)
        // is large against the scatter, so a one-pass sum of squares would lose digits.
        let (ex, ey) = (dx - mx, dy - my);
        mx += c * ex / n as f64;
        my += c * ey / n as f64;
        sx += c * ex * (dx - mx);
        sy += c * ey * (dy - my);
    }
    if n < 2 {
        return (n, f64::NAN, f64::NAN);
    }
    let d = (n - 1) as f64;
    (n, (sx / d).sqrt(), (sy / d).sqrt())
}

/// Each star's residual on every frame (None where it was not measured), for the stars brighter
/// than `g_max` with a catalogue entry.
pub(super) type Series = HashMap<i64, Vec<Option<(f64, f64)>>>;

pub(super) fn series(
    residuals: &[Residual],
    stars: &HashMap<i64, StarInfo>,
    n_frames: usize,
    params: &Params,
) -> Series {
    let mut series: Series = HashMap::new();
    for r in residuals {
        let Some(info) = stars.get(&r.source_id) else {
            continue;
        };
        if info.g_mag.is_nan() || info.g_mag >= params.g_max || r.frame >= n_frames {
            continue;
        }
        series
            .entry(r.source_id)
            .or_insert_with(|| vec![None; n_frames])[r.frame] = Some((r.dxi_mas, r.deta_mas));
    }
    series
}

/// All unordered pairs of stars brighter than `g_max` measured together on enough frames.
pub fn pair_statistics(
    residuals: &[Residual],
    stars: &HashMap<i64, StarInfo>,
    n_frames: usize,
    params: &Params,
) -> Vec<PairStat> {
    pairs_of(
        &series(residuals, stars, n_frames, params),
        stars,
        n_frames,
        params,
    )
    .0
}

/// [`pair_statistics`] from the stars' series, with each pair's outlier frames.
pub(super) fn pairs_of(
    series: &Series,
    stars: &HashMap<i64, StarInfo>,
    n_frames: usize,
    params: &Params,
) -> (Vec<PairStat>, Vec<Vec<usize>>) {
    let mut ids: Vec<i64> = series.keys().copied().collect();
    ids.sort_unstable();
    let min_frames = params.min_frames_for(n_frames).max(2);
    // First each pair's median and MAD per axis, then the bin's, the median of its pairs' MADs.
    // A pair's robust sigma is 1.4826 x the larger of its own MAD and its bin's: its own rests
    // on a few frames and alone would clip a fifth of clean 5-frame pairs at 5 sigma, the bin's
    // alone would clip the pairs of faint stars, noisier than the bin's typical pair.
    struct Candidate {
        a: i64,
        b: i64,
        sep: f64,
        median: (f64, f64),
        mad: (f64, f64),
    }
    let mut candidates = Vec::new();
    for (ia, &a) in ids.iter().enumerate() {
        for &b in &ids[ia + 1..] {
            let d = separation_series(&series[&a], &series[&b]);
            if d.len() < min_frames {
                continue;
            }
            let (mx, ax) = median_mad(d.iter().map(|p| p.1));
            let (my, ay) = median_mad(d.iter().map(|p| p.2));
            candidates.push(Candidate {
                a,
                b,
                sep: separation_arcsec(&stars[&a], &stars[&b]),
                median: (mx, my),
                mad: (ax, ay),
            });
        }
    }
    let mut mads: HashMap<usize, (Vec<f64>, Vec<f64>)> = HashMap::new();
    for c in &candidates {
        let e = mads.entry(bin_index(c.sep, params)).or_default();
        e.0.push(c.mad.0);
        e.1.push(c.mad.1);
    }
    let bin_mads: HashMap<usize, (f64, f64)> = mads
        .into_iter()
        .map(|(k, (x, y))| (k, (median(&x), median(&y))))
        .collect();
    let (mut out, mut rejected) = (Vec::new(), Vec::new());
    for c in candidates {
        // Made again rather than kept from the first pass: all pairs' series at once would
        // hold pairs x frames values (about 1.5 million on M67) for a cheap difference.
        let d = separation_series(&series[&c.a], &series[&c.b]);
        let (bx, by) = bin_mads[&bin_index(c.sep, params)];
        let (lx, ly) = (
            CLIP_SIGMA * 1.4826 * c.mad.0.max(bx),
            CLIP_SIGMA * 1.4826 * c.mad.1.max(by),
        );
        // A zero robust sigma (more than half the frames alike, as quantised or copied
        // positions give) says nothing of the rest: such an axis is not clipped.
        let out_of = |v: f64, m: f64, lim: f64| lim > 0.0 && (v - m).abs() > lim;
        let skip: Vec<usize> = d
            .iter()
            .filter(|p| out_of(p.1, c.median.0, lx) || out_of(p.2, c.median.1, ly))
            .map(|p| p.0)
            .collect();
        let kept = || d.iter().filter(|p| !skip.contains(&p.0));
        let (n, sxi, seta) = counted_std(kept().map(|p| (1, p.1, p.2)));
        if n < min_frames {
            continue;
        }
        let (u_xi, u_eta) = direction(&stars[&c.a], &stars[&c.b]);
        let (_, s_rho, _) = counted_std(kept().map(|p| (1, p.1 * u_xi + p.2 * u_eta, 0.0)));
        out.push(PairStat {
            a: c.a,
            b: c.b,
            sep_arcsec: c.sep,
            n_frames: n,
            sigma_xi_mas: sxi,
            sigma_eta_mas: seta,
            sigma_mas: pair_sigma(sxi, seta),
            sigma_rho_mas: s_rho,
            n_rejected: skip.len(),
        });
        rejected.push(skip);
    }
    (out, rejected)
}

/// The unit vector from b to a on the sky, (xi, eta) = (east, north): D_k projected on it is
/// rho_obs - rho_cat to first order in the residuals.
fn direction(a: &StarInfo, b: &StarInfo) -> (f64, f64) {
    let cos_dec = (0.5 * (a.dec_deg + b.dec_deg)).to_radians().cos();
    let mut dra = a.ra_deg - b.ra_deg;
    if dra > 180.0 {
        dra -= 360.0;
    } else if dra < -180.0 {
        dra += 360.0;
    }
    let (x, y) = (dra * cos_dec, a.dec_deg - b.dec_deg);
    let r = x.hypot(y);
    if r > 0.0 { (x / r, y / r) } else { (1.0, 0.0) }
}

/// A pair's sigma from its two axes: sqrt((sigma_xi^2 + sigma_eta^2) / 2).
pub(super) fn pair_sigma(sigma_xi: f64, sigma_eta: f64) -> f64 {
    ((sigma_xi * sigma_xi + sigma_eta * sigma_eta) / 2.0).sqrt()
}

/// The bin a separation falls in: from k to k + 1 times `bin_width_arcsec`.
pub(super) fn bin_index(sep_arcsec: f64, params: &Params) -> usize {
    (sep_arcsec / params.bin_width_arcsec) as usize
}

/// Each reported bin's position in `bins`, by its bin index (bin k starts at k bin widths).
pub(super) fn bin_slots(bins: &[Bin], params: &Params) -> HashMap<usize, usize> {
    bins.iter()
        .enumerate()
        .map(|(i, b)| {
            (
                (b.sep_lo_arcsec / params.bin_width_arcsec).round() as usize,
                i,
            )
        })
        .collect()
}

/// Bins of separation `bin_width_arcsec` wide from 0 to the largest separation; only bins with
/// at least `min_pairs_per_bin` pairs are returned.
pub fn bin_pairs(pairs: &[PairStat], params: &Params) -> Vec<Bin> {
    let w = params.bin_width_arcsec;
    let mut groups: std::collections::BTreeMap<usize, Vec<&PairStat>> = Default::default();
    for p in pairs {
        groups
            .entry(bin_index(p.sep_arcsec, params))
            .or_default()
            .push(p);
    }
    groups
        .into_iter()
        .filter(|(_, g)| g.len() >= params.min_pairs_per_bin)
        .map(|(k, g)| {
            let s: Vec<f64> = g.iter().map(|p| p.sigma_mas).collect();
            let sx: Vec<f64> = g.iter().map(|p| p.sigma_xi_mas).collect();
            let se: Vec<f64> = g.iter().map(|p| p.sigma_eta_mas).collect();
            let sr: Vec<f64> = g.iter().map(|p| p.sigma_rho_mas).collect();
            let mean = s.iter().sum::<f64>() / s.len() as f64;
            Bin {
                sep_lo_arcsec: k as f64 * w,
                sep_hi_arcsec: (k + 1) as f64 * w,
                n_pairs: g.len(),
                median_mas: median(&s),
                err_mas: f64::NAN,
                mean_mas: mean,
                median_xi_mas: median(&sx),
                median_eta_mas: median(&se),
                median_rho_mas: median(&sr),
                n_rejected: g.iter().map(|p| p.n_rejected).sum(),
            }
        })
        .collect()
}
