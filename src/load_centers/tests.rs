use super::*;

fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).expect("write");
}

#[test]
fn reads_frames_with_mapping_and_frame_table() {
    let dir = tempfile::tempdir().expect("tmp");
    write(
        dir.path(),
        "c.csv",
        "frame,x_pix,y_pix,flux_gauss,q\na,1.5,2.0,100,0\nb,10,20,5e3,1\na,2048.0,3.0,7,0\n",
    );
    write(
        dir.path(),
        "f.csv",
        "frame,ra_center_deg,dec_center_deg,when\nb,10.5,-3.25,2015-04-24T16:00:00\na,11.0,-3.0,2015.31\n",
    );
    let p: Params = toml::from_str(
        r#"path = "c.csv"
columns = { frame = "frame", x = "x_pix", y = "y_pix", flux = "flux_gauss", flags = "q" }
frames_path = "f.csv"
frame_columns = { frame = "frame", ra = "ra_center_deg", dec = "dec_center_deg", epoch = "when" }"#,
    )
    .expect("params");
    let got = run(&p, dir.path()).expect("load");
    assert_eq!(got.frames.len(), 2);
    let a = &got.frames[0];
    assert_eq!(a.name, "a");
    assert_eq!(a.stars.len(), 2);
    assert_eq!(
        (a.stars[0].x, a.stars[0].y, a.stars[0].flux),
        (0.5, 1.0, 100.0)
    );
    assert_eq!(
        (a.ra_deg, a.dec_deg, a.epoch_jyear),
        (Some(11.0), Some(-3.0), Some(2015.31))
    );
    let b = &got.frames[1];
    assert_eq!(b.stars[0].flags, 1);
    assert_eq!(b.centers()[0].flags, 1);
    assert_eq!(a.detections().len(), 2);
    assert_eq!((a.centers()[1].star, a.centers()[1].x), (1, 2047.0));
    // 2015-04-24T16:00 UTC = JD 2457137.1667 -> J2000 + 5592.1667 / 365.25 = J2015.31052
    assert!((b.epoch_jyear.expect("epoch") - 2015.31052).abs() < 1e-5);
    assert_eq!((got.width_px, got.height_px), (2048.0, 20.0));
}

#[test]
fn errors_name_file_column_and_line() {
    let dir = tempfile::tempdir().expect("tmp");
    write(dir.path(), "c.csv", "frame,x,y,flux\na,1,2,3\na,1,oops,3\n");
    let mut p = Params {
        path: "c.csv".into(),
        ..Params::default()
    };
    let e = run(&p, dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("c.csv line 3") && e.contains("`y`") && e.contains("oops"),
        "{e}"
    );
    p.columns.flux = "flux_gauss".into();
    let e = run(&p, dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("no column `flux_gauss`") && e.contains("columns.flux"),
        "{e}"
    );
    let e = run(&Params::default(), dir.path()).unwrap_err();
    assert!(matches!(e, Error::NoPath));
    assert!(toml::from_str::<Params>("path = \"x\"\ncolumn = {}").is_err());
}

/// Issue 15: one broken row (x = 1e12) made the inferred detector 1e12 px wide and every frame
/// fail the match with "no overlap"; it is now an error naming the row.
#[test]
fn a_coordinate_beyond_any_detector_is_refused_naming_its_line() {
    let dir = tempfile::tempdir().expect("tmp");
    write(
        dir.path(),
        "c.csv",
        "frame,x,y,flux\na,10,10,3\na,1e12,30,3\n",
    );
    let p = Params {
        path: "c.csv".into(),
        ..Params::default()
    };
    let e = run(&p, dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("c.csv line 3")
            && e.contains("`x`")
            && e.contains("1e12")
            && e.contains("100000 px"),
        "{e}"
    );
    write(
        dir.path(),
        "c.csv",
        "frame,x,y,flux\na,10,10,3\na,99999,30,3\n",
    );
    assert_eq!(run(&p, dir.path()).unwrap().width_px, 99999.0);
}
