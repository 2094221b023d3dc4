//! Reader tests on the real archive files in shared/data/real and on small files made here.

use super::*;
use crate::testkit::real;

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
    let path = real("m67_gaia_dr3_djk272/NGC2682_M67-result.csv");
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
    // Saying DR2 for a file with DR3-only columns is refused; DR3 is accepted.
    let dr2 = Params {
        data_release: Some(DataRelease::Dr2),
        ..Params::default()
    };
    let msg = read(&path, &dr2).unwrap_err().to_string();
    assert!(
        msg.contains("NGC2682_M67-result.csv") && msg.contains("J2015.5"),
        "{msg}"
    );
    let dr3 = Params {
        data_release: Some(DataRelease::Dr3),
        ..Params::default()
    };
    assert_eq!(read(&path, &dr3).unwrap().stars.len(), 9_131);
}

#[test]
fn dr3_ecsv_from_the_archive() {
    let path = real("gaia_format_samples_astroquery/1712337806100O-result.ecsv");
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
    // The motion errors and the six correlations of the same row.
    assert_eq!(
        (s.pmra_error_mas_yr, s.pmdec_error_mas_yr),
        (Some(0.3067654), Some(0.2801))
    );
    assert_eq!(
        s.corr,
        Correlations {
            ra_dec: Some(0.11675191),
            ra_pmra: Some(-0.032089595),
            ra_pmdec: Some(0.07498073),
            dec_pmra: Some(0.13110165),
            dec_pmdec: Some(-0.1706862),
            pmra_pmdec: Some(-0.090423584),
        }
    );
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
    // Its motion errors and their correlations are nan; ra_dec_corr is given.
    assert_eq!((s.pmra_error_mas_yr, s.pmdec_error_mas_yr), (None, None));
    assert_eq!(
        s.corr,
        Correlations {
            ra_dec: Some(0.37909248),
            ..Correlations::default()
        }
    );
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
    let dir = real("legacysurvey_decam_cutout_gaia_dr2");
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
    // The chunks have pmra_error and pmdec_error (float32) but no correlations.
    let s = find(&b, 3094913473122795264);
    assert_eq!(
        (s.pmra_error_mas_yr, s.pmdec_error_mas_yr),
        (Some(1.7629077434539795), Some(1.36484956741333))
    );
    assert_eq!(s.corr, Correlations::default());
    let s = find(&b, 3094913851080961280);
    assert_eq!((s.pmra_error_mas_yr, s.pmdec_error_mas_yr), (None, None));
    assert_eq!(find(&b, 3094913473122795264).n_params, Some(5));
    // Default filter: astrometric_params_solved 31 only.
    let b5 = read(&dir.join("chunk-05611.fits"), &Params::default()).unwrap();
    assert_eq!(b5.stars.len(), 9);
}

