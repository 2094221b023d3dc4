//! The fitting window S of docs/method/centering.md#fitting-window: the pixels whose centres lie within R_f of the current
//! centre estimate (boundary included), with the weights of the chosen mode.

use super::Pixel;
use crate::image::Image;

/// How pixels are weighted in the least-squares objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// w = 1 (the paper's Eq. 2).
    Unit,
    /// w = 1 / max(M, 1) with M the raw count level, pedestal included (the paper's Eq. 1).
    #[default]
    Counts,
    /// w = 1 / V with V the model's expected variance, refreshed every iteration.
    Model,
}

impl Weighting {
    /// The name the pipeline file and the products use.
    pub fn name(self) -> &'static str {
        match self {
            Weighting::Unit => "unit",
            Weighting::Counts => "counts",
            Weighting::Model => "model",
        }
    }
}

/// What gathering a window found besides the pixels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WindowInfo {
    /// Part of the disc lies outside the frame.
    pub leaves_frame: bool,
    /// Pixels of the disc that are masked (left out of `out`).
    pub masked: usize,
}

/// Fills `out` with the unmasked pixels of the disc of `radius_px` about (xc, yc). Weights are
/// 1 for `Unit` and `Model` (the model supplies its own), 1/max(M, 1) for `Counts`.
pub fn gather(
    image: &Image,
    xc: f64,
    yc: f64,
    radius_px: f64,
    weighting: Weighting,
    out: &mut Vec<Pixel>,
) -> WindowInfo {
    out.clear();
    let mut info = WindowInfo::default();
    let (w, h) = (image.width as i64, image.height as i64);
    for (i, j, _, _) in disc(xc, yc, radius_px) {
        if i < 0 || j < 0 || i >= w || j >= h {
            info.leaves_frame = true;
            continue;
        }
        let (iu, ju) = (i as usize, j as usize);
        if image.is_masked(iu, ju) {
            info.masked += 1;
            continue;
        }
        let value = image.get(iu, ju);
        let weight = match weighting {
            Weighting::Unit | Weighting::Model => 1.0,
            Weighting::Counts => 1.0 / value.max(1.0),
        };
        out.push(Pixel {
            x: i as f64,
            y: j as f64,
            value,
            weight,
        });
    }
    info
}

/// The pixels (i, j) whose centres lie within `radius_px` of (xc, yc), row by row, each with its
/// offset (dx, dy) from (xc, yc): the disc every fitting window and its bound sum over.
pub fn disc(xc: f64, yc: f64, radius_px: f64) -> impl Iterator<Item = (i64, i64, f64, f64)> {
    let r2 = radius_px * radius_px;
    let (i0, i1) = (
        (xc - radius_px).ceil() as i64,
        (xc + radius_px).floor() as i64,
    );
    let (j0, j1) = (
        (yc - radius_px).ceil() as i64,
        (yc + radius_px).floor() as i64,
    );
    (j0..=j1).flat_map(move |j| {
        let dy = j as f64 - yc;
        (i0..=i1).filter_map(move |i| {
            let dx = i as f64 - xc;
            if dx * dx + dy * dy > r2 {
                None
            } else {
                Some((i, j, dx, dy))
            }
        })
    })
}

/// The set S changes when a pixel enters or leaves the disc; comparing the pixel lists is
/// enough, since both are produced in the same scan order.
pub fn same_pixels(a: &[Pixel], b: &[Pixel]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.x == q.x && p.y == q.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disc_of_radius_7_5_has_177_pixels() {
        // docs/method/simulation.md#stopping-rule: 177 pixels inside R_f = 2.5 * 3 about a pixel centre.
        let img = Image::filled(64, 64, 1000.0);
        let mut px = Vec::new();
        let info = gather(&img, 30.0, 30.0, 7.5, Weighting::Counts, &mut px);
        assert_eq!(px.len(), 177);
        assert!(!info.leaves_frame);
        assert!((px[0].weight - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn edge_is_reported() {
        let img = Image::filled(16, 16, 10.0);
        let mut px = Vec::new();
        assert!(gather(&img, 1.0, 8.0, 3.0, Weighting::Unit, &mut px).leaves_frame);
    }
}
