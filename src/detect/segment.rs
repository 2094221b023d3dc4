//! Segmentation of the thresholded, smoothed image: 8-connected components and the local maxima
//! inside each.

/// One local maximum of the smoothed image: its pixel, its smoothed value and its component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    pub i: usize,
    pub j: usize,
    pub smoothed: f32,
    pub component: usize,
}

/// A connected component: its area and the number of local maxima it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Component {
    pub npix: usize,
    pub peaks: usize,
}

/// Offsets (di, dj) of the disc of radius r, the centre excluded.
pub fn disc_offsets(r: f64) -> Vec<(i64, i64)> {
    let ri = r.floor() as i64;
    let mut v = Vec::new();
    for dj in -ri..=ri {
        for di in -ri..=ri {
            if (di, dj) != (0, 0) && ((di * di + dj * dj) as f64) <= r * r {
                v.push((di, dj));
            }
        }
    }
    v
}

/// Finds the 8-connected components of `above` with at least `min_area` pixels and, in each, the
/// pixels that are maxima of `smoothed` within `offsets` (ties go to the earlier pixel in scan
/// order, so a flat top yields one peak). The flood fill clears `above` as it visits, so no
/// second frame-sized map is needed; `above` is all false afterwards.
pub fn find_peaks(
    above: &mut [bool],
    smoothed: &[f32],
    width: usize,
    height: usize,
    min_area: usize,
    offsets: &[(i64, i64)],
) -> (Vec<Peak>, Vec<Component>) {
    let mut stack: Vec<usize> = Vec::new();
    let mut members: Vec<usize> = Vec::new();
    let mut peaks = Vec::new();
    let mut comps = Vec::new();
    for start in 0..above.len() {
        if !above[start] {
            continue;
        }
        members.clear();
        stack.push(start);
        above[start] = false;
        while let Some(p) = stack.pop() {
            members.push(p);
            let (i, j) = ((p % width) as i64, (p / width) as i64);
            for dj in -1..=1i64 {
                for di in -1..=1i64 {
                    let (a, b) = (i + di, j + dj);
                    if a < 0 || b < 0 || a >= width as i64 || b >= height as i64 {
                        continue;
                    }
                    let q = b as usize * width + a as usize;
                    if above[q] {
                        above[q] = false;
                        stack.push(q);
                    }
                }
            }
        }
        if members.len() < min_area {
            continue;
        }
        members.sort_unstable();
        let component = comps.len();
        let mut n = 0;
        for &p in &members {
            let v = smoothed[p];
            let (i, j) = ((p % width) as i64, (p / width) as i64);
            let is_max = offsets.iter().all(|&(di, dj)| {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= width as i64 || b >= height as i64 {
                    return true;
                }
                let q = b as usize * width + a as usize;
                let u = smoothed[q];
                u < v || (u == v && q > p)
            });
            if is_max {
                n += 1;
                peaks.push(Peak {
                    i: i as usize,
                    j: j as usize,
                    smoothed: v,
                    component,
                });
            }
        }
        comps.push(Component {
            npix: members.len(),
            peaks: n,
        });
    }
    (peaks, comps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_blobs_and_a_double_peak() {
        let (w, h) = (20, 10);
        let mut s = vec![0.0f32; w * h];
        let mut put = |i: usize, j: usize, v: f32| s[j * w + i] = v;
        // Blob A: a 3x3 block with one peak; blob B: a bar with peaks at both ends 6 px apart.
        for j in 2..5 {
            for i in 2..5 {
                put(i, j, 1.0);
            }
        }
        put(3, 3, 2.0);
        for i in 10..17 {
            put(i, 5, 1.0);
        }
        put(10, 5, 3.0);
        put(16, 5, 3.0);
        put(0, 9, 5.0); // single pixel: below the minimum area
        let mut above: Vec<bool> = s.iter().map(|&v| v > 0.5).collect();
        let (peaks, comps) = find_peaks(&mut above, &s, w, h, 3, &disc_offsets(2.0));
        assert_eq!(comps.len(), 2);
        assert_eq!(comps[0], Component { npix: 9, peaks: 1 });
        assert_eq!(comps[1].peaks, 2);
        assert_eq!((peaks[0].i, peaks[0].j), (3, 3));
    }
}
