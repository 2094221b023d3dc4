//! Per-star flag bits, shared by detection, centering and the products (`flags` column).

/// A pixel of the star's window is at or above the saturation level (or next to one that is).
pub const SATURATED: u32 = 1;
/// The fitting disc leaves the frame.
pub const EDGE: u32 = 1 << 1;
/// A neighbour brighter than the isolation limit lies within the isolation distance.
pub const NEIGHBOUR: u32 = 1 << 2;
/// The detection's segment touched another one (deblended or merged).
pub const BLENDED: u32 = 1 << 3;
/// The window holds masked (NaN/BLANK) pixels.
pub const MASKED: u32 = 1 << 4;
/// Sharper than any PSF: probably a cosmic ray or hot pixel.
pub const COSMIC: u32 = 1 << 5;
/// Pixels of the window were left out of the fit as cosmic-ray or hot-pixel hits
/// (docs/method/centering.md#hit-pixels). Informational: the position is usable.
pub const HITS_CLIPPED: u32 = 1 << 6;
/// The star was fitted again with its neighbours' models subtracted
/// (docs/method/centering.md#neighbours). Informational.
pub const NEIGHBOURS_SUBTRACTED: u32 = 1 << 7;
/// The centering fit did not converge.
pub const FIT_NO_CONVERGENCE: u32 = 1 << 8;
/// The fitted centre moved more than the allowed distance from the start.
pub const FIT_MOVED: u32 = 1 << 9;
/// Fitted flux is not positive.
pub const FIT_BAD_FLUX: u32 = 1 << 10;
/// Fitted Gaussian width outside [0.3, 3] x the frame median.
pub const FIT_BAD_WIDTH: u32 = 1 << 11;
/// Too few pixels in the window to fit.
pub const FIT_TOO_FEW_PIXELS: u32 = 1 << 12;

/// Catalogue stars that the frame did not resolve are predicted to move the centre by more than
/// its centering error (docs/method/plate.md#catalogue-blends); the star's position errors carry
/// that shift. Set by the plate stage, so it shows in astrometry.csv only. Informational.
pub const CATALOGUE_BLEND: u32 = 1 << 13;
/// The star had its window to itself and was fitted within `[center] isolated_radius_sigma`
/// instead of `fit_radius_sigma` (docs/method/centering.md#window). Informational.
pub const WIDE_WINDOW: u32 = 1 << 14;

/// Any flag that means the fit gave no usable position.
pub const FIT_FAILED: u32 =
    FIT_NO_CONVERGENCE | FIT_MOVED | FIT_BAD_FLUX | FIT_BAD_WIDTH | FIT_TOO_FEW_PIXELS;

/// Flags that keep a star out of ePSF sampling, plate fits and pair statistics.
pub const UNUSABLE: u32 = SATURATED | EDGE | NEIGHBOUR | BLENDED | MASKED | COSMIC | FIT_FAILED;

/// Names of the set bits, `|`-separated, for logs and docs.
pub fn describe(flags: u32) -> String {
    const NAMES: [(u32, &str); 15] = [
        (SATURATED, "saturated"),
        (EDGE, "edge"),
        (NEIGHBOUR, "neighbour"),
        (BLENDED, "blended"),
        (MASKED, "masked"),
        (COSMIC, "cosmic"),
        (HITS_CLIPPED, "hits_clipped"),
        (NEIGHBOURS_SUBTRACTED, "neighbours_subtracted"),
        (FIT_NO_CONVERGENCE, "no_convergence"),
        (FIT_MOVED, "moved"),
        (FIT_BAD_FLUX, "bad_flux"),
        (FIT_BAD_WIDTH, "bad_width"),
        (FIT_TOO_FEW_PIXELS, "too_few_pixels"),
        (CATALOGUE_BLEND, "catalogue_blend"),
        (WIDE_WINDOW, "wide_window"),
    ];
    let names: Vec<&str> = NAMES
        .iter()
        .filter(|(bit, _)| flags & bit != 0)
        .map(|(_, n)| *n)
        .collect();
    names.join("|")
}

/// Why a star has no position, as one name: the detection's own flag when it has one (a
/// cosmic ray or an edge star is expected to fail; docs/method/centering.md#failure-rules),
/// else the fit's. `None` when the fit did not fail.
pub fn failure_reason(flags: u32) -> Option<&'static str> {
    const ORDER: [(u32, &str); 11] = [
        (COSMIC, "cosmic"),
        (SATURATED, "saturated"),
        (EDGE, "edge"),
        (MASKED, "masked"),
        (BLENDED, "blended"),
        (NEIGHBOUR, "neighbour"),
        (FIT_TOO_FEW_PIXELS, "too_few_pixels"),
        (FIT_MOVED, "moved"),
        (FIT_BAD_FLUX, "bad_flux"),
        (FIT_BAD_WIDTH, "bad_width"),
        (FIT_NO_CONVERGENCE, "no_convergence"),
    ];
    if flags & FIT_FAILED == 0 {
        return None;
    }
    ORDER
        .iter()
        .find(|(bit, _)| flags & bit != 0)
        .map(|(_, name)| *name)
}

/// The failed stars of `flags` counted by [`failure_reason`], most frequent first, as
/// "28 cosmic, 4 edge" (empty when none failed).
pub fn count_failures(flags: impl IntoIterator<Item = u32>) -> String {
    let mut counts: Vec<(&str, usize)> = Vec::new();
    for reason in flags.into_iter().filter_map(failure_reason) {
        match counts.iter_mut().find(|(r, _)| *r == reason) {
            Some((_, n)) => *n += 1,
            None => counts.push((reason, 1)),
        }
    }
    counts.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
    let parts: Vec<String> = counts.iter().map(|(r, n)| format!("{n} {r}")).collect();
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_is_named_by_its_detection_flag_first() {
        assert_eq!(failure_reason(0), None);
        assert_eq!(failure_reason(COSMIC), None);
        assert_eq!(
            failure_reason(COSMIC | FIT_BAD_WIDTH | FIT_NO_CONVERGENCE),
            Some("cosmic")
        );
        assert_eq!(failure_reason(EDGE | FIT_TOO_FEW_PIXELS), Some("edge"));
        assert_eq!(
            failure_reason(FIT_BAD_WIDTH | FIT_NO_CONVERGENCE),
            Some("bad_width")
        );
        let all = [
            COSMIC | FIT_BAD_WIDTH,
            0,
            EDGE | FIT_MOVED,
            COSMIC | FIT_NO_CONVERGENCE,
            FIT_NO_CONVERGENCE,
        ];
        assert_eq!(count_failures(all), "2 cosmic, 1 edge, 1 no_convergence");
        assert_eq!(count_failures([0, SATURATED]), "");
    }
}