#[test]
fn dr3_votable_tabledata_from_the_archive() {
    let path = real("gaia_format_samples_astroquery/1710099405832VAL-result.vot");
    let cat = read(&path, &Params::default()).unwrap();
    assert_eq!(cat.stars.len(), 2);
    assert_eq!(cat.ref_epoch_jyear, Some(2016.0));
    // Values as the TD elements give them.
    let s = &cat.stars[0];
    assert_eq!(s.source_id, 4583627001381815936);
    assert_eq!(
        (s.ra_deg, s.dec_deg),
        (268.0676646661466, 26.50748605871529)
    );
    assert_eq!(
        (s.ra_error_mas, s.dec_error_mas),
        (Some(0.020685712), Some(0.026818542))
    );
    assert_eq!(s.parallax_mas, Some(2.3034086430210925));
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr),
        (Some(-8.5440331309214), Some(-27.67299135507808))
    );
    assert_eq!(
        (s.g_mag, s.ruwe, s.n_params),
        (Some(7.0120187), Some(1.0828559), Some(5))
    );
    assert_eq!(
        (s.pmra_error_mas_yr, s.pmdec_error_mas_yr),
        (Some(0.026496228), Some(0.03478686))
    );
    assert_eq!(
        s.corr,
        Correlations {
            ra_dec: Some(0.03970168),
            ra_pmra: Some(-0.0149953645),
            ra_pmdec: Some(-0.09636557),
            dec_pmra: Some(-0.108603135),
            dec_pmdec: Some(-0.09453763),
            pmra_pmdec: Some(0.20764455),
        }
    );
    let s = &cat.stars[1];
    assert_eq!(s.source_id, 5348723816842275584);
    assert_eq!(
        (s.ra_deg, s.dec_deg),
        (171.55081173633306, -51.3606309660715)
    );
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr),
        (Some(-12.518990461622858), Some(2.7709983154619877))
    );
    assert_eq!((s.g_mag, s.ruwe), (Some(7.0179033), Some(1.03767)));

    // The same file with the second row's pmdec emptied and its ref_epoch removed: nulls read as None, the
    // epoch then comes from the COOSYS the ra FIELD references (J2016.0).
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text
        .replacen("<TD>2.7709983154619877</TD>", "<TD></TD>", 1)
        .replacen("<TD>2016.0</TD>", "<TD/>", 2);
    let dir = tempfile::tempdir().unwrap();
    let p2 = dir.path().join("nulls.vot");
    std::fs::write(&p2, text).unwrap();
    let cat = read(&p2, &all_rows()).unwrap();
    assert_eq!(cat.stars[1].pmdec_mas_yr, None);
    assert!(cat.stars[1].no_pm());
    assert_eq!(cat.stars[1].ref_epoch_jyear, 2016.0);
    // A hint that contradicts the declared epoch is refused.
    let dr2 = Params {
        data_release: Some(DataRelease::Dr2),
        ..all_rows()
    };
    assert!(matches!(read(&p2, &dr2), Err(Error::Params { .. })));
}

/// A BINARY2 table written by an independent encoder (Python struct + base64): variable-length char,
/// long, double, float, short with VALUES null = -1, boolean; nulls by the row mask and by NaN.
const BINARY2_VOT: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<VOTABLE version="1.4" xmlns="http://www.ivoa.net/xml/VOTable/v1.3">
<RESOURCE type="results">
<COOSYS ID="GAIADR3" epoch="J2016.0" system="ICRS"/>
<TABLE>
<FIELD name="designation" datatype="char" arraysize="*"/>
<FIELD name="SOURCE_ID" datatype="long"/>
<FIELD name="ref_epoch" datatype="double" unit="yr"/>
<FIELD name="ra" datatype="double" unit="deg" ref="GAIADR3"/>
<FIELD name="dec" datatype="double" unit="deg" ref="GAIADR3"/>
<FIELD name="pmra" datatype="double" unit="mas.yr**-1"/>
<FIELD name="pmdec" datatype="double" unit="mas.yr**-1"/>
<FIELD name="phot_g_mean_mag" datatype="float" unit="mag"/>
<FIELD name="astrometric_params_solved" datatype="short"><VALUES null="-1"/></FIELD>
<FIELD name="flag" datatype="boolean"/>
<FIELD name="ruwe" datatype="float"/>
<DATA><BINARY2><STREAM encoding="base64">
AAAAAAAKR2FpYSBEUjMgMQ3gtrOnZAABQJ+AAAAAAABAVwzMzMzMzUA4TMzMzMzNP/QAAAAAAADA
BAAAAAAAAEFIAAAAH1Q/gUeuBiAAAAALR2FpYSBEUjMgMjIN4Lazp2QAAkCfgAAAAAAAQFcTMzMz
MzNAOGZmZmZmZgAAAAAAAAAAAAAAAAAAAABBpgAAAANGf8AAACEAAAAAAA3gtrOnZAADf/gAAAAA
AABAVxmZmZmZmkA4gAAAAAAAQAgAAAAAAABAEAAAAAAAAAAAAAD//z8/wAAA
</STREAM></BINARY2></DATA>
</TABLE>
</RESOURCE>
</VOTABLE>
"#;

