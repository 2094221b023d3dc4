//! A bounded, seeded fuzz of the readers that take a user's files (issue 15): the pipeline file
//! (parsed and validated), the catalogue (CSV, ECSV, VOTable) and the centroid table. Each case
//! mutates a valid seed file (bytes deleted, lines repeated, tricky tokens put in, the file cut
//! short); every outcome must be a value or an error of one line, never a panic. The case counts
//! are fixed so that CI runs the same cases every time.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

use super::PipelineFile;
use super::error::one_line;
use crate::testkit::real;

const CASES: usize = 400;

/// Tokens that break readers: numbers out of range, quotes, separators, brackets, NUL, non-ASCII.
const TOKENS: [&str; 20] = [
    "nan",
    "-inf",
    "1e999",
    "-1e308",
    "18446744073709551616",
    "\"",
    "'",
    ",",
    "\n",
    "[",
    "]",
    "{",
    "}",
    "=",
    "\0",
    "ü",
    "#",
    " ",
    "0x1F",
    "-",
];

fn mutate(seed: &str, rng: &mut Pcg64) -> String {
    let mut s: Vec<char> = seed.chars().collect();
    for _ in 0..rng.random_range(1..4) {
        if s.is_empty() {
            break;
        }
        let at = rng.random_range(0..s.len());
        match rng.random_range(0..5) {
            0 => {
                let end = (at + rng.random_range(1..12)).min(s.len());
                s.drain(at..end);
            }
            1 => {
                let tok = TOKENS[rng.random_range(0..TOKENS.len())];
                s.splice(at..at, tok.chars());
            }
            2 => {
                let tok = TOKENS[rng.random_range(0..TOKENS.len())];
                s[at] = tok.chars().next().unwrap_or(' ');
            }
            3 => s.truncate(at),
            _ => {
                // A line repeated.
                let text: String = s.iter().collect();
                let lines: Vec<&str> = text.lines().collect();
                if !lines.is_empty() {
                    let k = rng.random_range(0..lines.len());
                    let mut v = lines.clone();
                    v.insert(k, lines[k]);
                    s = v.join("\n").chars().collect();
                }
            }
        }
    }
    s.into_iter().collect()
}

/// Runs `read` on `CASES` mutations of `seed` written to `dir/name`; panics name the case.
fn fuzz(seed: &str, name: &str, salt: u64, read: impl Fn(&Path) -> Result<(), String>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    let mut rng = Pcg64::seed_from_u64(0xF0221 + salt);
    for case in 0..CASES {
        let text = mutate(seed, &mut rng);
        std::fs::write(&path, &text).unwrap();
        let outcome = catch_unwind(AssertUnwindSafe(|| read(&path)));
        match outcome {
            Err(_) => panic!("{name} case {case} panicked on:\n{text}"),
            Ok(Err(msg)) => assert!(!msg.contains('\n'), "{name} case {case}: {msg:?}"),
            Ok(Ok(())) => {}
        }
    }
}

#[test]
fn pipeline_files_never_panic() {
    let seed =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/demo.toml"))
            .unwrap();
    fuzz(&seed, "p.toml", 1, |p| {
        let f = PipelineFile::read(p).map_err(|e| one_line(&e))?;
        super::validate::validate(&f).map_err(|e| one_line(&e))
    });
}

#[test]
fn catalogues_never_panic() {
    let params = crate::catalog::Params {
        five_or_six_param_only: false,
        ref_epoch_jyear: Some(2016.0),
        ..Default::default()
    };
    let read = |p: &Path| {
        crate::catalog::read(p, &params)
            .map(|_| ())
            .map_err(|e| one_line(&e))
    };
    let csv = "source_id,ref_epoch,ra,dec,ra_error,dec_error,pmra,pmdec,phot_g_mean_mag\n\
               1,2016.0,92.2,24.3,0.1,0.1,1.5,-2.0,15.0\n2,2016.0,92.21,24.31,0.2,0.2,,,16.5\n\
               3,2016.0,92.22,24.32,0.1,0.1,0.5,0.5,17.25\n";
    fuzz(csv, "cat.csv", 2, read);
    let ecsv = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/ecsv/refcat2_meta.ecsv"),
    )
    .unwrap();
    fuzz(&ecsv, "cat.ecsv", 3, read);
    let vot = std::fs::read_to_string(real(
        "gaia_format_samples_astroquery/1710099405832VAL-result.vot",
    ))
    .unwrap();
    // The first 6000 characters: the header and a few rows are where the parser branches.
    let vot: String = vot.chars().take(6000).collect();
    fuzz(&vot, "cat.vot", 4, read);
}

