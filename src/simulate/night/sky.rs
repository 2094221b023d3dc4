//! The simulated sky: a generated cluster field or stars read from a Gaia-format catalogue, and
//! the Gaia archive CSV written from it with catalogue errors added.

use std::path::Path;

use rand_pcg::Pcg64;

use crate::catalog;
use crate::simulate::Error;
use crate::simulate::noise::{normal, uniform};

/// One star of the simulated sky with its exact astrometry at `ref_epoch`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkyStar {
    pub source_id: i64,
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// mas/yr, pmra with the cos(dec) factor.
    pub pmra: f64,
    pub pmdec: f64,
    pub parallax_mas: f64,
    pub g: f64,
    /// Cluster member (generated skies only).
    pub member: bool,
}

/// How to generate a cluster field.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterSpec {
    /// Expected number of stars whose centres fall on a frame at the nominal pointing.
    pub n_stars: usize,
    /// Fraction of those that are cluster members.
    pub member_fraction: f64,
    /// Plummer radius of the members' surface density (1 + R^2/a^2)^-2, arcmin.
    pub cluster_radius_arcmin: f64,
    /// Common proper motion of the members (pmra with cos dec, pmdec), mas/yr.
    pub cluster_pm_mas_yr: [f64; 2],
    /// Internal proper-motion dispersion of the members, mas/yr.
    pub cluster_pm_sigma_mas_yr: f64,
    pub cluster_parallax_mas: f64,
    /// Mean and dispersion of the field stars' proper motions, mas/yr (per component).
    pub field_pm_mas_yr: [f64; 2],
    pub field_pm_sigma_mas_yr: f64,
    /// G range of all stars.
    pub g_range: [f64; 2],
    /// Luminosity-function slopes d log10 N / dG for members and field stars.
    pub member_lf_slope: f64,
    pub field_lf_slope: f64,
    /// First source_id; the others follow.
    pub source_id_base: i64,
}

impl Default for ClusterSpec {
    fn default() -> Self {
        ClusterSpec {
            n_stars: 300,
            member_fraction: 0.4,
            cluster_radius_arcmin: 5.0,
            cluster_pm_mas_yr: [2.3, -2.9],
            cluster_pm_sigma_mas_yr: 0.15,
            cluster_parallax_mas: 1.15,
            field_pm_mas_yr: [0.5, -2.0],
            field_pm_sigma_mas_yr: 4.0,
            g_range: [10.0, 18.5],
            member_lf_slope: 0.15,
            field_lf_slope: 0.35,
            source_id_base: 3_400_000_000_000_000_000,
        }
    }
}

/// A G magnitude drawn from dN/dG ~ 10^(slope G) on [g0, g1].
fn draw_g(rng: &mut Pcg64, slope: f64, g0: f64, g1: f64) -> f64 {
    let b = slope * std::f64::consts::LN_10;
    if b.abs() < 1e-12 {
        return uniform(rng, g0, g1);
    }
    let u = uniform(rng, 0.0, 1.0);
    // Inverse CDF of exp(b G), written about g0 to avoid overflow.
    g0 + (1.0 + u * ((b * (g1 - g0)).exp() - 1.0)).ln() / b
}

