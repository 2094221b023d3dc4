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
