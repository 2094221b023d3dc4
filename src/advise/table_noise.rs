//! The error of a built ePSF's nodes (docs/advise.md#the-epsf-tables-own-error): each node is the
//! clipped median of the residual samples of the sampling stars that fall in it, smoothed by the
//! builder's kernel, so its variance is the median's of samples of unequal noise,
//! (pi/2) n / (sum 1/sigma_i)^2 with n the node's samples, times the kernel's sum of squared
//! weights.

use crate::center::NoiseModel;
use crate::center::epsf::build::{BuiltEpsf, StarStatus};
use crate::center::epsf::{FrameEpsf, Kernel};
use crate::psf::fiducial_weights;

/// One table's node variances (of psi, per node) and its layout.
#[derive(Debug, Clone)]
struct Nodes {
    n: usize,
    ovs: usize,
    r_e: usize,
    var: Vec<f64>,
}

/// The node variances of a frame's tables, with the field's layout to pick the table of a star.
#[derive(Debug, Clone, Default)]
pub struct TableNoise {
    tables: Vec<Nodes>,
    layout: Option<(usize, usize, usize, usize)>,
}

impl TableNoise {
    pub fn of(field: &FrameEpsf, noise: &NoiseModel) -> Self {
        let tables = field
            .tables()
            .into_iter()
            .map(|b| nodes(b, noise))
            .collect();
        let layout = match field {
            FrameEpsf::Single(_) => None,
            FrameEpsf::Field(f) => Some((f.width, f.height, f.nx, f.ny)),
        };
        TableNoise { tables, layout }
    }

    /// The variance of the table value at offset (dx, dy) from a star at (x, y): that of the
    /// nearest node of the table that weighs most there (0 where there is no table).
    pub fn at(&self, x: f64, y: f64) -> impl Fn(f64, f64) -> f64 + '_ {
        let k = match self.layout {
            None => 0,
            Some((w, h, nx, ny)) => fiducial_weights(x, y, w, h, nx, ny)
                .into_iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(0, |(k, _)| k),
        };
        let t = self.tables.get(k);
        move |dx: f64, dy: f64| {
            let Some(t) = t else { return 0.0 };
            let c = (t.r_e * t.ovs) as f64;
            let u = (dx * t.ovs as f64 + c).round();
            let v = (dy * t.ovs as f64 + c).round();
            if u < 0.0 || v < 0.0 || u >= t.n as f64 || v >= t.n as f64 {
                return 0.0;
            }
            t.var[v as usize * t.n + u as usize]
        }
    }
}

fn nodes(b: &BuiltEpsf, noise: &NoiseModel) -> Nodes {
    let g = &b.grid;
    let (n, ovs, r_e) = (g.size(), g.ovs(), g.half_size_px());
    let used: Vec<(f64, f64)> = b
        .stars
        .iter()
        .filter(|s| s.status == StarStatus::Used && s.flux > 0.0)
        .map(|s| (s.flux, noise.floor_adu2(noise.sky_at(s.background))))
        .collect();
    let kappa = Kernel::new(b.kernel, b.kernel_size)
        .map_or(1.0, |k| k.weights.iter().map(|w| w * w).sum::<f64>());
    let var = g
        .values()
        .iter()
        .zip(&b.sample_counts)
        .map(|(&psi, &count)| {
            if used.is_empty() {
                return 0.0;
            }
            // The mean over the stars of 1/sigma of one sample (I - B)/F at this node.
            let inv: f64 = used
                .iter()
                .map(|&(f, floor)| f / (f * psi.max(0.0) / noise.gain_e_per_adu + floor).sqrt())
                .sum::<f64>()
                / used.len() as f64;
            let count = f64::from(count.max(1));
            kappa * std::f64::consts::FRAC_PI_2 / (count * inv * inv)
        })
        .collect();
    Nodes { n, ovs, r_e, var }
}