#[test]
fn votable_binary2_with_nulls() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b2.vot");
    std::fs::write(&path, BINARY2_VOT).unwrap();
    let cat = read(&path, &all_rows()).unwrap();
    assert_eq!(cat.stars.len(), 3);
    let s = &cat.stars[0];
    assert_eq!(s.source_id, 1000000000000000001);
    assert_eq!(
        (s.ra_deg, s.dec_deg, s.ref_epoch_jyear),
        (92.2, 24.3, 2016.0)
    );
    assert_eq!((s.pmra_mas_yr, s.pmdec_mas_yr), (Some(1.25), Some(-2.5)));
    assert_eq!((s.g_mag, s.n_params), (Some(12.5), Some(5)));
    assert_eq!(s.ruwe, Some(1.01f32 as f64));
    let s = &cat.stars[1];
    assert_eq!(s.source_id, 1000000000000000002);
    assert_eq!((s.pmra_mas_yr, s.pmdec_mas_yr, s.ruwe), (None, None, None));
    assert_eq!((s.g_mag, s.n_params), (Some(20.75), Some(2)));
    let s = &cat.stars[2];
    assert_eq!(s.source_id, 1000000000000000003);
    // ref_epoch masked: the COOSYS epoch. astrometric_params_solved = -1 is the VALUES null. G masked.
    assert_eq!(
        (s.ref_epoch_jyear, s.n_params, s.g_mag),
        (2016.0, None, None)
    );
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr, s.ruwe),
        (Some(3.0), Some(4.0), Some(1.5))
    );
    // Default filter: row 2 (3 = 2-parameter) goes, row 3 (no params value, has pm) stays.
    let ids: Vec<i64> = read(&path, &Params::default())
        .unwrap()
        .stars
        .iter()
        .map(|s| s.source_id)
        .collect();
    assert_eq!(ids, [1000000000000000001, 1000000000000000003]);

    // Cut the stream inside the third row: the error names the file and the row.
    let cut = BINARY2_VOT.replace(
        "AABAVxmZmZmZmkA4gAAAAAAAQAgAAAAAAABAEAAAAAAAAAAAAAD//z8/wAAA\n",
        "AABAVxmZ\n",
    );
    let p2 = dir.path().join("cut.vot");
    std::fs::write(&p2, cut).unwrap();
    let msg = read(&p2, &all_rows()).unwrap_err().to_string();
    assert!(
        msg.contains("cut.vot") && msg.contains("BINARY2 row 3"),
        "{msg}"
    );
}

