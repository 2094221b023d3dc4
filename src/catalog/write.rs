//! Writes stars in the Gaia archive's CSV layout, the format `astroplate simulate` uses for the catalogue of a
//! simulated sky (docs/products.md), so that [`super::read`] reads it back unchanged.

use std::io::Write;
use std::path::Path;

use super::{CatalogStar, Error};

/// The header written, in Gaia archive column names and order.
pub const GAIA_CSV_COLUMNS: [&str; 20] = [
    "source_id",
    "ref_epoch",
    "ra",
    "ra_error",
    "dec",
    "dec_error",
    "parallax",
    "pmra",
    "pmra_error",
    "pmdec",
    "pmdec_error",
    "ra_dec_corr",
    "ra_pmra_corr",
    "ra_pmdec_corr",
    "dec_pmra_corr",
    "dec_pmdec_corr",
    "pmra_pmdec_corr",
    "phot_g_mean_mag",
    "astrometric_params_solved",
    "ruwe",
];

/// Writes `stars` as Gaia archive CSV. Numbers use the shortest form that reads back to the same f64;
/// nulls are empty fields. `n_params` is written as the Gaia bit mask (2 -> 3, 5 -> 31, 6 -> 95).
pub fn write_gaia_csv(path: &Path, stars: &[CatalogStar]) -> Result<(), Error> {
    let opt = |v: Option<f64>| v.map(|x| format!("{x:?}")).unwrap_or_default();
    write_gaia_lines(path, &GAIA_CSV_COLUMNS, stars, |s| {
        let mask = s.n_params.map(|n| match n {
            2 => "3".to_string(),
            5 => "31".to_string(),
            6 => "95".to_string(),
            // Any other count: the lowest n bits, which reads back as n.
            n => ((1u64 << n.min(63)) - 1).to_string(),
        });
        let c = &s.corr;
        let fields = [
            s.source_id.to_string(),
            format!("{:?}", s.ref_epoch_jyear),
            format!("{:?}", s.ra_deg),
            opt(s.ra_error_mas),
            format!("{:?}", s.dec_deg),
            opt(s.dec_error_mas),
            opt(s.parallax_mas),
            opt(s.pmra_mas_yr),
            opt(s.pmra_error_mas_yr),
            opt(s.pmdec_mas_yr),
            opt(s.pmdec_error_mas_yr),
            opt(c.ra_dec),
            opt(c.ra_pmra),
            opt(c.ra_pmdec),
            opt(c.dec_pmra),
            opt(c.dec_pmdec),
            opt(c.pmra_pmdec),
            opt(s.g_mag),
            mask.unwrap_or_default(),
            opt(s.ruwe),
        ];
        fields.join(",")
    })
}

/// Writes a CSV in the Gaia archive's form: a header of archive column names, then one line per
/// row as `line` formats it (fields joined by commas, no newline). For tables whose columns are
/// not those of [`CatalogStar`], such as a simulated sky that also carries motion errors; rows
/// are formatted in order, so `line` may draw from a random stream.
pub fn write_gaia_lines<T>(
    path: &Path,
    columns: &[&str],
    rows: &[T],
    mut line: impl FnMut(&T) -> String,
) -> Result<(), Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "{}", columns.join(",")).map_err(io)?;
    for r in rows {
        writeln!(w, "{}", line(r)).map_err(io)?;
    }
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::{Params, read};

    #[test]
    fn round_trip_is_exact() {
        let stars = vec![
            CatalogStar {
                source_id: 3094913473122795264,
                ra_deg: 92.225_123_456_789,
                dec_deg: 24.333_000_000_001,
                ra_error_mas: Some(0.0206857),
                dec_error_mas: Some(0.1),
                pmra_mas_yr: Some(-1.0 / 3.0),
                pmdec_mas_yr: Some(2.5e-7),
                pmra_error_mas_yr: Some(0.031),
                pmdec_error_mas_yr: Some(0.029),
                corr: crate::catalog::Correlations {
                    ra_dec: Some(0.125),
                    ra_pmra: Some(-0.4),
                    ra_pmdec: None,
                    dec_pmra: Some(0.01),
                    dec_pmdec: Some(-1.0),
                    pmra_pmdec: Some(1.0),
                },
                parallax_mas: Some(1.1),
                g_mag: Some(13.999999999999998),
                ref_epoch_jyear: 2016.0,
                n_params: Some(5),
                ruwe: Some(1.01),
            },
            CatalogStar {
                n_params: Some(2),
                ..CatalogStar::new(-1, 0.0, -89.99, 2015.5)
            },
        ];
        let mut six = stars[0].clone();
        six.source_id = 7;
        six.n_params = Some(6);
        let mut stars = stars;
        stars.push(six);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sim.csv");
        write_gaia_csv(&path, &stars).unwrap();
        let all = Params {
            five_or_six_param_only: false,
            ..Params::default()
        };
        let back = read(&path, &all).unwrap();
        assert_eq!(back.stars, stars);
        assert_eq!(back.ref_epoch_jyear, None);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with(
                "source_id,ref_epoch,ra,ra_error,dec,dec_error,parallax,pmra,pmra_error,pmdec,pmdec_error,ra_dec_corr,"
            )
        );
        assert!(
            text.contains("\n-1,2015.5,0.0,,-89.99,,,,,,,,,,,,,,3,\n"),
            "{text}"
        );
    }
}
