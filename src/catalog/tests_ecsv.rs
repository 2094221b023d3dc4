//! ECSV as astropy writes it (tests/reference/ecsv_astropy.py, astropy 8.0.3): wrapped flow
//! mappings, a `meta` block, string and multidimensional columns, masked values.

use super::*;

fn file(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference/ecsv")
        .join(name)
}

#[test]
fn astropy_written_files_with_meta_blocks_are_read() {
    let params = Params {
        ref_epoch_jyear: Some(2015.5),
        five_or_six_param_only: false,
        ..Params::default()
    };
    for name in [
        "refcat2_meta.ecsv",
        "refcat2_meta_comma.ecsv",
        "refcat2_small_meta.ecsv",
    ] {
        let cat = read(&file(name), &params).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(cat.stars.len(), 3, "{name}");
        let ids: Vec<i64> = cat.stars.iter().map(|s| s.source_id).collect();
        assert_eq!(ids, [10001, 10002, 10003], "{name}");
        let s = &cat.stars[0];
        assert_eq!((s.ra_deg, s.dec_deg), (92.2101234567, 24.3011), "{name}");
        assert_eq!((s.pmra_mas_yr, s.pmdec_mas_yr), (Some(1.5), Some(-3.0)));
        assert_eq!(s.g_mag, Some(14.25));
        assert_eq!(
            (s.pmra_error_mas_yr, s.pmdec_error_mas_yr),
            (Some(0.5), Some(0.25))
        );
        assert_eq!(s.ref_epoch_jyear, 2015.5);
        // The masked motion of the third star is no motion, not zero.
        assert!(cat.stars[2].no_pm(), "{name}");
        assert_eq!(cat.stars[2].g_mag, Some(16.75));
    }
}

#[test]
fn a_flow_mapping_wrapped_over_lines_is_one_entry() {
    let yaml = "datatype:\n- {name: RA, unit: deg, datatype: float64, description: 'long, with a comma\n    and more'}\n\
                - {name: Dec,\n    datatype: float64}\nmeta: !!omap\n- {a: 1}\n";
    let h = ecsv::parse_header(yaml).unwrap();
    let names: Vec<&str> = h.columns.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["RA", "Dec"]);
    assert_eq!(h.columns[1].datatype, "float64");
    // An apostrophe in a plain scalar opens no quote; '' in a quoted one is a quote.
    let h = ecsv::parse_header(
        "datatype:\n- {name: G, description: RefCat2's G, datatype: float32}\n- {name: 'a''b', datatype: int64}\n",
    )
    .unwrap();
    assert_eq!(
        (h.columns[0].datatype.as_str(), h.columns[1].name.as_str()),
        ("float32", "a'b")
    );
    let e = ecsv::parse_header("datatype:\n- {name: RA, datatype: float64\n").unwrap_err();
    assert!(e.0.contains("unterminated flow mapping"), "{}", e.0);
}
