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

/// One centroid table and one frame table in every format the catalogue's readers take: the
/// same frames, stars, pointings and epochs come out of each. The FITS centroid table names its
/// frames in a text column, the FITS frame table in a float one (1.0 names frame "1").
#[test]
fn every_table_format_gives_the_same_frames() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    write(
        d,
        "c.csv",
        "frame,x,y,flux,flags\n1,1.5,2.0,100,0\n2,10,20,5e3,1\n1,2048.0,3.0,7,0\n",
    );
    write(
        d,
        "f.csv",
        "frame,ra,dec,epoch\n2,10.5,-3.25,2015.5\n1,11.0,-3.0,2015.31\n",
    );
    write(
        d,
        "c.ecsv",
        "# %ECSV 1.0\n# ---\n# datatype:\n# - {name: frame, datatype: string}\n\
         # - {name: x, unit: pix, datatype: float64}\n# - {name: y, unit: pix, datatype: float64}\n\
         # - {name: flux, datatype: float64}\n# - {name: flags, datatype: int32}\n\
         # meta: !!omap\n# - {observer: 'O''Brien'}\n# schema: astropy-2.0\n\
         frame x y flux flags\n1 1.5 2.0 100 0\n2 10 20 5e3 1\n1 2048.0 3.0 7 0\n",
    );
    let td = |v: &[&str]| {
        v.iter()
            .map(|r| {
                let cells: String = r.split(',').map(|c| format!("<TD>{c}</TD>")).collect();
                format!("<TR>{cells}</TR>")
            })
            .collect::<String>()
    };
    write(
        d,
        "f.vot",
        &format!(
            "<?xml version=\"1.0\"?><VOTABLE version=\"1.4\"><RESOURCE><TABLE>\
             <FIELD name=\"frame\" datatype=\"char\" arraysize=\"*\"/>\
             <FIELD name=\"ra\" datatype=\"double\" unit=\"deg\"/>\
             <FIELD name=\"dec\" datatype=\"double\" unit=\"deg\"/>\
             <FIELD name=\"epoch\" datatype=\"double\"/>\
             <DATA><TABLEDATA>{}</TABLEDATA></DATA></TABLE></RESOURCE></VOTABLE>",
            td(&["2,10.5,-3.25,2015.5", "1,11.0,-3.0,2015.31"])
        ),
    );
    {
        use fitsio::tables::{ColumnDataType, ColumnDescription};
        let _lock = crate::image::fits::cfitsio_lock();
        let col = |name: &str, t: ColumnDataType| {
            ColumnDescription::new(name)
                .with_type(t)
                .create()
                .expect("column")
        };
        let mut f = fitsio::FitsFile::create(d.join("c.fits"))
            .open()
            .expect("create");
        let frame = ColumnDescription::new("FRAME")
            .with_type(ColumnDataType::String)
            .that_repeats(4)
            .create()
            .expect("column");
        let cols = [
            frame,
            col("X", ColumnDataType::Double),
            col("Y", ColumnDataType::Double),
            col("FLUX", ColumnDataType::Double),
            col("FLAGS", ColumnDataType::Int),
        ];
        let hdu = f.create_table("CENTERS", &cols).expect("table");
        let names: Vec<String> = ["1", "2", "1"].iter().map(|s| s.to_string()).collect();
        hdu.write_col(&mut f, "FRAME", &names).expect("frame");
        hdu.write_col(&mut f, "X", &[1.5f64, 10.0, 2048.0])
            .expect("x");
        hdu.write_col(&mut f, "Y", &[2.0f64, 20.0, 3.0]).expect("y");
        hdu.write_col(&mut f, "FLUX", &[100.0f64, 5e3, 7.0])
            .expect("flux");
        hdu.write_col(&mut f, "FLAGS", &[0i32, 1, 0])
            .expect("flags");
        let mut g = fitsio::FitsFile::create(d.join("f.fits"))
            .open()
            .expect("create");
        let cols = [
            col("frame", ColumnDataType::Double),
            col("ra", ColumnDataType::Double),
            col("dec", ColumnDataType::Double),
            col("epoch", ColumnDataType::Double),
        ];
        let hdu = g.create_table("FRAMES", &cols).expect("table");
        hdu.write_col(&mut g, "frame", &[2.0f64, 1.0])
            .expect("frame");
        hdu.write_col(&mut g, "ra", &[10.5f64, 11.0]).expect("ra");
        hdu.write_col(&mut g, "dec", &[-3.25f64, -3.0])
            .expect("dec");
        hdu.write_col(&mut g, "epoch", &[2015.5f64, 2015.31])
            .expect("epoch");
    }
    let load = |c: &str, f: &str| {
        let p: Params = toml::from_str(&format!(
            "path = \"{c}\"\nframes_path = \"{f}\"\ncolumns = {{ flags = \"flags\" }}\n\
             frame_columns = {{ epoch = \"epoch\" }}"
        ))
        .expect("params");
        run(&p, d).unwrap_or_else(|e| panic!("{c} + {f}: {e}"))
    };
    let reference = load("c.csv", "f.csv");
    assert_eq!(reference.frames.len(), 2);
    assert_eq!(reference.frames[0].name, "1");
    assert_eq!(reference.frames[1].stars[0].flags, 1);
    assert_eq!(reference.frames[1].epoch_jyear, Some(2015.5));
    for (c, f) in [
        ("c.ecsv", "f.vot"),
        ("c.fits", "f.fits"),
        ("c.fits", "f.csv"),
    ] {
        assert_eq!(load(c, f), reference, "{c} + {f}");
    }
    // A bad value is named by the row as FITS counts it.
    {
        use fitsio::tables::{ColumnDataType, ColumnDescription};
        let _lock = crate::image::fits::cfitsio_lock();
        let mut f = fitsio::FitsFile::create(d.join("bad.fits"))
            .open()
            .expect("create");
        let cols: Vec<_> = ["frame", "x", "y", "flux"]
            .iter()
            .map(|n| {
                ColumnDescription::new(*n)
                    .with_type(ColumnDataType::Double)
                    .create()
                    .expect("column")
            })
            .collect();
        let hdu = f.create_table("CENTERS", &cols).expect("table");
        for (n, v) in [("frame", [1.0, 1.0]), ("x", [5.0, f64::NAN])] {
            hdu.write_col(&mut f, n, &v).expect("column");
        }
        for n in ["y", "flux"] {
            hdu.write_col(&mut f, n, &[5.0f64, 6.0]).expect("column");
        }
    }
    let p: Params = toml::from_str("path = \"bad.fits\"").expect("params");
    let e = run(&p, d).unwrap_err().to_string();
    assert!(e.contains("bad.fits HDU 1, row 2: column `x`"), "{e}");
}