#[test]
fn filters_on_m67() {
    // Expected counts from an independent pass over the file (Python csv module).
    let path = real("m67_gaia_dr3_djk272/NGC2682_M67-result.csv");
    let g = Params {
        g_min: Some(12.0),
        g_max: Some(16.0),
        ..all_rows()
    };
    let cat = read(&path, &g).unwrap();
    assert_eq!(cat.stars.len(), 1690);
    assert_eq!(cat.stats.kept_no_pm, 11);
    assert!(
        cat.stars
            .iter()
            .all(|s| s.g_mag.is_some_and(|g| (12.0..=16.0).contains(&g)))
    );
    let g5 = Params {
        five_or_six_param_only: true,
        ..g.clone()
    };
    assert_eq!(read(&path, &g5).unwrap().stars.len(), 1679);
    let ruwe = Params {
        ruwe_max: Some(1.4),
        ..Params::default()
    };
    let cat = read(&path, &ruwe).unwrap();
    assert_eq!(cat.stars.len(), 8776);
    assert_eq!(cat.stats.dropped_ruwe, 9131 - 8776);
    assert!(cat.stars.iter().all(|s| s.ruwe.is_some_and(|r| r < 1.4)));
    let drop = Params {
        no_pm: NoPmPolicy::Drop,
        ..all_rows()
    };
    let cat = read(&path, &drop).unwrap();
    assert_eq!(
        (cat.stars.len(), cat.stats.dropped_no_pm),
        (9131, 10_718 - 9131)
    );
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn refcat_like_columns_and_the_column_map() {
    let dir = tempfile::tempdir().unwrap();
    // VizieR-style names resolve through the built-in candidates (case-insensitive).
    let text = "objid,RA_ICRS,DE_ICRS,e_RA_ICRS,e_DE_ICRS,pmRA,pmDE,Plx,Gmag\n\
                17,92.2250000,24.3330000,0.05,0.06,1.5,-2.5,0.9,14.25\n\
                18,92.2260000,24.3340000,,,,,,15.5\n";
    let p = write(dir.path(), "refcat.csv", text);
    let params = Params {
        data_release: Some(DataRelease::Dr3),
        five_or_six_param_only: false,
        ..Params::default()
    };
    let cat = read(&p, &params).unwrap();
    assert_eq!(cat.stars.len(), 2);
    let s = &cat.stars[0];
    assert_eq!((s.source_id, s.ra_deg, s.dec_deg), (17, 92.225, 24.333));
    assert_eq!((s.ra_error_mas, s.dec_error_mas), (Some(0.05), Some(0.06)));
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr, s.parallax_mas, s.g_mag),
        (Some(1.5), Some(-2.5), Some(0.9), Some(14.25))
    );
    assert_eq!(s.ref_epoch_jyear, 2016.0);
    assert!(cat.stars[1].no_pm());
    // Gaia G is "Gmag"; a lower-case "gmag" (Pan-STARRS g in RefCat2-like tables) is not taken for it.
    let p2 = write(
        dir.path(),
        "ps1.csv",
        "objid,RA_ICRS,DE_ICRS,gmag,Gmag\n1,1.0,2.0,17.5,16.25\n",
    );
    assert_eq!(read(&p2, &params).unwrap().stars[0].g_mag, Some(16.25));
    let p2 = write(
        dir.path(),
        "ps1only.csv",
        "objid,RA_ICRS,DE_ICRS,gmag\n1,1.0,2.0,17.5\n",
    );
    assert_eq!(read(&p2, &params).unwrap().stars[0].g_mag, None);
    // Without an epoch anywhere, reading fails and says what to set.
    let msg = read(&p, &Params::default()).unwrap_err().to_string();
    assert!(
        msg.contains("refcat.csv") && msg.contains("data_release"),
        "{msg}"
    );

    // Arbitrary names through the mapping, e.g. from the pipeline file.
    let text = "ID,RAdeg,DEdeg,pmx,pmy,mag,ep\n5,10.0,-5.0,3.0,4.0,12.0,2015.5\n";
    let p = write(dir.path(), "other.csv", text);
    let toml_text = r#"
        five_or_six_param_only = false
        columns = { source_id = "ID", ra = "RAdeg", dec = "DEdeg", pmra = "pmx", pmdec = "pmy", g_mag = "mag", ref_epoch = "ep" }
    "#;
    let params: Params = toml::from_str(toml_text).unwrap();
    let cat = read(&p, &params).unwrap();
    let s = &cat.stars[0];
    assert_eq!(
        (s.source_id, s.ra_deg, s.dec_deg, s.ref_epoch_jyear),
        (5, 10.0, -5.0, 2015.5)
    );
    assert_eq!(
        (s.pmra_mas_yr, s.pmdec_mas_yr, s.g_mag),
        (Some(3.0), Some(4.0), Some(12.0))
    );
    // A mapped name that is not in the file is an error naming the file and the column.
    let bad: Params = toml::from_str("columns = { ra = \"RA_J2000\" }").unwrap();
    let msg = read(&p, &bad).unwrap_err().to_string();
    assert!(
        msg.contains("other.csv") && msg.contains("RA_J2000"),
        "{msg}"
    );
    // Unknown keys are refused.
    assert!(toml::from_str::<Params>("g_mx = 3").is_err());
    assert!(toml::from_str::<Params>("columns = { Ra = \"x\" }").is_err());
    assert!(toml::from_str::<Params>("no_pm = \"ignore\"").is_err());
    let p: Params =
        toml::from_str("no_pm = \"drop\"\ndata_release = \"edr3\"\nformat = \"votable\"").unwrap();
    assert_eq!(
        (p.no_pm, p.data_release, p.format),
        (NoPmPolicy::Drop, Some(DataRelease::Edr3), Format::Votable)
    );
}