#[test]
fn centroid_tables_never_panic() {
    let seed = "frame,x,y,flux,mag,flags\na,10.5,20.25,1000,15.5,0\na,30,40,2000,14.75,\n\
                b,11,21,900,,0\nb,31.5,41.5,1900,14.8,1\n";
    fuzz(seed, "c.csv", 5, |p| {
        let params = crate::load_centers::Params {
            path: p.to_path_buf(),
            columns: crate::load_centers::CenterColumns {
                mag: Some("mag".into()),
                flags: Some("flags".into()),
                ..Default::default()
            },
            ..Default::default()
        };
        crate::load_centers::run(&params, Path::new("/"))
            .map(|_| ())
            .map_err(|e| one_line(&e))
    });
}

/// Random in-range parameter sets (params_check::RANGES, log-uniform over wide ranges) for the
/// per-frame stages, three keys a case, on a small simulated night: each run ends (a watchdog of
/// 120 s) with products or a one-line error, never a panic. The ePSF's keys are in: the builder
/// refuses the corners whose tables would take minutes a frame (ovs 16 with a 255-node kernel and
/// a 20-sigma window), so epsf then fails alone.
#[test]
fn in_range_parameter_sets_never_panic_or_hang() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let p: crate::simulate::Params = toml::from_str(
        "preset = \"ynao-1m-m35\"\nframes = 2\nwidth = 160\nheight = 160\nn_stars = 25\nseed = 8",
    )
    .unwrap();
    crate::simulate::run(&p, &sim).unwrap();
    let keys: Vec<&(&str, &str, f64, f64)> = crate::params_check::RANGES
        .iter()
        .filter(|(s, _, _, _)| ["detect", "center", "match", "plate"].contains(s))
        .collect();
    let mut rng = Pcg64::seed_from_u64(0x9A2A);
    let mut reduced = 0;
    for case in 0..24 {
        let mut stages: std::collections::BTreeMap<&str, String> = Default::default();
        for _ in 0..3 {
            let (section, key, lo, hi) = *keys[rng.random_range(0..keys.len())];
            let u: f64 = rng.random_range(0.0..1.0);
            let v = if lo > 0.0 && hi / lo > 100.0 {
                (lo.ln() + u * (hi.ln() - lo.ln())).exp()
            } else {
                lo + u * (hi - lo)
            };
            let text = if lo.fract() == 0.0 && hi.fract() == 0.0 {
                format!("{key} = {}\n", v.round())
            } else {
                format!("{key} = {v}\n")
            };
            stages.entry(section).or_default().push_str(&text);
        }
        let stage = |name: &str, extra: &str| {
            format!(
                "[[stage]]\nstage = \"{name}\"\n{extra}{}",
                stages.get(name).map_or("", |s| s)
            )
        };
        let text = format!(
            "[input]\nframes = [\"sim/*.fits\"]\ncatalog = \"sim/catalog_gaia.csv\"\n{}{}{}{}",
            stage("detect", ""),
            stage("center", "methods = [\"gauss\", \"epsf\"]\n"),
            stage("match", ""),
            stage("plate", "")
        );
        let path = dir.path().join("p.toml");
        std::fs::write(&path, &text).unwrap();
        let out = dir.path().join(format!("o{case}"));
        let (tx, rx) = std::sync::mpsc::channel();
        let (p2, o2) = (path.clone(), out.clone());
        std::thread::spawn(move || {
            let r = catch_unwind(|| {
                let f = PipelineFile::read(&p2).map_err(|e| one_line(&e))?;
                super::validate::validate(&f).map_err(|e| one_line(&e))?;
                super::runner::run(&f, &o2, Some(1), Default::default(), &Default::default())
                    .map_err(|e| one_line(&e))
            });
            let _ = tx.send(r);
        });
        match rx.recv_timeout(std::time::Duration::from_secs(120)) {
            Err(_) => panic!("case {case} ran past 120 s:\n{text}"),
            Ok(Err(_)) => panic!("case {case} panicked:\n{text}"),
            Ok(Ok(Err(msg))) => assert!(!msg.contains('\n'), "case {case}: {msg:?}"),
            Ok(Ok(Ok(()))) => reduced += usize::from(out.join("centers.csv").is_file()),
        }
    }
    // Not vacuous: most sets are runs, not refusals.
    eprintln!("{reduced} of 24 runs reduced");
    assert!(reduced >= 12, "{reduced} of 24 runs reduced");
}
