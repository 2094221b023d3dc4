//! report.html (issue 12): its tables and links from the page's text, and, where Chromium is
//! installed (`.ci/run` installs Debian's `chromium`), the page rendered headless: every image
//! decoded and a screenshot of the size asked for.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::{astroplate, stderr};

const NIGHT: &str = r#"
[run]
name = "report night"
[[stage]]
stage = "simulate"
preset = "ynao-1m-m35"
frames = 6
width = 512
height = 512
n_stars = 80
seed = 8
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss", "epsf"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = 2
[[stage]]
stage = "premium"
g_max = 19.0
bin_width_arcsec = 30.0
min_pairs_per_bin = 10
bootstrap = 20
[output]
plots = true
[instrument]
scale_arcsec_per_px = 0.209
"#;

/// The browser: `ASTROPLATE_CHROMIUM`, else Debian's.
fn chromium() -> Option<PathBuf> {
    let p = std::env::var_os("ASTROPLATE_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    p.is_file().then_some(p)
}

/// Chromium headless with a fresh profile and none of its background connections (the closed
/// network here refuses them).
fn headless(browser: &Path, profile: &Path, args: &[&str]) -> std::process::Output {
    Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .output()
        .expect("chromium starts")
}

/// The rows of the table with this id (the text between its `<tr>`s, header included).
fn table_rows<'a>(html: &'a str, id: &str) -> Vec<&'a str> {
    let start = html
        .find(&format!("<table id=\"{id}\">"))
        .unwrap_or_else(|| panic!("no table {id}"));
    let end = start + html[start..].find("</table>").unwrap();
    html[start..end].split("<tr>").skip(1).collect()
}

#[test]
fn the_report_has_its_tables_links_and_plot_and_renders_in_a_browser() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("night.toml"), NIGHT).unwrap();
    let out = dir.path().join("out");
    let o = astroplate(
        dir.path(),
        &["run", "night.toml", "--out", out.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<h1>report night</h1>"));
    assert!(html.contains("6 frames, 6 reduced, 0 failed"), "{html}");
    let summary = table_rows(&html, "summary");
    assert_eq!(summary.len(), 3, "header, gauss, epsf");
    assert!(
        summary[1].starts_with("<td>gauss</td><td>6</td>"),
        "{}",
        summary[1]
    );
    assert!(
        summary[2].starts_with("<td>epsf</td><td>6</td>"),
        "{}",
        summary[2]
    );
    let frames = table_rows(&html, "frames");
    assert_eq!(frames.len(), 7, "header and 6 frames");
    // Every link is to a file the run wrote; each frame links its O-C plots and its ePSF.
    let mut links = 0;
    for row in &frames[1..] {
        assert!(
            row.contains("gauss_vectors.png") && row.contains("epsf_epsf.png"),
            "{row}"
        );
        for href in row.split("href=\"").skip(1) {
            let rel = &href[..href.find('"').unwrap()];
            assert!(out.join(rel).is_file(), "{rel}");
            links += 1;
        }
    }
    assert!(links >= 6 * 5, "{links} links");
    assert!(html.contains("<img id=\"premium-plot\""));
    assert_eq!(table_rows(&html, "premium").len(), 3);
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no network"
    );

    let Some(browser) = chromium() else {
        eprintln!("skipped: no Chromium at /usr/bin/chromium or ASTROPLATE_CHROMIUM");
        return;
    };
    let page = format!("file://{}", out.join("report.html").display());
    let dom = headless(
        &browser,
        &dir.path().join("profile1"),
        &["--virtual-time-budget=5000", "--dump-dom", &page],
    );
    let dom = String::from_utf8_lossy(&dom.stdout);
    let body = &dom[dom.find("<body").expect("a body in the DOM")..];
    let body = &body[..body.find('>').unwrap()];
    assert!(
        body.contains("data-images=\"1\"") && body.contains("data-images-loaded=\"1\""),
        "{body}"
    );
    let shot = dir.path().join("shot.png");
    let o = headless(
        &browser,
        &dir.path().join("profile2"),
        &[
            "--window-size=1280,1800",
            &format!("--screenshot={}", shot.display()),
            &page,
        ],
    );
    let png = std::fs::read(&shot).unwrap_or_else(|e| panic!("{e}: {}", stderr(&o)));
    // The PNG's IHDR: width and height, big-endian, at bytes 16-24.
    let size = |k: usize| u32::from_be_bytes(png[k..k + 4].try_into().unwrap());
    assert_eq!((size(16), size(20)), (1280, 1800));
    assert!(png.len() > 20_000, "a screenshot of {} bytes", png.len());
}
