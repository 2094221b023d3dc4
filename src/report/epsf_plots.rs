//! Picture of a built ePSF table: log contours over a grey-scale image, for the per-frame
//! products. The table's data products (FITS, counts, log) stay with the builder.

use std::path::Path;

use plotters::prelude::*;

use super::font;

/// An oversampled square table of PSF values, as the picture needs it. Report draws what the
/// stages made and imports none of them, so the ePSF grid comes in through this view.
pub trait NodeTable {
    /// Nodes per axis.
    fn size(&self) -> usize;
    /// Row-major node values.
    fn values(&self) -> &[f64];
    fn half_size_px(&self) -> usize;
    /// Nodes per pixel.
    fn ovs(&self) -> usize;
    /// Offset of node `u` from the centre, pixels.
    fn node_offset(&self, u: usize) -> f64;
}

/// Contours of log10(psi / peak) at -0.5, -1, ..., -4 over a colour image of the same quantity,
/// with its colour bar. Nodes at or below zero (the build's noise in the wings) get a colour of
/// their own, so that they cannot pass for faint signal.
pub fn contour_png(path: &Path, g: &dyn NodeTable, title: &str) -> Result<(), super::Error> {
    font::ensure_registered();
    let n = g.size();
    let vals = g.values();
    let peak = vals
        .iter()
        .copied()
        .fold(f64::MIN, f64::max)
        .max(f64::MIN_POSITIVE);
    let r = g.half_size_px() as f64;
    let e = |x: DrawingAreaErrorKind<_>| super::Error::Draw {
        path: path.to_path_buf(),
        message: x.to_string(),
    };
    let root = BitMapBackend::new(path, (740, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (left, right) = root.split_horizontally(640);
    let mut chart = ChartBuilder::on(&left)
        .caption(title, (font::FAMILY, 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(-r..r, -r..r)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("dx (px)")
        .y_desc("dy (px)")
        .label_style((font::FAMILY, 13))
        .draw()
        .map_err(e)?;
    let h = 0.5 / g.ovs() as f64;
    let lg = |v: f64| (v / peak).max(10f64.powf(LOG_FLOOR)).log10();
    chart
        .draw_series((0..n * n).map(|k| {
            let (u, v) = (k % n, k / n);
            let (x, y) = (g.node_offset(u), g.node_offset(v));
            let colour = if vals[k] > 0.0 {
                viridis((lg(vals[k]) - LOG_FLOOR) / -LOG_FLOOR)
            } else {
                NOT_POSITIVE
            };
            Rectangle::new([(x - h, y - h), (x + h, y + h)], colour.filled())
        }))
        .map_err(e)?;
    let levels: Vec<f64> = (1..=8).map(|k| -0.5 * k as f64).collect();
    let lv: Vec<f64> = vals.iter().map(|&v| lg(v)).collect();
    let mut segs = Vec::new();
    for &level in &levels {
        marching_squares(&lv, n, level, |a, b| {
            let p = |(u, v): (f64, f64)| {
                (
                    (u - (n / 2) as f64) / g.ovs() as f64,
                    (v - (n / 2) as f64) / g.ovs() as f64,
                )
            };
            segs.push((p(a), p(b)));
        });
    }
    chart
        .draw_series(
            segs.iter()
                .map(|&(a, b)| PathElement::new(vec![a, b], BLACK.stroke_width(1))),
        )
        .map_err(e)?;
    colour_bar(&right, title).map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// The faintest level the image tells apart, log10(psi / peak).
const LOG_FLOOR: f64 = -5.0;
/// Nodes at or below zero.
const NOT_POSITIVE: RGBColor = RGBColor(255, 160, 200);

/// A perceptually even map from dark blue (0) to yellow (1), after matplotlib's viridis, so that
/// equal steps in the log read as equal steps in the picture.
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let k = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let mix = |p: f64, q: f64| (p + f * (q - p)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The scale of the image: log10(psi / peak) from the floor to 0, and the colour of nodes at or
/// below zero. `title` only sizes the caption space so that the bar lines up with the image.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut bar = ChartBuilder::on(area)
        .caption(if title.is_empty() { "" } else { " " }, (font::FAMILY, 18))
        .margin(12)
        .margin_left(4)
        .x_label_area_size(36)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..1.0, LOG_FLOOR..0.0)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("log10(psi / peak)")
        .y_labels(6)
        .label_style((font::FAMILY, 12))
        .draw()?;
    let steps = 200;
    bar.draw_series((0..steps).map(|k| {
        let lo = LOG_FLOOR * (1.0 - k as f64 / steps as f64);
        let hi = LOG_FLOOR * (1.0 - (k + 1) as f64 / steps as f64);
        let t = (lo - LOG_FLOOR) / -LOG_FLOOR;
        Rectangle::new([(0.0, lo), (1.0, hi)], viridis(t).filled())
    }))?;
    // The not-positive swatch sits in the x-label space under the bar, named there.
    let (sx, sy) = (44, area.dim_in_pixel().1 as i32 - 30);
    area.draw(&Rectangle::new(
        [(sx, sy), (sx + 14, sy + 14)],
        NOT_POSITIVE.filled(),
    ))?;
    area.draw(&Text::new(
        "<= 0",
        (sx + 18, sy),
        (font::FAMILY, 12).into_font(),
    ))?;
    Ok(())
}

/// Calls `seg` with the end points (in node coordinates) of each contour segment at `level`.
fn marching_squares(v: &[f64], n: usize, level: f64, mut seg: impl FnMut((f64, f64), (f64, f64))) {
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let c = [
                (i as f64, j as f64, v[j * n + i]),
                (i as f64 + 1.0, j as f64, v[j * n + i + 1]),
                (i as f64 + 1.0, j as f64 + 1.0, v[(j + 1) * n + i + 1]),
                (i as f64, j as f64 + 1.0, v[(j + 1) * n + i]),
            ];
            let mut pts = Vec::with_capacity(4);
            for k in 0..4 {
                let (a, b) = (c[k], c[(k + 1) % 4]);
                if (a.2 - level) * (b.2 - level) < 0.0 {
                    let t = (level - a.2) / (b.2 - a.2);
                    pts.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
                }
            }
            if pts.len() >= 2 {
                seg(pts[0], pts[1]);
            }
            if pts.len() == 4 {
                seg(pts[2], pts[3]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4-px Gaussian on a 2x oversampled 15-px table whose far corners went negative.
    struct Table(Vec<f64>);
    const N: usize = 31;
    impl NodeTable for Table {
        fn size(&self) -> usize {
            N
        }
        fn values(&self) -> &[f64] {
            &self.0
        }
        fn half_size_px(&self) -> usize {
            8
        }
        fn ovs(&self) -> usize {
            2
        }
        fn node_offset(&self, u: usize) -> f64 {
            (u as f64 - (N / 2) as f64) / 2.0
        }
    }

    fn table() -> Table {
        let mut v = vec![0.0; N * N];
        for j in 0..N {
            for i in 0..N {
                let (x, y) = ((i as f64 - 15.0) / 2.0, (j as f64 - 15.0) / 2.0);
                v[j * N + i] = (-(x * x + y * y) / (2.0 * 1.7f64.powi(2))).exp();
            }
        }
        for k in [0, N - 1, N * N - N, N * N - 1] {
            v[k] = -1e-4;
        }
        Table(v)
    }

    #[test]
    fn colour_map_runs_from_dark_blue_to_yellow() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(0.5), RGBColor(33, 145, 140));
        assert_eq!(viridis(-3.0), viridis(0.0));
    }

    #[test]
    fn image_shows_peak_floor_and_non_positive_nodes_in_their_own_colours() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("epsf.png");
        contour_png(&path, &table(), "test ePSF").unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (740, 640));
        let count = |c: RGBColor| img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count();
        // Four corner nodes of 1/2 px at about 36 px a pixel, plus the bar's swatch.
        let pink = count(NOT_POSITIVE);
        assert!(pink > 4 * 200, "{pink} pixels of the not-positive colour");
        // The peak and the bar's top are yellow; the floor (the wings below 1e-5) and the bar's
        // bottom are dark blue; nothing in the table area is left white.
        assert!(count(viridis(1.0)) > 100);
        assert!(count(viridis(0.0)) > 1000);
        let (cx, cy) = (340, 330);
        for (dx, dy) in [(0, 0), (150, 0), (0, -150), (-200, 200)] {
            let p = img.get_pixel((cx + dx) as u32, (cy + dy) as u32).0;
            assert_ne!(p, [255, 255, 255], "white at {dx},{dy}");
        }
    }
}
