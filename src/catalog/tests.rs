//! Reader tests on the real archive files in shared/data/real and on small files made here.

use std::path::{Path, PathBuf};

use super::*;

/// shared/data/real, found by walking up from the crate root (worktree or main checkout).
pub(crate) fn real_data() -> PathBuf {
    let mut dir = Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf();
    loop {
        let cand = dir.join("shared/data/real");
        if cand.is_dir() {
            return cand;
        }
        if !dir.pop() {
            panic!("no shared/data/real above {}", env!("CARGO_MANIFEST_DIR"));
        }
    }
}

fn find(cat: &Catalog, id: i64) -> &CatalogStar {
    cat.stars
        .iter()
        .find(|s| s.source_id == id)
        .unwrap_or_else(|| panic!("source {id} missing"))
}

fn all_rows() -> Params {
    Params {
        five_or_six_param_only: false,
        ..Params::default()
    }
}

#[test]
fn m67_dr3_archive_csv() {
    let path = real_data().join("m67_gaia_dr3_djk272/NGC2682_M67-result.csv");
    let cat = read(&path, &all_rows()).unwrap();
    assert_eq!(cat.stats.rows, 10_718);
    assert_eq!(cat.stars.len(), 10_718);
    // No ref_epoch column: DR3-only columns (has_xp_continuous, *_gspphot) identify J2016.0.
    assert_eq!(cat.ref_epoch_jyear, Some(2016.0));
    // Row 1: 598685936751287040,132.63087291762125,11.147239149336025,,,,,20.907682,...
    let s = find(&cat, 598685936751287040);
    assert_eq!(s.ra_deg, 132.63087291762125);
    assert_eq!(s.dec_deg, 11.147239149336025);
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr, s.parallax_mas, s.ruwe),
        (None, None, None, None)
    );
    assert_eq!(s.g_mag, Some(20.907682));
    assert!(s.no_pm());
    assert_eq!((s.ra_error_mas, s.n_params), (None, None));
    // Row 3: 598676629556420864,132.94658928325603,11.121170643828831,0.6979929706205862,
    //        -12.482857175160404,2.5004654466881657,1.084298,19.337719,...
    let s = find(&cat, 598676629556420864);
    assert_eq!(
        (s.ra_deg, s.dec_deg),
        (132.94658928325603, 11.121170643828831)
    );
    assert_eq!(s.parallax_mas, Some(0.6979929706205862));
    assert_eq!(s.pmra_mas_yr, Some(-12.482857175160404));
    assert_eq!(s.pmdec_mas_yr, Some(2.5004654466881657));
    assert_eq!(s.ruwe, Some(1.084298));
    assert_eq!(s.g_mag, Some(19.337719));
    // README: 9,131 rows have 5-parameter astrometry; the default filter keeps exactly those.
    let cat5 = read(&path, &Params::default()).unwrap();
    assert_eq!(cat5.stars.len(), 9_131);
    assert_eq!(cat5.stats.dropped_solution, 10_718 - 9_131);
    assert!(cat5.stars.iter().all(|s| !s.no_pm()));
}

