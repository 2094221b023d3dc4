//! Per-frame check plots in the manner of SCAMP's: O-C vectors over the detector, and O-C
//! against magnitude for each axis. PNG through plotters' bitmap backend with an embedded font.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::Error;
use super::font::{self, FAMILY};

/// One star of a check plot: 0-based pixel, magnitude, O-C in mas, and whether the fit kept it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotStar {
    pub x: f64,
    pub y: f64,
    pub mag: f64,
    pub dxi_mas: f64,
    pub deta_mas: f64,
    pub used: bool,
}

/// Writes `<prefix>_vectors.png` and `<prefix>_mag.png`; returns their paths.
pub fn check_plots(
    prefix: &Path,
    title: &str,
    stars: &[PlotStar],
    width_px: f64,
    height_px: f64,
) -> Result<Vec<PathBuf>, Error> {
    let with_suffix = |s: &str| {
        let mut name = prefix
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_default();
        name.push(s);
        prefix.with_file_name(name)
    };
    let vec_path = with_suffix("_vectors.png");
    let mag_path = with_suffix("_mag.png");
    font::ensure_registered();
    vectors(&vec_path, title, stars, width_px, height_px)?;
    versus_mag(&mag_path, title, stars)?;
    Ok(vec![vec_path, mag_path])
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

fn vectors(path: &Path, title: &str, stars: &[PlotStar], w: f64, h: f64) -> Result<(), Error> {
    let e = |x: &dyn std::fmt::Display| plot_error(path, x);
    let root = BitMapBackend::new(path, (900, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let used: Vec<&PlotStar> = stars.iter().filter(|s| s.used).collect();
    let r = rms(used.iter().flat_map(|s| [s.dxi_mas, s.deta_mas])).max(1e-3);
    // Arrows of 3 x rms span 4 % of the frame.
    let px_per_mas = 0.04 * w.max(h) / (3.0 * r);
    let key_mas = (3.0 * r).round().max(1.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{title}: O-C vectors ({} used, rms {:.1} mas)",
                used.len(),
                r
            ),
            (FAMILY, 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..w, 0.0..h)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("x (px, 0-based)")
        .y_desc("y (px)")
        .label_style((FAMILY, 14))
        .light_line_style(TRANSPARENT)
        .draw()
        .map_err(|x| e(&x))?;
    for (used, colour) in [(true, BLUE), (false, RED)] {
        let group: Vec<&PlotStar> = stars.iter().filter(|s| s.used == used).collect();
        let label = if used {
            format!("used in the plate ({})", group.len())
        } else {
            format!("left out by its clipping ({})", group.len())
        };
        let end = |s: &PlotStar| (s.x + s.dxi_mas * px_per_mas, s.y + s.deta_mas * px_per_mas);
        chart
            .draw_series(
                group
                    .iter()
                    .map(|s| PathElement::new(vec![(s.x, s.y), end(s)], colour)),
            )
            .map_err(|x| e(&x))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
        chart
            .draw_series(
                group
                    .iter()
                    .map(|s| Circle::new((s.x, s.y), 1, colour.filled())),
            )
            .map_err(|x| e(&x))?;
    }
    legend(&mut chart, 14).map_err(|x| e(&x))?;
    // Key arrow, bottom left.
    let (kx, ky) = (0.05 * w, 0.04 * h);
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(kx, ky), (kx + key_mas * px_per_mas, ky)],
            BLACK.stroke_width(2),
        )))
        .map_err(|x| e(&x))?;
    chart
        .draw_series(std::iter::once(Text::new(
            format!("{key_mas:.0} mas (xi, eta)"),
            (kx, ky + 0.02 * h),
            (FAMILY, 14),
        )))
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

fn plot_error(path: &Path, x: &dyn std::fmt::Display) -> Error {
    Error::PlatePlot {
        path: path.to_path_buf(),
        message: x.to_string(),
    }
}

fn versus_mag(path: &Path, title: &str, stars: &[PlotStar]) -> Result<(), Error> {
    let e = |x: &dyn std::fmt::Display| plot_error(path, x);
    let root = BitMapBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let finite: Vec<&PlotStar> = stars.iter().filter(|s| s.mag.is_finite()).collect();
    let (mut lo, mut hi) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
            (a.min(s.mag), b.max(s.mag))
        });
    if !(lo.is_finite() && hi > lo) {
        (lo, hi) = (lo.min(0.0), lo.max(0.0) + 1.0);
    }
    let used_rms = rms(stars
        .iter()
        .filter(|s| s.used)
        .flat_map(|s| [s.dxi_mas, s.deta_mas]))
    .max(1e-3);
    let lim = 5.0 * used_rms;
    let panels = root.split_evenly((2, 1));
    for (k, panel) in panels.iter().enumerate() {
        let name = if k == 0 {
            "O-C xi (mas)"
        } else {
            "O-C eta (mas)"
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(
                if k == 0 {
                    format!("{title}: O-C against magnitude")
                } else {
                    String::new()
                },
                (FAMILY, 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(65)
            .build_cartesian_2d(lo..hi, -lim..lim)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("magnitude")
            .y_desc(name)
            .label_style((FAMILY, 13))
            .light_line_style(TRANSPARENT)
            .draw()
            .map_err(|x| e(&x))?;
        for (used, colour, label) in [
            (true, BLUE, "used in the plate"),
            (false, RED, "left out by its clipping"),
        ] {
            let pts = finite.iter().filter(|s| s.used == used).map(|s| {
                let v = if k == 0 { s.dxi_mas } else { s.deta_mas };
                Circle::new((s.mag, v.clamp(-lim, lim)), 2, colour.filled())
            });
            chart
                .draw_series(pts)
                .map_err(|x| e(&x))?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 9, y), 3, colour.filled()));
        }
        if k == 0 {
            legend(&mut chart, 13).map_err(|x| e(&x))?;
        }
    }
    root.present().map_err(|x| e(&x))
}

type Chart<'a> = ChartContext<
    'a,
    BitMapBackend<'a>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The box naming the used and the clipped stars' colours, top right, in both plots.
fn legend<'b>(
    chart: &mut Chart<'b>,
    font_size: u32,
) -> Result<(), DrawingAreaErrorKind<<BitMapBackend<'b> as DrawingBackend>::ErrorType>> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FAMILY, font_size))
        .draw()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_both_pngs() {
        let dir = tempfile::tempdir().expect("tmp");
        let stars: Vec<PlotStar> = (0..200)
            .map(|k| {
                let t = k as f64;
                PlotStar {
                    x: (t * 37.0) % 2048.0,
                    y: (t * 91.0) % 2048.0,
                    mag: 10.0 + (t % 50.0) / 5.0,
                    dxi_mas: 20.0 * (t * 0.7).sin(),
                    deta_mas: 20.0 * (t * 1.3).cos(),
                    used: k % 17 != 0,
                }
            })
            .collect();
        let out = check_plots(
            &dir.path().join("frame01"),
            "frame01",
            &stars,
            2048.0,
            2048.0,
        )
        .expect("plots");
        assert_eq!(out.len(), 2);
        for p in &out {
            let bytes = std::fs::read(p).expect("read");
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
            assert!(
                bytes.len() > 10_000,
                "{} is {} bytes",
                p.display(),
                bytes.len()
            );
        }
        assert!(out[0].ends_with("frame01_vectors.png"));
    }
}
