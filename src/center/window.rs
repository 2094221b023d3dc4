//! Which stars get the wider window (docs/method/centering.md#window): a wider window holds
//! more of a star's position information, which the broad wings of real profiles spread far
//! out, but it also takes in more of its neighbours' light; so only stars that have it to
//! themselves get it.

use crate::detect::Detection;
use crate::image::Image;

/// A neighbour whose core (3 sigma) stays outside the wide window does not count.
const CORE_SIGMA: f64 = 3.0;
/// Neighbours fainter than this fraction of the star's peak do not count: their wings add
/// less than the wider window gains.
const FAINT_PEAK_RATIO: f64 = 0.01;

/// Per detection: whether its window of radius `radius_px` lies inside the frame and no other
/// detection with a peak above 1 % of its own lies within `radius_px` + 3 sigma. All false when
/// `radius_px` is 0.
pub fn isolated(
    image: &Image,
    detections: &[Detection],
    radius_px: f64,
    frame_sigma_px: f64,
) -> Vec<bool> {
    if radius_px.is_nan() || radius_px <= 0.0 {
        return vec![false; detections.len()];
    }
    let reach = radius_px + CORE_SIGMA * frame_sigma_px;
    let mut by_x: Vec<usize> = (0..detections.len())
        .filter(|&k| detections[k].x.is_finite() && detections[k].y.is_finite())
        .collect();
    by_x.sort_by(|&a, &b| detections[a].x.total_cmp(&detections[b].x));
    let (w, h) = (image.width as f64 - 1.0, image.height as f64 - 1.0);
    detections
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let inside = d.x - radius_px >= 0.0
                && d.y - radius_px >= 0.0
                && d.x + radius_px <= w
                && d.y + radius_px <= h;
            if !inside {
                return false;
            }
            let lo = by_x.partition_point(|&l| detections[l].x < d.x - reach);
            !by_x[lo..]
                .iter()
                .take_while(|&&l| detections[l].x <= d.x + reach)
                .any(|&l| {
                    let o = &detections[l];
                    l != k
                        && (o.x - d.x).hypot(o.y - d.y) < reach
                        && (o.peak.is_nan() || o.peak > FAINT_PEAK_RATIO * d.peak)
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(img: &Image, x: f64, y: f64, peak: f64) -> Detection {
        Detection {
            peak,
            ..crate::testkit::detection(img, 0, x, y)
        }
    }

    #[test]
    fn a_star_gets_the_wide_window_only_alone_and_inside() {
        let img = Image::filled(200, 200, 0.0);
        // sigma 2: wide window 7 px, neighbours count within 7 + 6 = 13 px.
        let d = vec![
            det(&img, 50.0, 50.0, 1000.0),
            det(&img, 62.0, 50.0, 20.0), // 12 px away, 2 % of the first: both crowded
            det(&img, 120.0, 120.0, 1000.0),
            det(&img, 133.5, 120.0, 1000.0), // 13.5 px: both alone
            det(&img, 100.0, 30.0, 1000.0),
            det(&img, 100.0, 40.0, 5.0), // 0.5 %: does not crowd the bright one
            det(&img, 5.0, 100.0, 1000.0), // window cut by the edge
        ];
        let got = isolated(&img, &d, 7.0, 2.0);
        assert_eq!(got, vec![false, false, true, true, true, false, false]);
        assert_eq!(isolated(&img, &d, 0.0, 2.0), vec![false; 7]);
    }
}
