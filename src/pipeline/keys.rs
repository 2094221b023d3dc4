//! Units and one-line meanings of every key of the pipeline file, used by `astroplate check`
//! and checked against the parameter structs by a test, so no key goes undocumented.

/// (section or stage, key, unit, meaning).
pub const KEYS: &[(&str, &str, &str, &str)] = &[
    ("run", "name", "", "names the run in outputs and plots"),
    (
        "run",
        "on_frame_error",
        "",
        "\"skip\": log a failed frame and go on; \"fail\": stop the run",
    ),
    (
        "input",
        "frames",
        "",
        "globs or paths of FITS frames, relative to the pipeline file",
    ),
    (
        "input",
        "catalog",
        "",
        "reference catalogue: Gaia archive CSV, ECSV, FITS table or VOTable",
    ),
    (
        "input",
        "epoch",
        "UTC",
        "observation date/time for frames whose header has none",
    ),
    (
        "input",
        "hdu",
        "",
        "HDU number (0 = primary) or EXTNAME; default the first 2-D image",
    ),
    (
        "instrument",
        "scale_arcsec_per_px",
        "arcsec/px",
        "approximate pixel scale",
    ),
    (
        "instrument",
        "ra_deg",
        "deg",
        "pointing RA, or \"hh:mm:ss\"; overrides the header",
    ),
    (
        "instrument",
        "dec_deg",
        "deg",
        "pointing Dec, or \"dd:mm:ss\"; overrides the header",
    ),
    (
        "instrument",
        "gain_e_per_adu",
        "e-/ADU",
        "gain; overrides GAIN",
    ),
    (
        "instrument",
        "read_noise_e",
        "e-",
        "read noise; overrides RDNOISE",
    ),
    (
        "instrument",
        "saturation_adu",
        "ADU",
        "saturation level; overrides SATURATE",
    ),
    (
        "instrument",
        "exptime_s",
        "s",
        "exposure time for frames whose header has none",
    ),
    (
        "output",
        "dir",
        "",
        "output folder, relative to the pipeline file; --out overrides it",
    ),
    (
        "output",
        "plots",
        "",
        "write PNG/SVG plots beside the tables",
    ),
    (
        "premium",
        "g_max",
        "mag",
        "only stars brighter than this Gaia G form pairs",
    ),
    (
        "premium",
        "bin_width_arcsec",
        "arcsec",
        "width of the separation bins",
    ),
    (
        "premium",
        "min_pairs_per_bin",
        "",
        "bins with fewer pairs are not reported",
    ),
    (
        "premium",
        "min_frames",
        "",
        "frames both stars need; 0 = max(5, N_frames/2)",
    ),
    (
        "premium",
        "fit_curve",
        "",
        "fit the logistic precision-premium curve",
    ),
];

/// The unit and meaning of `key` in `section` (a section name or a stage name).
pub fn describe(section: &str, key: &str) -> Option<(&'static str, &'static str)> {
    KEYS.iter()
        .find(|(s, k, _, _)| *s == section && *k == key)
        .map(|(_, _, u, m)| (*u, *m))
}

/// The key tables of docs/pipeline-format.md, one per section or stage, in `KEYS` order.
pub fn markdown() -> String {
    let mut out = String::new();
    let mut current = "";
    for (section, key, unit, meaning) in KEYS {
        if *section != current {
            current = section;
            let title = match *section {
                "run" | "input" | "instrument" | "output" => format!("[{section}]"),
                stage => format!("stage `{stage}`"),
            };
            out.push_str(&format!(
                "\n### {title}\n\n| key | unit | meaning |\n|---|---|---|\n"
            ));
        }
        out.push_str(&format!("| `{key}` | {unit} | {meaning} |\n"));
    }
    out
}