#[test]
fn dr3_ecsv_from_the_archive() {
    let path = real_data().join("gaia_format_samples_astroquery/1712337806100O-result.ecsv");
    let cat = read(&path, &all_rows()).unwrap();
    assert_eq!(cat.stars.len(), 5);
    assert_eq!(cat.ref_epoch_jyear, Some(2016.0));
    // Data row 1: ...,6636090334814214528,600454163,2016.0,280.0002534562339,0.2534433,-60.00259557514462,
    // 0.25305223,0.05755191318641077,...,-0.1550174111492194,0.3067654,-6.264602096381666,...; G 19.761656,
    // ruwe 1.0521834, astrometric_params_solved empty.
    let s = &cat.stars[0];
    assert_eq!(s.source_id, 6636090334814214528);
    assert_eq!(
        (s.ra_deg, s.dec_deg),
        (280.0002534562339, -60.00259557514462)
    );
    assert_eq!(
        (s.ra_error_mas, s.dec_error_mas),
        (Some(0.2534433), Some(0.25305223))
    );
    assert_eq!(s.parallax_mas, Some(0.05755191318641077));
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr),
        (Some(-0.1550174111492194), Some(-6.264602096381666))
    );
    assert_eq!(s.g_mag, Some(19.761656));
    assert_eq!(s.ruwe, Some(1.0521834));
    assert_eq!(s.n_params, None);
    // Data row 2: a 2-parameter source, its nulls written as nan.
    let s = &cat.stars[1];
    assert_eq!(s.source_id, 6636090339112400000);
    assert_eq!(
        (s.ra_deg, s.dec_deg),
        (279.99329161242713, -59.99985304904723)
    );
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr, s.parallax_mas, s.ruwe),
        (None, None, None, None)
    );
    assert_eq!(s.g_mag, Some(21.066229));
    // The default filter keeps rows 1, 3 and 5, which have proper motions.
    let ids: Vec<i64> = read(&path, &Params::default())
        .unwrap()
        .stars
        .iter()
        .map(|s| s.source_id)
        .collect();
    assert_eq!(
        ids,
        [
            6636090334814214528,
            6636090339113063296,
            6636090334814217600
        ]
    );
}

#[test]
fn dr2_fits_chunks_from_legacypipe() {
    let dir = real_data().join("legacysurvey_decam_cutout_gaia_dr2");
    let a = read(&dir.join("chunk-05483.fits"), &all_rows()).unwrap();
    let b = read(&dir.join("chunk-05611.fits"), &all_rows()).unwrap();
    // README: 894 rows in the two chunks, DR2 at ref_epoch 2015.5, RA 120.83-121.09, Dec 4.87-5.13.
    assert_eq!(a.stars.len() + b.stars.len(), 894);
    assert_eq!(b.stars.len(), 10);
    for cat in [&a, &b] {
        assert_eq!(cat.ref_epoch_jyear, Some(2015.5));
        for s in &cat.stars {
            assert!(
                (120.8..121.1).contains(&s.ra_deg) && (4.8..5.2).contains(&s.dec_deg),
                "{s:?}"
            );
            assert!(
                matches!(s.n_params, Some(2) | Some(5)),
                "DR2 solutions are 2 or 5 parameters: {s:?}"
            );
            assert_eq!(s.n_params == Some(2), s.no_pm(), "{s:?}");
            assert_eq!(s.ruwe, None);
        }
    }
    // Values decoded independently (Python struct on the raw big-endian rows of chunk-05611.fits);
    // the float32 columns appear as their exact double values.
    type Row = (i64, f64, f64, Option<f64>, Option<f64>, f64, f64);
    let rows: [Row; 3] = [
        (
            3094913473122795264,
            121.08947878296934,
            4.872666812387136,
            Some(-3.4702131748199463),
            Some(6.197249412536621),
            20.325420379638672,
            0.7687668204307556,
        ),
        // astrometric_params_solved = 3, pmra/pmdec NaN.
        (
            3094913851080961280,
            121.08519743997684,
            4.879929981961265,
            None,
            None,
            20.859600067138672,
            2.438737154006958,
        ),
        (
            3094913477419504896,
            121.08031476937076,
            4.876681040020479,
            Some(-0.574276864528656),
            Some(-0.6690976619720459),
            16.095523834228516,
            0.04644070565700531,
        ),
    ];
    for (id, ra, dec, pmra, pmdec, g, ra_err) in rows {
        let s = find(&b, id);
        assert_eq!((s.ra_deg, s.dec_deg), (ra, dec));
        assert_eq!((s.pmra_mas_yr, s.pmdec_mas_yr), (pmra, pmdec));
        assert_eq!(s.g_mag, Some(g));
        assert_eq!(s.ra_error_mas, Some(ra_err));
    }
    assert_eq!(find(&b, 3094913851080961280).n_params, Some(2));
    assert_eq!(find(&b, 3094913473122795264).n_params, Some(5));
    // Default filter: astrometric_params_solved 31 only.
    let b5 = read(&dir.join("chunk-05611.fits"), &Params::default()).unwrap();
    assert_eq!(b5.stars.len(), 9);
}