#[test]
fn malformed_files_name_the_file_row_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let head = "source_id,ref_epoch,ra,dec,pmra,pmdec,phot_g_mean_mag\n";
    let good = "1,2016.0,10.0,20.0,1.0,2.0,15.0\n";
    let ecsv = "# %ECSV 1.0\n# ---\n# delimiter: ','\n# datatype:\n# - {name: source_id, datatype: int64}\n\
                # - {name: ra, unit: deg, datatype: float64}\n# - {name: dec, unit: deg, datatype: float64}\n\
                # - {name: ref_epoch, unit: yr, datatype: float64}\n";
    let vot = "<VOTABLE><RESOURCE><TABLE><FIELD name=\"source_id\" datatype=\"long\"/>\
               <FIELD name=\"ra\" datatype=\"double\"/><FIELD name=\"dec\" datatype=\"double\"/>\
               <FIELD name=\"ref_epoch\" datatype=\"double\"/><DATA><TABLEDATA>\n\
               <TR><TD>1</TD><TD>2</TD><TD>3</TD><TD>2016</TD></TR>\n\
               <TR><TD>1</TD><TD>2</TD><TD>2016</TD></TR>\n</TABLEDATA></DATA></TABLE></RESOURCE></VOTABLE>";
    let (strict, all) = (Params::default(), all_rows());
    // (file, content, params, what the message must name besides the file)
    let cases: [(&str, String, &Params, &[&str]); 12] = [
        // Row 3 has a field too few.
        (
            "short_row.csv",
            format!("{head}{good}{good}2,2016.0,10.0,20.0,1.0,2.0\n"),
            &strict,
            &["line 4", "data row 3"],
        ),
        // A non-number in pmdec on data row 2.
        (
            "bad_value.csv",
            format!("{head}{good}3,2016.0,10.0,20.0,1.0,abc,15.0\n"),
            &strict,
            &["data row 2", "'pmdec'", "abc"],
        ),
        // A null position.
        (
            "null_ra.csv",
            format!("{head}4,2016.0,,20.0,1.0,2.0,15.0\n"),
            &strict,
            &["data row 1", "'ra'"],
        ),
        // A missing required column.
        (
            "no_dec.csv",
            "source_id,ra\n1,2\n".into(),
            &strict,
            &["dec"],
        ),
        // ECSV: a header row that does not repeat the declared columns.
        (
            "h.ecsv",
            format!("{ecsv}source_id,ra,decl,ref_epoch\n1,2,3,2016\n"),
            &all,
            &["line 9"],
        ),
        (
            "r.ecsv",
            format!("{ecsv}source_id,ra,dec,ref_epoch\n1,2,3,2016\n1,2,x,2016\n"),
            &all,
            &["line 11 (data row 2)", "'dec'"],
        ),
        // A float source_id.
        (
            "f.ecsv",
            format!(
                "{}source_id,ra,dec,ref_epoch\n",
                ecsv.replace("source_id, datatype: int64", "source_id, datatype: float64")
            ),
            &all,
            &["floating point"],
        ),
        // A unit that is not what the column should hold.
        (
            "u.ecsv",
            format!(
                "{}source_id,ra,dec,ref_epoch\n",
                ecsv.replace("name: ra, unit: deg", "name: ra, unit: h")
            ),
            &all,
            &["unit 'h'"],
        ),
        // VOTable TABLEDATA with a missing TD in row 2.
        (
            "t.vot",
            vot.into(),
            &all,
            &["TABLEDATA row 2 (line 3)", "3 TD cells"],
        ),
        // Not a FITS file, but named like one.
        ("x.fits", "hello".into(), &all, &[]),
        // One source_id twice (issue 15): the premium would pair the two as one star.
        (
            "dup.csv",
            format!("{head}{good}2,2016.0,10.1,20.0,1.0,2.0,15.0\n{good}"),
            &strict,
            &[
                "source_id 1 is given twice",
                "stars 1 and 3 of those the selection kept",
            ],
        ),
        // A header and no rows: said as such, not as a selection that kept nothing.
        (
            "empty.csv",
            head.to_string(),
            &strict,
            &["the file has no data rows"],
        ),
    ];
    for (name, text, params, parts) in cases {
        let p = write(dir.path(), name, &text);
        let msg = read(&p, params).unwrap_err().to_string();
        for part in [name].iter().chain(parts) {
            assert!(msg.contains(part), "{name}: no '{part}' in {msg}");
        }
    }
    // A missing file.
    let msg = read(&dir.path().join("absent.csv"), &all)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("absent.csv"), "{msg}");
}

