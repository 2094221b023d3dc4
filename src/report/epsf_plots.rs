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

/// Contours of log10(psi / peak) at -0.5, -1, ..., -4 over a grey-scale image of the table.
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
    let root = BitMapBackend::new(path, (640, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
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
    let lg = |v: f64| (v / peak).max(1e-5).log10();
    chart
        .draw_series((0..n * n).map(|k| {
            let (u, v) = (k % n, k / n);
            let (x, y) = (g.node_offset(u), g.node_offset(v));
            let t = ((lg(vals[k]) + 5.0) / 5.0).clamp(0.0, 1.0);
            let c = (255.0 * (1.0 - t)) as u8;
            Rectangle::new([(x - h, y - h), (x + h, y + h)], RGBColor(c, c, c).filled())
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
                .map(|&(a, b)| PathElement::new(vec![a, b], RED.stroke_width(1))),
        )
        .map_err(e)?;
    root.present().map_err(e)?;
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
