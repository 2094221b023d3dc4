//! The range checks the stages' `Params::validate` share. A failed check is a [`Refusal`] that
//! each stage turns into its own error with `?` (through `From`), so every message stays the
//! stage's own.

/// A parameter refused: its key and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub key: &'static str,
    pub reason: String,
}

/// `impl From<Refusal> for $error`, for an error whose variant
/// `InvalidParam { key: &'static str, reason: String }` carries a refused parameter.
macro_rules! refusal_is_invalid_param {
    ($error:ty) => {
        impl From<$crate::params_check::Refusal> for $error {
            fn from(r: $crate::params_check::Refusal) -> Self {
                Self::InvalidParam {
                    key: r.key,
                    reason: r.reason,
                }
            }
        }
    };
}
pub(crate) use refusal_is_invalid_param;

/// Refuses `key` for `reason` unless `ok`.
pub fn require(ok: bool, key: &'static str, reason: impl Into<String>) -> Result<(), Refusal> {
    if ok {
        Ok(())
    } else {
        Err(Refusal {
            key,
            reason: reason.into(),
        })
    }
}

/// Refuses NaN, zero and negative values; infinity passes.
pub fn positive(key: &'static str, v: f64, reason: impl Into<String>) -> Result<(), Refusal> {
    require(!(v.is_nan() || v <= 0.0), key, reason)
}

/// Refuses NaN, zero, negative and infinite values.
pub fn positive_finite(
    key: &'static str,
    v: f64,
    reason: impl Into<String>,
) -> Result<(), Refusal> {
    require(v > 0.0 && v.is_finite(), key, reason)
}

/// The ranges `check` and the run start enforce on keys that size an allocation, a loop count
/// or a fitting window, as (section or stage, key, min, max), both ends included. Outside them a
/// run aborts on an allocation, overflows or never ends (issue 15, "Crashes"); inside them lies
/// everything an astrometrist would set. docs/pipeline-format.md shows them in its key tables.
#[rustfmt::skip]
pub const RANGES: &[(&str, &str, f64, f64)] = &[
    // Mesh cells beyond 4096 px exceed any detector the pipeline reads in one piece.
    ("detect", "mesh_px", 8.0, 4096.0),
    ("detect", "mesh_filter", 1.0, 31.0),
    ("detect", "clip_iter", 0.0, 100.0),
    ("detect", "fit_radius_sigma", 0.1, 20.0),
    ("detect", "isolation_radius_rf", 0.0, 20.0),
    ("detect", "halo_radius_rf", 0.0, 50.0),
    ("detect", "fwhm_stars", 1.0, 100_000.0),
    ("detect", "fwhm_min_stars", 1.0, 100_000.0),
    ("center", "fit_radius_sigma", 0.1, 20.0),
    ("center", "isolated_radius_sigma", 0.0, 20.0),
    ("center", "max_iter", 1.0, 10_000.0),
    ("center", "max_rebuilds", 0.0, 100.0),
    // 16 nodes per pixel is four times the finest sampling docs/method/epsf.md uses.
    ("center", "epsf.ovs", 1.0, 16.0),
    ("center", "epsf.kernel_size", 3.0, 255.0),
    ("center", "epsf.max_iter", 1.0, 1000.0),
    ("center", "epsf.fit_radius_sigma", 0.1, 20.0),
    ("center", "epsf.clip_passes", 0.0, 100.0),
    ("match", "n_brightest", 5.0, 10_000.0),
    // Each draw recomputes every pair's std: 10^4 draws of the 72-frame M67 run take minutes.
    ("premium", "bootstrap", 0.0, 10_000.0),
    ("match", "offset_search_arcsec", 0.1, 36_000.0),
    ("match", "offset_bin_px", 0.01, 1000.0),
    ("plate", "max_passes", 0.0, 1000.0),
    // A 16384 px square frame is 2 GiB of f64, the most a run holds several of.
    ("simulate", "width", 8.0, 16384.0),
    ("simulate", "height", 8.0, 16384.0),
    ("simulate", "frames", 1.0, 10_000.0),
    ("simulate", "n_stars", 0.0, 1_000_000.0),
    ("simulate", "image_motion_modes", 0.0, 1024.0),
    ("simulate", "cosmic_rays", 0.0, 1_000_000.0),
    ("simulate", "hot_pixels", 0.0, 1_000_000.0),
    ("simulate", "frames_per_level", 1.0, 1000.0),
    ("simulate", "ovs", 1.0, 16.0),
    // An experiment's frames stay in memory, several per thread: 8192 px square is 512 MiB each.
    ("experiment", "width", 64.0, 8192.0),
    ("experiment", "height", 64.0, 8192.0),
    ("experiment", "frames_per_level", 1.0, 100.0),
    ("experiment", "level_step", 1.0, 100.0),
    ("experiment", "phases", 4.0, 10_000.0),
    ("experiment", "ovs", 1.0, 16.0),
];

/// The range of `key` in `section`, if it has one.
pub fn range(section: &str, key: &str) -> Option<(f64, f64)> {
    RANGES
        .iter()
        .find(|(s, k, _, _)| *s == section && *k == key)
        .map(|(_, _, lo, hi)| (*lo, *hi))
}

/// `Err((lo, hi))` when `v` lies outside the range of `key` in `section`; NaN is outside. For
/// stages whose errors word the refusal themselves. A key without a range is a programming error.
pub fn outside_range(section: &str, key: &str, v: f64) -> Result<(), (f64, f64)> {
    let (lo, hi) = range(section, key).unwrap_or_else(|| panic!("no range for {section}.{key}"));
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err((lo, hi))
    }
}

/// Refuses `v` (shown as `shown`) outside the range of `key` in `section`.
pub fn within(
    section: &str,
    key: &'static str,
    v: f64,
    shown: impl std::fmt::Display,
) -> Result<(), Refusal> {
    outside_range(section, key, v).map_err(|(lo, hi)| Refusal {
        key,
        reason: format!("must lie in [{lo}, {hi}], got {shown}"),
    })
}

/// [`within`] for a count.
pub fn within_count(section: &str, key: &'static str, n: usize) -> Result<(), Refusal> {
    within(section, key, n as f64, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_lets_infinity_through_and_positive_finite_does_not() {
        for (v, pos, fin) in [
            (1.0, true, true),
            (f64::INFINITY, true, false),
            (0.0, false, false),
            (-1.0, false, false),
            (f64::NAN, false, false),
        ] {
            assert_eq!(positive("k", v, "r").is_ok(), pos, "{v}");
            assert_eq!(positive_finite("k", v, "r").is_ok(), fin, "{v}");
        }
        assert_eq!(
            require(false, "k", "why"),
            Err(Refusal {
                key: "k",
                reason: "why".into()
            })
        );
    }

    #[test]
    fn within_refuses_outside_nan_and_huge_counts() {
        assert!(within_count("center", "epsf.ovs", 4).is_ok());
        assert!(within_count("center", "epsf.ovs", 1000).is_err());
        let e = within_count("match", "n_brightest", usize::MAX).unwrap_err();
        assert_eq!(e.key, "n_brightest");
        assert!(e.reason.contains("18446744073709551615"), "{}", e.reason);
        assert!(within("center", "fit_radius_sigma", f64::NAN, "NaN").is_err());
        assert!(within("center", "fit_radius_sigma", 1e12, 1e12).is_err());
    }
}