/// Generates members (Plummer-concentrated about the field centre, common proper motion) and
/// field stars (uniform, dispersed proper motions) until `n_stars` (in expectation) fall inside
/// the `half_w` x `half_h` arcsec box about the centre; stars are made over the box grown by
/// `margin_arcsec` on each side so that dithered frames are filled too.
pub fn generate(
    spec: &ClusterSpec,
    ra0_deg: f64,
    dec0_deg: f64,
    half_w_arcsec: f64,
    half_h_arcsec: f64,
    margin_arcsec: f64,
    rng: &mut Pcg64,
) -> Vec<SkyStar> {
    let (a0, d0) = (ra0_deg.to_radians(), dec0_deg.to_radians());
    let rad = std::f64::consts::PI / (180.0 * 3600.0);
    let (bw, bh) = (half_w_arcsec + margin_arcsec, half_h_arcsec + margin_arcsec);
    let n_members = (spec.n_stars as f64 * spec.member_fraction).round() as usize;
    let n_field = spec.n_stars.saturating_sub(n_members);
    let mut out = Vec::new();
    let mut id = spec.source_id_base;
    let mut push = |xi: f64, eta: f64, member: bool, rng: &mut Pcg64, out: &mut Vec<SkyStar>| {
        let (a, d) = catalog::projection::deproject(xi * rad, eta * rad, a0, d0);
        let (pm, sig, slope) = if member {
            (
                spec.cluster_pm_mas_yr,
                spec.cluster_pm_sigma_mas_yr,
                spec.member_lf_slope,
            )
        } else {
            (
                spec.field_pm_mas_yr,
                spec.field_pm_sigma_mas_yr,
                spec.field_lf_slope,
            )
        };
        let parallax = if member {
            spec.cluster_parallax_mas + 0.02 * normal(rng)
        } else {
            (0.6 + 0.4 * normal(rng)).abs().max(0.05)
        };
        out.push(SkyStar {
            source_id: id,
            ra_deg: a.to_degrees(),
            dec_deg: d.to_degrees(),
            pmra: pm[0] + sig * normal(rng),
            pmdec: pm[1] + sig * normal(rng),
            parallax_mas: parallax,
            g: draw_g(rng, slope, spec.g_range[0], spec.g_range[1]),
            member,
        });
        id += 1;
    };
    // Members: draw from the Plummer law until n_members land inside the frame box, keeping the
    // ones in the margin too (the surface density stays exact).
    let a_as = spec.cluster_radius_arcmin * 60.0;
    let mut inside = 0;
    let mut tries = 0usize;
    while inside < n_members && tries < 1000 * (n_members + 1) {
        tries += 1;
        let u = uniform(rng, 0.0, 1.0);
        let r = a_as * (u / (1.0 - u)).sqrt();
        let th = uniform(rng, 0.0, std::f64::consts::TAU);
        let (xi, eta) = (r * th.cos(), r * th.sin());
        if xi.abs() > bw || eta.abs() > bh {
            continue;
        }
        if xi.abs() <= half_w_arcsec && eta.abs() <= half_h_arcsec {
            inside += 1;
        }
        push(xi, eta, true, rng, &mut out);
    }
    // Field stars: uniform over the grown box, in number such that n_field fall on the frame.
    let n_box = (n_field as f64 * (bw * bh) / (half_w_arcsec * half_h_arcsec)).round() as usize;
    for _ in 0..n_box {
        let xi = uniform(rng, -bw, bw);
        let eta = uniform(rng, -bh, bh);
        push(xi, eta, false, rng, &mut out);
    }
    out
}

/// Stars of a Gaia-format catalogue (any format `catalog::read` takes) as the exact sky: missing
/// proper motions and parallaxes are 0; stars without G are left out.
pub fn read(path: &Path) -> Result<(Vec<SkyStar>, f64), Error> {
    let params = catalog::Params {
        five_or_six_param_only: false,
        ..Default::default()
    };
    let cat = catalog::read(path, &params).map_err(|source| Error::Catalog {
        path: path.to_path_buf(),
        source,
    })?;
    let epoch = cat
        .ref_epoch_jyear
        .or_else(|| cat.stars.first().map(|s| s.ref_epoch_jyear))
        .unwrap_or(2016.0);
    let stars = cat
        .stars
        .iter()
        .filter_map(|s| {
            Some(SkyStar {
                source_id: s.source_id,
                ra_deg: s.ra_deg,
                dec_deg: s.dec_deg,
                pmra: s.pmra_mas_yr.unwrap_or(0.0),
                pmdec: s.pmdec_mas_yr.unwrap_or(0.0),
                parallax_mas: s.parallax_mas.unwrap_or(0.0),
                g: s.g_mag?,
                member: false,
            })
        })
        .collect();
    Ok((stars, epoch))
}

/// Gaia DR2-like standard error of a position coordinate (mas) at magnitude G: 0.02 mas for
/// bright stars, about 0.1 at G = 17 and 0.8 at G = 20.
pub fn position_error_mas(g: f64) -> f64 {
    0.02 + 0.1 * 10f64.powf(0.3 * (g - 17.0))
}

