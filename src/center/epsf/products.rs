//! A frame's ePSF products: each table as a FITS image with its grid in the header, its
//! per-node sample counts (FITS), a PNG contour plot, and the builder log (text).

use super::Error;
use super::build::{BuiltEpsf, StarStatus};
use super::field::FrameEpsf;
use crate::image::{Card, Image, write_image};
use std::path::{Path, PathBuf};

fn cards(b: &BuiltEpsf, fiducial: Option<(usize, usize, usize)>) -> Vec<Card> {
    let g = &b.grid;
    let used = b
        .stars
        .iter()
        .filter(|s| s.status == StarStatus::Used)
        .count();
    let c = (g.half_size_px() * g.ovs()) as f64;
    let mut v = vec![
        Card::int("OVS", g.ovs() as i64, "ePSF nodes per pixel"),
        Card::int("RE", g.half_size_px() as i64, "ePSF half-size R_E (px)"),
        Card::int("NGRID", g.size() as i64, "nodes per axis, 2 R_E ovs + 1"),
        Card::str("RECENTER", b.recentre.name(), "recentring method"),
        Card::str(
            "KERNEL",
            &format!("{:?}", b.kernel),
            "smoothing kernel basis",
        ),
        Card::int(
            "KSIZE",
            b.kernel_size as i64,
            "smoothing kernel size (nodes)",
        ),
        Card::int("NSTARS", used as i64, "sampling stars used"),
        Card::float(
            "NEFF",
            b.effective_stars,
            "effective (weighted) sampling stars",
        ),
        Card::int("NITER", b.log.len() as i64, "builder iterations"),
        Card::bool("CONVERG", b.converged, "every star moved less than tol"),
        Card::str(
            "INTERP",
            &format!("{:?}", g.interpolation()),
            "interpolation between nodes",
        ),
        Card::float("NORM", g.normalisation(), "sum of nodes / ovs^2"),
        // Node (u, v), 0-based, sits at offset ((u - c)/ovs, (v - c)/ovs) px: a linear WCS.
        Card::str(
            "CTYPE1",
            "DX_PX",
            "offset of the pixel centre from the star (px)",
        ),
        Card::str(
            "CTYPE2",
            "DY_PX",
            "offset of the pixel centre from the star (px)",
        ),
        Card::float("CRPIX1", c + 1.0, "centre node (FITS 1-based)"),
        Card::float("CRPIX2", c + 1.0, "centre node (FITS 1-based)"),
        Card::float("CRVAL1", 0.0, ""),
        Card::float("CRVAL2", 0.0, ""),
        Card::float("CDELT1", 1.0 / g.ovs() as f64, "px per node"),
        Card::float("CDELT2", 1.0 / g.ovs() as f64, "px per node"),
    ];
    if let Some((k, nx, ny)) = fiducial {
        v.push(Card::int(
            "FIDK",
            k as i64,
            "fiducial index, row * nx + column",
        ));
        v.push(Card::int("FIDNX", nx as i64, "fiducials along x"));
        v.push(Card::int("FIDNY", ny as i64, "fiducials along y"));
    }
    v
}

/// Writes `{stem}_epsf[_k].fits`, `{stem}_epsf_counts[_k].fits`, `{stem}_epsf[_k].png` for each
/// table and `{stem}_epsf.log`; returns the paths written.
pub fn write_products(dir: &Path, stem: &str, epsf: &FrameEpsf) -> Result<Vec<PathBuf>, Error> {
    let file = |p: &Path| {
        let path = p.to_path_buf();
        move |source| Error::ProductFile { path, source }
    };
    let mut out = Vec::new();
    let tables = epsf.tables();
    let grid_shape = match epsf {
        FrameEpsf::Single(_) => None,
        FrameEpsf::Field(f) => Some((f.nx, f.ny)),
    };
    let mut log = String::new();
    for (k, b) in tables.iter().enumerate() {
        let suffix = if grid_shape.is_some() {
            format!("_{k}")
        } else {
            String::new()
        };
        let fid = grid_shape.map(|(nx, ny)| (k, nx, ny));
        let n = b.grid.size();
        let table = Image {
            width: n,
            height: n,
            data: b.grid.values().to_vec(),
            mask: Vec::new(),
        };
        let p = dir.join(format!("{stem}_epsf{suffix}.fits"));
        write_image(&p, &table, &cards(b, fid)).map_err(file(&p))?;
        out.push(p);
        let counts = Image {
            width: n,
            height: n,
            data: b.sample_counts.iter().map(|&c| c as f64).collect(),
            mask: Vec::new(),
        };
        let p = dir.join(format!("{stem}_epsf_counts{suffix}.fits"));
        let mut cc = cards(b, fid);
        cc.push(Card::str("CONTENT", "samples per node (last pass)", ""));
        write_image(&p, &counts, &cc).map_err(file(&p))?;
        out.push(p);
        let p = dir.join(format!("{stem}_epsf{suffix}.png"));
        let title = format!("{stem} ePSF{suffix} (contours every 0.5 dex below the peak)");
        crate::report::epsf_plots::contour_png(&p, b.grid.as_ref(), &title)?;
        out.push(p);
        if let Some((k, _, _)) = fid {
            log.push_str(&format!("# fiducial {k}\n"));
        }
        log.push_str(&b.log_text());
    }
    let p = dir.join(format!("{stem}_epsf.log"));
    std::fs::write(&p, log).map_err(|source| Error::ProductLog {
        path: p.clone(),
        source,
    })?;
    out.push(p);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::build::{BuildParams, build};
    use super::super::testutil::*;
    use super::*;
    use crate::psf::Constant;
    use crate::simulate::profile::PixelGaussian;
    use std::sync::Arc;

    #[test]
    fn writes_fits_png_counts_and_log() {
        let psf = Arc::new(PixelGaussian::new(1.5));
        let mut r = rng(5);
        let truth = grid_stars(6, 6, 30.0, 2e5, &mut r);
        let img = Scene::new(180, 180, &truth, &Constant(psf), 15.0).noisy(5.0, 6);
        let stars = offset_starts(&truth, (0.05, -0.05));
        let b = build(&img, &stars, &BuildParams::new(1.5 * 2.35482, 3.75)).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let paths = write_products(dir.path(), "frame1", &FrameEpsf::Single(b.clone())).unwrap();
        assert_eq!(paths.len(), 4);
        let (t, hdr) = crate::image::read_image(&paths[0], None).unwrap();
        assert_eq!((t.width, t.height), (b.grid.size(), b.grid.size()));
        assert_eq!(hdr.get_i64("OVS"), Some(b.ovs() as i64));
        assert_eq!(hdr.get_i64("RE"), Some(b.half_size_px() as i64));
        assert_eq!(hdr.get_str("RECENTER"), Some("moment"));
        assert_eq!(hdr.get_i64("NSTARS"), Some(36));
        // float32 round trip of the table.
        let c = t.data.len() / 2;
        assert!((t.data[c] - b.grid.values()[c]).abs() < 1e-7 * b.grid.values()[c].abs().max(1e-3));
        let (counts, _) = crate::image::read_image(&paths[1], None).unwrap();
        let total: f64 = counts.data.iter().sum();
        assert_eq!(total as usize, b.log.last().unwrap().samples);
        assert!(std::fs::metadata(&paths[2]).unwrap().len() > 5000);
        let log = std::fs::read_to_string(&paths[3]).unwrap();
        assert!(log.contains("iter stars samples"), "{log}");
        if let Ok(keep) = std::env::var("EPSF_PNG_OUT") {
            std::fs::copy(&paths[2], keep).unwrap();
        }
    }
}
