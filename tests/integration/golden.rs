//! The products of the shipped pipelines against products recorded before a refactoring
//! (issue 9: "behaviour stays as it is").
//!
//! Every file a run writes must be byte-identical to the recorded one, with two exceptions that
//! are compared by value instead:
//! - the four top-level tables (`centers.csv`, `astrometry.csv`, `plates.csv`, `premium.csv`):
//!   text columns exactly, numbers to 1e-9 relative, because a change of linear-algebra backend
//!   may move the last digits of a least-squares solution. "Relative" is to the larger of the
//!   value and the column's largest magnitude: an O-C residual near zero is the difference of
//!   numbers far larger than itself and inherits their last-place rounding (faer against
//!   nalgebra moves such values by up to 2.5e-7 of themselves, a few 1e-9 mas);
//! - each `frames/<frame>/<table>.csv`: it must hold exactly that frame's rows of the top-level
//!   table of this run (so it follows the same rule);
//! - `frames/<frame>/<method>.wcs.fits`: its header cards, numbers to 1e-9 relative (to the larger
//!   of the value and 1: the SIP terms are corrections to terms of order 1).
//!
//! `run.log` is compared with the run's output folder replaced by `OUT`.
//!
//! To record (only when a change is meant to alter the products, and say so in the commit):
//!
//! ```sh
//! ASTROPLATE_RECORD_GOLDEN=1 cargo test --test integration golden
//! ```
//!
//! which rewrites `data/golden/<pipeline>/`: `MANIFEST` (SHA-256 of every product),
//! `<table>.csv.gz` and `wcs_headers.txt`.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::support::*;

const TABLES: [&str; 5] = [
    "centers.csv",
    "astrometry.csv",
    "plates.csv",
    "premium.csv",
    "premium_curve.csv",
];
const RELATIVE_TOLERANCE: f64 = 1e-9;

#[test]
fn demo_products_are_unchanged() {
    check_products("demo", demo_run());
}

