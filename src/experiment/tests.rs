//! The experiment's own pieces: key checks, the 30-constant mapping and the magnitude term. The
//! findings themselves are asserted on the shipped files in tests/integration/paper.rs.

use super::ladder::mapped_residuals;
use super::{Error, Kind, Params};
use crate::center::Method;

#[test]
fn bad_keys_are_refused_by_name() {
    for (p, key) in [
        (
            Params {
                sets: vec![6],
                ..Default::default()
            },
            "sets",
        ),
        (
            Params {
                methods: vec![],
                ..Default::default()
            },
            "methods",
        ),
        (
            Params {
                methods: vec![Method::Gauss, Method::Auto],
                noise_free: true,
                ..Default::default()
            },
            "methods",
        ),
        (
            Params {
                methods: vec![Method::Auto],
                kind: Kind::PixelPhase,
                ..Default::default()
            },
            "methods",
        ),
        (
            Params {
                r_f_sigma: vec![0.1],
                ..Default::default()
            },
            "r_f_sigma",
        ),
        (
            Params {
                sigma_b: Some(vec![f64::NAN]),
                ..Default::default()
            },
            "sigma_b",
        ),
        (
            Params {
                frames_per_level: 0,
                ..Default::default()
            },
            "frames_per_level",
        ),
        (
            Params {
                width: 100_000,
                ..Default::default()
            },
            "width",
        ),
        (
            Params {
                epsf_grid: Some([0, 3]),
                ..Default::default()
            },
            "epsf_grid",
        ),
        (
            Params {
                sampling_stars_per_ovs: vec![0],
                ..Default::default()
            },
            "sampling_stars_per_ovs",
        ),
    ] {
        match p.validate() {
            Err(Error::InvalidParam { key: k, .. }) => assert_eq!(k, key),
            other => panic!("{key}: {other:?}"),
        }
    }
    assert!(Params::default().validate().is_ok());
}

/// A fourth-order field of offsets is removed to rounding; a fifth-order term is not.
#[test]
fn mapping_removes_what_thirty_constants_hold() {
    let mut meas = Vec::new();
    let mut tx = Vec::new();
    let mut tx5 = Vec::new();
    for j in 0..12 {
        for i in 0..12 {
            let (x, y) = (10.0 + 170.0 * i as f64, 15.0 + 168.0 * j as f64);
            let (u, v) = ((x - 1000.0) / 1000.0, (y - 1000.0) / 1000.0);
            let off = 0.03 * u - 0.02 * v * v + 0.01 * u * u * v * v + 0.004 * u.powi(3) * v;
            meas.push((x, y));
            tx.push(x + off);
            tx5.push(x + off + 0.01 * u.powi(5));
        }
    }
    let r = mapped_residuals(&meas, &tx, 1000.0, (1000.0, 1000.0));
    assert!(r.iter().all(|d| d.abs() < 1e-10), "{:?}", &r[..4]);
    let r5 = mapped_residuals(&meas, &tx5, 1000.0, (1000.0, 1000.0));
    assert!(r5.iter().any(|d| d.abs() > 1e-4));
}