/// Writes the Gaia archive CSV of the sky at `ref_epoch` with catalogue errors drawn from the
/// error model (pm errors 1.6x, parallax 1.2x the position error per year); the positions written
/// are the exact ones plus those errors, the exact ones go to the truth table. About 4 % of the
/// stars get RUWE in [1.4, 3] (unresolved binaries).
pub fn write_gaia_csv(
    path: &Path,
    stars: &[SkyStar],
    ref_epoch: f64,
    rng: &mut Pcg64,
) -> Result<(), Error> {
    let mas_deg = 1.0 / 3.6e6;
    catalog::write_gaia_lines(path, &SKY_CSV_COLUMNS, stars, |s| {
        let e = position_error_mas(s.g);
        let (epm, eplx) = (1.6 * e, 1.2 * e);
        let cosd = s.dec_deg.to_radians().cos().max(1e-9);
        let ra = (s.ra_deg + e * normal(rng) * mas_deg / cosd).rem_euclid(360.0);
        let dec = s.dec_deg + e * normal(rng) * mas_deg;
        let pmra = s.pmra + epm * normal(rng);
        let pmdec = s.pmdec + epm * normal(rng);
        let plx = s.parallax_mas + eplx * normal(rng);
        let g = s.g + (0.0005 + 0.002 * 10f64.powf(0.2 * (s.g - 17.0))) * normal(rng);
        let ruwe = if uniform(rng, 0.0, 1.0) < 0.04 {
            uniform(rng, 1.4, 3.0)
        } else {
            1.0 + 0.05 * normal(rng).abs()
        };
        format!(
            "{},{},{:.12},{:.12},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.5},31,{:.3}",
            s.source_id, ref_epoch, ra, dec, e, e, pmra, epm, pmdec, epm, plx, eplx, g, ruwe
        )
    })
    .map_err(|e| match e {
        catalog::Error::Io { path, source } => Error::Io { path, source },
        other => Error::Write {
            path: path.to_path_buf(),
            source: other.into(),
        },
    })
}

/// The simulated catalogue's columns: the archive names, with the motion and parallax errors
/// that a [`catalog::CatalogStar`] does not keep but a reader of the file may want.
const SKY_CSV_COLUMNS: [&str; 15] = [
    "source_id",
    "ref_epoch",
    "ra",
    "dec",
    "ra_error",
    "dec_error",
    "pmra",
    "pmra_error",
    "pmdec",
    "pmdec_error",
    "parallax",
    "parallax_error",
    "phot_g_mean_mag",
    "astrometric_params_solved",
    "ruwe",
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::noise::rng_for;

    #[test]
    fn generated_field_has_the_asked_counts_and_motions() {
        let spec = ClusterSpec::default();
        let (hw, hh) = (214.0, 214.0);
        let stars = generate(&spec, 92.225, 24.333, hw, hh, 60.0, &mut rng_for(4, 0));
        let rad = std::f64::consts::PI / (180.0 * 3600.0);
        let (a0, d0) = (92.225f64.to_radians(), 24.333f64.to_radians());
        let on_frame: Vec<&SkyStar> = stars
            .iter()
            .filter(|s| {
                let (xi, eta) = catalog::projection::project(
                    s.ra_deg.to_radians(),
                    s.dec_deg.to_radians(),
                    a0,
                    d0,
                )
                .unwrap();
                (xi / rad).abs() <= hw && (eta / rad).abs() <= hh
            })
            .collect();
        // Members: exactly 120 on the frame; field stars: 180 in expectation (Poisson 3 sigma).
        let members = on_frame.iter().filter(|s| s.member).count();
        assert_eq!(members, 120);
        let field = on_frame.len() - members;
        assert!(
            (field as f64 - 180.0).abs() < 3.0 * 180f64.sqrt(),
            "{field}"
        );
        let m: Vec<&SkyStar> = stars.iter().filter(|s| s.member).collect();
        let mean_pmra = m.iter().map(|s| s.pmra).sum::<f64>() / m.len() as f64;
        assert!((mean_pmra - 2.3).abs() < 0.05);
        // The luminosity function rises to the faint end; all G inside the range.
        assert!(stars.iter().all(|s| (10.0..=18.5).contains(&s.g)));
        let faint = stars.iter().filter(|s| !s.member && s.g > 17.0).count();
        let bright = stars.iter().filter(|s| !s.member && s.g < 11.5).count();
        assert!(faint > 5 * bright.max(1), "{faint} {bright}");
    }

    #[test]
    fn written_catalogue_reads_back_with_errors_of_the_model() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cat.csv");
        let spec = ClusterSpec {
            n_stars: 500,
            ..Default::default()
        };
        let stars = generate(
            &spec,
            92.225,
            24.333,
            200.0,
            200.0,
            10.0,
            &mut rng_for(2, 0),
        );
        write_gaia_csv(&path, &stars, 2015.5, &mut rng_for(2, 1)).unwrap();
        let (back, epoch) = read(&path).unwrap();
        assert_eq!(epoch, 2015.5);
        assert_eq!(back.len(), stars.len());
        // Normalised position errors have unit rms.
        let mut chi2 = 0.0;
        for (s, b) in stars.iter().zip(&back) {
            assert_eq!(s.source_id, b.source_id);
            let e = position_error_mas(s.g);
            chi2 += ((b.dec_deg - s.dec_deg) * 3.6e6 / e).powi(2);
        }
        let rms = (chi2 / stars.len() as f64).sqrt();
        assert!((rms - 1.0).abs() < 0.1, "{rms}");
    }
}
