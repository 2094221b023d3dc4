//! The differences `compare` tests (docs/premium.md#compare): within a run, each method against
//! the run's reference on the same pairs and frames (the `d_center` columns of premium.csv); across
//! runs, each method's curve against the same method's in another run, bin by bin, where the
//! frames differ and the two bins' errors add.

use serde::Serialize;

use crate::pipeline::rows::PremiumRow;
use crate::premium::signed_sqrt;

/// |z| from which a difference is called significant (about the two-sided 5 % point).
pub const SIGNIFICANT_Z: f64 = 2.0;

#[derive(Debug, Clone, Serialize)]
pub struct DiffRow {
    /// `paired` (same frames) or `unpaired` (another run's frames).
    pub kind: &'static str,
    pub run_a: String,
    pub method_a: String,
    pub run_b: String,
    pub method_b: String,
    pub sep_lo_arcsec: f64,
    pub sep_hi_arcsec: f64,
    /// sqrt((sigma_a^2 - sigma_b^2) / 2), signed: the per-star error b has less than a (mas).
    pub d_center_mas: f64,
    pub d_center_err_mas: f64,
    /// The difference of the squares in standard errors.
    pub z: f64,
    pub significant: bool,
}

pub const DIFF_COLUMNS: &[&str] = &[
    "kind",
    "run_a",
    "method_a",
    "run_b",
    "method_b",
    "sep_lo_arcsec",
    "sep_hi_arcsec",
    "d_center_mas",
    "d_center_err_mas",
    "z",
    "significant",
];

/// Every tested difference of the runs' tables, paired ones first.
pub fn differences(runs: &[(String, Vec<PremiumRow>)]) -> Vec<DiffRow> {
    let mut out = Vec::new();
    for (name, table) in runs {
        for r in table
            .iter()
            .filter(|r| !r.vs_method.is_empty() && r.d_center_z.is_finite())
        {
            out.push(DiffRow {
                kind: "paired",
                run_a: name.clone(),
                method_a: r.vs_method.clone(),
                run_b: name.clone(),
                method_b: r.method.clone(),
                sep_lo_arcsec: r.sep_lo_arcsec,
                sep_hi_arcsec: r.sep_hi_arcsec,
                d_center_mas: r.d_center_mas,
                d_center_err_mas: r.d_center_err_mas,
                z: r.d_center_z,
                significant: r.d_center_z.abs() >= SIGNIFICANT_Z,
            });
        }
    }
    for (i, (name_a, a)) in runs.iter().enumerate() {
        for (name_b, b) in &runs[i + 1..] {
            for ra in a {
                let same = |rb: &&PremiumRow| {
                    rb.method == ra.method
                        && rb.sep_lo_arcsec == ra.sep_lo_arcsec
                        && rb.sep_hi_arcsec == ra.sep_hi_arcsec
                };
                let Some(rb) = b.iter().find(same) else {
                    continue;
                };
                // d^2 = (sa^2 - sb^2) / 2 and its error from the two bins' errors.
                let (sa, sb) = (ra.std_mas, rb.std_mas);
                let d2 = 0.5 * (sa * sa - sb * sb);
                let d2_err =
                    (sa * sa * ra.std_err_mas.powi(2) + sb * sb * rb.std_err_mas.powi(2)).sqrt();
                let d = signed_sqrt(d2);
                let z = d2 / d2_err;
                if !z.is_finite() {
                    continue;
                }
                out.push(DiffRow {
                    kind: "unpaired",
                    run_a: name_a.clone(),
                    method_a: ra.method.clone(),
                    run_b: name_b.clone(),
                    method_b: rb.method.clone(),
                    sep_lo_arcsec: ra.sep_lo_arcsec,
                    sep_hi_arcsec: ra.sep_hi_arcsec,
                    d_center_mas: d,
                    // Near d = 0 the error of a square root is no error at all: z says it.
                    d_center_err_mas: if d == 0.0 {
                        f64::NAN
                    } else {
                        d2_err / (2.0 * d.abs())
                    },
                    z,
                    significant: z.abs() >= SIGNIFICANT_Z,
                });
            }
        }
    }
    out
}