#[test]
fn m67_products_are_unchanged() {
    let out = tempfile::tempdir().unwrap();
    let o = astroplate(
        &root(),
        &[
            "run",
            "pipelines/m67-centroids.toml",
            "--out",
            out.path().to_str().unwrap(),
            "--threads",
            "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    check_products("m67", out.path());
}

fn check_products(name: &str, out: &Path) {
    let golden = root().join("data/golden").join(name);
    let products = Products::read(out);
    if std::env::var("ASTROPLATE_RECORD_GOLDEN").as_deref() == Ok("1") {
        products.record(&golden);
        return;
    }
    products.compare(&golden);
}

/// A finished run's files: relative path -> bytes (run.log with the folder replaced).
struct Products {
    files: BTreeMap<String, Vec<u8>>,
}

impl Products {
    fn read(out: &Path) -> Self {
        let mut files = BTreeMap::new();
        for path in walk(out) {
            let rel = path
                .strip_prefix(out)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            let mut bytes = std::fs::read(&path).unwrap();
            if rel == "run.log" {
                let text = String::from_utf8(bytes).unwrap();
                bytes = text.replace(out.to_str().unwrap(), "OUT").into_bytes();
            }
            files.insert(rel, bytes);
        }
        Products { files }
    }

    fn manifest(&self) -> String {
        self.files
            .iter()
            .map(|(k, v)| format!("{}  {k}\n", hex(&Sha256::digest(v))))
            .collect()
    }

    fn wcs_headers(&self) -> String {
        self.files
            .iter()
            .filter(|(k, _)| k.ends_with(".wcs.fits"))
            .map(|(k, v)| format!("# {k}\n{}", header_text(v)))
            .collect()
    }

    fn record(&self, golden: &Path) {
        std::fs::create_dir_all(golden).unwrap();
        std::fs::write(golden.join("MANIFEST"), self.manifest()).unwrap();
        std::fs::write(golden.join("wcs_headers.txt"), self.wcs_headers()).unwrap();
        for t in TABLES {
            if let Some(bytes) = self.files.get(t) {
                let f = std::fs::File::create(golden.join(format!("{t}.gz"))).unwrap();
                let mut gz = flate2::write::GzEncoder::new(f, flate2::Compression::best());
                gz.write_all(bytes).unwrap();
                gz.finish().unwrap();
            }
        }
    }

    fn compare(&self, golden: &Path) {
        let manifest = std::fs::read_to_string(golden.join("MANIFEST")).unwrap_or_else(|e| {
            panic!("{}: {e} (record it: see this test's doc)", golden.display())
        });
        let recorded: BTreeMap<&str, &str> = manifest
            .lines()
            .filter_map(|l| l.split_once("  ").map(|(h, p)| (p, h)))
            .collect();
        let names: Vec<&str> = self.files.keys().map(String::as_str).collect();
        let expected: Vec<&str> = recorded.keys().copied().collect();
        assert_eq!(
            names, expected,
            "the run writes other files than were recorded"
        );
        let golden_wcs = std::fs::read_to_string(golden.join("wcs_headers.txt")).unwrap();
        let golden_wcs = split_headers(&golden_wcs);
        let mut by_value = Vec::new();
        for (rel, bytes) in &self.files {
            if hex(&Sha256::digest(bytes)) == recorded[rel.as_str()] {
                continue;
            }
            let file = rel.rsplit('/').next().unwrap();
            if TABLES.contains(&rel.as_str()) {
                let mut text = String::new();
                let f = std::fs::File::open(golden.join(format!("{rel}.gz"))).unwrap();
                flate2::read::GzDecoder::new(f)
                    .read_to_string(&mut text)
                    .unwrap();
                compare_tables(rel, &text, std::str::from_utf8(bytes).unwrap());
            } else if rel.starts_with("frames/") && TABLES.contains(&file) {
                self.compare_frame_part(rel, file);
            } else if rel.ends_with(".wcs.fits") {
                compare_cards(rel, &golden_wcs[rel.as_str()], &header_text(bytes));
            } else {
                panic!("{rel} differs from the recorded product");
            }
            by_value.push(rel.clone());
        }
        if !by_value.is_empty() {
            eprintln!(
                "{} files equal by value (1e-9 relative), not byte for byte: {by_value:?}",
                by_value.len()
            );
        }
    }

    /// A per-frame part holds exactly its frame's rows of this run's top-level table.
    fn compare_frame_part(&self, rel: &str, table: &str) {
        let frame = rel.split('/').nth(1).unwrap();
        let whole = std::str::from_utf8(&self.files[table]).unwrap();
        let mut lines = whole.lines();
        let header = lines.next().unwrap();
        let mut expected = vec![header];
        expected.extend(lines.filter(|l| l.split(',').next() == Some(frame)));
        let part: Vec<&str> = std::str::from_utf8(&self.files[rel])
            .unwrap()
            .lines()
            .collect();
        assert_eq!(part, expected, "{rel} is not its frame's rows of {table}");
    }
}

fn compare_tables(name: &str, golden: &str, now: &str) {
    let (g, n): (Vec<&str>, Vec<&str>) = (golden.lines().collect(), now.lines().collect());
    assert_eq!(g.len(), n.len(), "{name}: row count");
    let rows = |lines: &[&str]| -> Vec<Vec<String>> {
        lines
            .iter()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let (g, n) = (rows(&g), rows(&n));
    let mut scale = vec![0.0f64; g.first().map_or(0, Vec::len)];
    for row in &g {
        for (s, v) in scale.iter_mut().zip(row) {
            if let Ok(x) = v.parse::<f64>()
                && x.is_finite()
            {
                *s = s.max(x.abs());
            }
        }
    }
    for (k, (a, b)) in g.iter().zip(&n).enumerate() {
        assert_eq!(a.len(), b.len(), "{name} line {}: field count", k + 1);
        for ((x, y), s) in a.iter().zip(b).zip(&scale) {
            assert!(same_value(x, y, *s), "{name} line {}: {x} vs {y}", k + 1);
        }
    }
}

fn compare_cards(name: &str, golden: &str, now: &str) {
    let (g, n): (Vec<&str>, Vec<&str>) = (golden.lines().collect(), now.lines().collect());
    assert_eq!(g.len(), n.len(), "{name}: card count");
    for (a, b) in g.iter().zip(&n) {
        let (ka, va) = a.split_at(a.len().min(10));
        let (kb, vb) = b.split_at(b.len().min(10));
        assert_eq!(ka, kb, "{name}: card order");
        let value = |v: &str| v.split('/').next().unwrap_or("").trim().to_string();
        assert!(
            same_value(&value(va), &value(vb), 1.0),
            "{name}: {a} vs {b}"
        );
    }
}

/// Equal text, or numbers equal to the relative tolerance of the larger of their magnitude and
/// `scale`.
fn same_value(a: &str, b: &str, scale: f64) -> bool {
    if a == b {
        return true;
    }
    match (a.trim().parse::<f64>(), b.trim().parse::<f64>()) {
        (Ok(x), Ok(y)) => {
            (x - y).abs() <= RELATIVE_TOLERANCE * x.abs().max(y.abs()).max(scale)
                || (x.is_nan() && y.is_nan())
        }
        _ => false,
    }
}

/// The header of a FITS file as 80-character lines up to END.
fn header_text(bytes: &[u8]) -> String {
    let mut out = String::new();
    for card in bytes.chunks(80) {
        let line = String::from_utf8_lossy(card);
        let line = line.trim_end();
        out.push_str(line);
        out.push('\n');
        if line == "END" {
            break;
        }
    }
    out
}

fn split_headers(text: &str) -> BTreeMap<&str, String> {
    let mut map: BTreeMap<&str, String> = BTreeMap::new();
    let mut current = None;
    for line in text.lines() {
        if let Some(name) = line.strip_prefix("# ") {
            current = Some(name);
            map.insert(name, String::new());
        } else if let Some(name) = current {
            let s = map.get_mut(name).unwrap();
            s.push_str(line);
            s.push('\n');
        }
    }
    map
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