#[test]
fn format_detection_by_extension_and_content() {
    let dir = tempfile::tempdir().unwrap();
    let ecsv = std::fs::read_to_string(real(
        "gaia_format_samples_astroquery/1712337806100O-result.ecsv",
    ))
    .unwrap();
    // ECSV saved as .csv, and with no extension at all.
    for name in ["saved_as.csv", "noext"] {
        let p = write(dir.path(), name, &ecsv);
        assert_eq!(read(&p, &all_rows()).unwrap().stars.len(), 5, "{name}");
    }
    let vot = std::fs::read_to_string(real(
        "gaia_format_samples_astroquery/1710099405832VAL-result.vot",
    ))
    .unwrap();
    let p = write(dir.path(), "votable_no_ext", &vot);
    assert_eq!(read(&p, &all_rows()).unwrap().stars.len(), 2);
    let fits = real("legacysurvey_decam_cutout_gaia_dr2/chunk-05611.fits");
    let p = dir.path().join("chunk.dat");
    std::fs::copy(&fits, &p).unwrap();
    assert_eq!(read(&p, &all_rows()).unwrap().stars.len(), 10);
}

#[test]
fn epoch_propagation_and_projection_of_a_catalogue() {
    let dir = tempfile::tempdir().unwrap();
    // Star 1 moves 100 mas/yr north; star 2 has no proper motion; star 3 is at the other side of the sky.
    let text = "source_id,ref_epoch,ra,dec,pmra,pmdec\n\
                1,2015.5,92.225,24.333,0.0,100.0\n\
                2,2015.5,92.235,24.333,,\n\
                3,2015.5,272.225,-24.333,0.0,0.0\n";
    let p = write(dir.path(), "m.csv", text);
    let cat = read(&p, &all_rows()).unwrap();
    assert_eq!(cat.ref_epoch_jyear, Some(2015.5));
    let pos = cat.at_epoch(2011.1);
    // dt = -4.4 yr: 440 mas south.
    assert!((pos[0].1 - (24.333 - 0.44 / 3600.0)).abs() < 1e-12);
    assert!((pos[0].0 - 92.225).abs() < 1e-12);
    assert_eq!(pos[1], (92.235, 24.333));
    let (a0, d0) = (92.225_f64.to_radians(), 24.333_f64.to_radians());
    let xy = cat.project(a0, d0, 2011.1);
    let mas = propagate::MAS_TO_RAD;
    assert!(
        xy[0].0.abs() < 1e-15 && (xy[0].1 / mas + 440.0).abs() < 1e-6,
        "{:?}",
        xy[0]
    );
    // 0.01 deg of RA at dec 24.333: xi = 36000 mas * cos(dec) to first order.
    assert!((xy[1].0 / mas - 36000.0 * 24.333_f64.to_radians().cos()).abs() < 0.1);
    assert!(xy[2].0.is_nan() && xy[2].1.is_nan());
}

#[test]
fn params_serialise_for_the_resolved_pipeline_file() {
    let p = Params {
        g_max: Some(18.0),
        data_release: Some(DataRelease::Dr2),
        columns: ColumnMap {
            g_mag: Some("Gmag".into()),
            ..ColumnMap::default()
        },
        ..Params::default()
    };
    let text = toml::to_string(&p).unwrap();
    let back: Params = toml::from_str(&text).unwrap();
    assert_eq!(back, p, "{text}");
    assert_eq!(toml::from_str::<Params>("").unwrap(), Params::default());
}

/// A star with round errors for the hand computation of its covariance at another epoch.
fn errors_star() -> CatalogStar {
    CatalogStar {
        ra_error_mas: Some(1.0),
        dec_error_mas: Some(2.0),
        pmra_mas_yr: Some(3.0),
        pmdec_mas_yr: Some(-4.0),
        pmra_error_mas_yr: Some(0.5),
        pmdec_error_mas_yr: Some(0.25),
        corr: Correlations {
            ra_dec: Some(0.5),
            ra_pmra: Some(0.2),
            ra_pmdec: Some(-0.4),
            dec_pmra: Some(0.3),
            dec_pmdec: Some(0.3),
            pmra_pmdec: Some(-0.5),
        },
        g_mag: Some(15.0),
        n_params: Some(5),
        ..CatalogStar::new(1, 10.0, 20.0, 2016.0)
    }
}