/// One line per tested pair of curves: the first bin tested (the small-separation end, where the
/// centering shows) and how many of its bins are significant.
pub fn summary(rows: &[DiffRow]) -> Vec<String> {
    let mut keys: Vec<(&str, &str, &str, &str, &str)> = Vec::new();
    for r in rows {
        let k = (r.kind, &*r.run_a, &*r.method_a, &*r.run_b, &*r.method_b);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.iter()
        .map(|&(kind, ra, ma, rb, mb)| {
            let of: Vec<&DiffRow> = rows
                .iter()
                .filter(|r| (r.kind, &*r.run_a, &*r.method_a, &*r.run_b, &*r.method_b) == (kind, ra, ma, rb, mb))
                .collect();
            let sig = of.iter().filter(|r| r.significant).count();
            let first = of[0];
            let what = if kind == "paired" {
                format!("{ra}: {mb} against {ma}")
            } else {
                format!("{mb}: {rb} against {ra}")
            };
            format!(
                "{what} ({kind}): d_center {:.2} +- {:.2} mas per star at {:.0}-{:.0}\" (z {:.1}, {}); significant (|z| >= {SIGNIFICANT_Z}) in {sig} of {} bins",
                first.d_center_mas,
                first.d_center_err_mas,
                first.sep_lo_arcsec,
                first.sep_hi_arcsec,
                first.z,
                if first.significant { "significant" } else { "not significant" },
                of.len()
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(method: &str, lo: f64, std: f64, err: f64) -> PremiumRow {
        PremiumRow {
            method: method.into(),
            sep_lo_arcsec: lo,
            sep_hi_arcsec: lo + 10.0,
            n_pairs: 30,
            std_mas: std,
            mean_mas: f64::NAN,
            std_xi_mas: f64::NAN,
            std_eta_mas: f64::NAN,
            std_err_mas: err,
            vs_method: String::new(),
            d_center_mas: f64::NAN,
            d_center_err_mas: f64::NAN,
            d_center_z: f64::NAN,
            std_rho_mas: f64::NAN,
            n_rejected: 0,
        }
    }

    /// A paired row is carried as the run wrote it; an unpaired one is worked from the two bins:
    /// 5.0 +- 0.2 against 4.0 +- 0.2 mas gives d^2 = (25 - 16) / 2 = 4.5 mas^2, its error
    /// sqrt(25 0.04 + 16 0.04) = 1.2806, z = 3.51; 5.0 against 4.9 gives z = 0.35.
    #[test]
    fn paired_rows_are_carried_and_unpaired_ones_computed() {
        let mut epsf = row("epsf", 10.0, 4.8, 0.2);
        epsf.vs_method = "gauss".into();
        epsf.d_center_mas = 1.0;
        epsf.d_center_err_mas = 0.3;
        epsf.d_center_z = 3.3;
        let runs = vec![
            (
                "a".to_string(),
                vec![
                    row("gauss", 10.0, 5.0, 0.2),
                    epsf,
                    row("gauss", 20.0, 5.0, 0.2),
                ],
            ),
            (
                "b".to_string(),
                vec![row("gauss", 10.0, 4.0, 0.2), row("gauss", 20.0, 4.9, 0.2)],
            ),
        ];
        let d = differences(&runs);
        assert_eq!(d.len(), 3, "{d:?}");
        assert_eq!(
            (d[0].kind, d[0].method_a.as_str(), d[0].method_b.as_str()),
            ("paired", "gauss", "epsf")
        );
        assert!(d[0].significant && d[0].d_center_mas == 1.0);
        let (u, v) = (&d[1], &d[2]);
        assert_eq!(
            (u.kind, u.run_a.as_str(), u.run_b.as_str()),
            ("unpaired", "a", "b")
        );
        assert!((u.d_center_mas - 4.5f64.sqrt()).abs() < 1e-12);
        assert!((u.z - 4.5 / 1.64f64.sqrt()).abs() < 1e-12 && u.significant);
        assert!((v.z - 0.495 / (0.04f64 * (25.0 + 24.01)).sqrt()).abs() < 1e-12);
        assert!(!v.significant);
        let lines = summary(&d);
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(
            lines[0].starts_with("a: epsf against gauss (paired)"),
            "{}",
            lines[0]
        );
        assert!(
            lines[1].contains("significant (|z| >= 2) in 1 of 2 bins"),
            "{}",
            lines[1]
        );
    }
}