#[test]
fn position_covariance_at_the_epoch_by_hand() {
    let s = errors_star();
    // dt = 2012 - 2016 = -4 yr. By hand, C(t) = C_pos + dt (C_pos,pm + C_pm,pos) + dt^2 C_pm:
    //   C_aa = 1^2 + 2 (-4) (0.2 x 1 x 0.5) + 16 x 0.5^2                  = 1 - 0.8 + 4  = 4.2
    //   C_dd = 2^2 + 2 (-4) (0.3 x 2 x 0.25) + 16 x 0.25^2                = 4 - 1.2 + 1  = 3.8
    //   C_ad = 0.5 x 1 x 2 + (-4) (-0.4 x 1 x 0.25 + 0.3 x 2 x 0.5) + 16 (-0.5 x 0.5 x 0.25)
    //        = 1 - 0.8 - 1 = -0.8
    let c = s.position_covariance_mas2(2012.0).expect("errors");
    let want = [[4.2, -0.8], [-0.8, 3.8]];
    for i in 0..2 {
        for j in 0..2 {
            assert!(
                (c[i][j] - want[i][j]).abs() < 1e-12,
                "C[{i}][{j}] = {}",
                c[i][j]
            );
        }
    }
    // The same as J S J^T with S the 4 x 4 covariance of (ra*, dec, pmra, pmdec) and
    // J = [[1, 0, dt, 0], [0, 1, 0, dt]], at another epoch.
    let sig = [1.0, 2.0, 0.5, 0.25];
    let rho = [
        [1.0, 0.5, 0.2, -0.4],
        [0.5, 1.0, 0.3, 0.3],
        [0.2, 0.3, 1.0, -0.5],
        [-0.4, 0.3, -0.5, 1.0],
    ];
    let dt = 2011.3 - 2016.0;
    let jm = [[1.0, 0.0, dt, 0.0], [0.0, 1.0, 0.0, dt]];
    let c = s.position_covariance_mas2(2011.3).expect("errors");
    for i in 0..2 {
        for j in 0..2 {
            let mut v = 0.0;
            for p in 0..4 {
                for q in 0..4 {
                    v += jm[i][p] * sig[p] * rho[p][q] * sig[q] * jm[j][q];
                }
            }
            assert!(
                (c[i][j] - v).abs() < 1e-12,
                "C[{i}][{j}] {} vs {v}",
                c[i][j]
            );
        }
    }
    // At the catalogue epoch: the position's own covariance.
    assert_eq!(
        s.position_covariance_mas2(2016.0),
        Some([[1.0, 1.0], [1.0, 4.0]])
    );
    // Without motion errors the position's error stays (the file says nothing of the motion's).
    let mut no_pm_err = s.clone();
    no_pm_err.pmra_error_mas_yr = None;
    no_pm_err.pmdec_error_mas_yr = None;
    assert_eq!(
        no_pm_err.position_covariance_mas2(2012.0),
        Some([[1.0, 1.0], [1.0, 4.0]])
    );
    // Without a proper motion (pm taken as 0): the unknown motion, 5 mas/yr per axis over
    // |dt| = 4 yr, adds 400 mas^2 on each axis to the position's own covariance.
    let mut no_pm = s.clone();
    no_pm.pmra_mas_yr = None;
    no_pm.pmra_error_mas_yr = None;
    no_pm.pmdec_error_mas_yr = None;
    assert_eq!(
        no_pm.position_covariance_mas2(2012.0),
        Some([[401.0, 1.0], [1.0, 404.0]])
    );
    // Without position errors: None.
    let mut none = s;
    none.dec_error_mas = None;
    assert_eq!(none.position_covariance_mas2(2012.0), None);
}

#[test]
fn correlations_outside_minus_one_to_one_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "bad_corr.csv",
        "source_id,ra,dec,ref_epoch,pmra,pmdec,ra_dec_corr\n1,10,20,2016.0,1,1,1.5\n",
    );
    let msg = read(&p, &Params::default()).unwrap_err().to_string();
    assert!(
        msg.contains("ra_dec_corr") && msg.contains("outside [-1, 1]"),
        "{msg}"
    );
}
