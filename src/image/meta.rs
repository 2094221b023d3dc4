//! Typed frame metadata from a FITS header (see docs/frames.md for keys and precedence).

use std::path::{Path, PathBuf};

use chrono::NaiveDateTime;
use serde::{Deserialize, Serialize};

use super::error::Error;
use super::fits::{HduSelector, read_image};
use super::frame::Image;
use super::header::{CardValue, Header};
use super::time::{self, FitsDate};
use super::wcs::Wcs;

/// What the pipeline knows about one frame. Times are UTC or TT as the name says; pixel
/// quantities are those of the stored (BZERO/BSCALE-applied) values.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMeta {
    pub path: PathBuf,
    pub width: usize,
    pub height: usize,
    /// Start of the exposure.
    pub date_obs_utc: Option<NaiveDateTime>,
    pub exptime_s: Option<f64>,
    /// Mid-exposure: DATE-AVG or MJD-AVG when the header has one, else DATE-OBS + EXPTIME/2
    /// (DATE-OBS itself when the exposure time is unknown).
    pub mid_utc: Option<NaiveDateTime>,
    /// `mid_utc` on the TT scale (TT = UTC + TAI-UTC + 32.184 s from 1961, UT + Delta T before;
    /// docs/method/catalogue.md#observation-epoch); `None` before 1800.
    pub mid_tt: Option<NaiveDateTime>,
    /// Julian epoch of `mid_tt`: J = 2000 + (JD_TT - 2451545) / 365.25.
    pub epoch_tt_jyear: Option<f64>,
    pub gain_e_per_adu: Option<f64>,
    pub read_noise_e: Option<f64>,
    pub saturation_adu: Option<f64>,
    /// Pointing: the WCS sky position of the frame centre, else RA/DEC, else OBJCTRA/OBJCTDEC.
    pub ra_deg: Option<f64>,
    pub dec_deg: Option<f64>,
    pub object: Option<String>,
    pub filter: Option<String>,
    pub telescope: Option<String>,
    /// From the WCS (sqrt |det CD| at the reference point) unless overridden.
    pub scale_arcsec_per_px: Option<f64>,
    pub wcs: Option<Wcs>,
    /// Why the header's celestial WCS is not used, where it has one this program cannot use.
    pub wcs_unused: Option<String>,
}

/// Values that replace (or supply) header metadata: the pipeline's `[instrument]` section.
/// A value given here wins over the header.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetaOverrides {
    /// Exposure start, UTC, in any DATE-OBS form (`2015-04-24T16:00:00`).
    pub date_obs_utc: Option<String>,
    pub exptime_s: Option<f64>,
    pub gain_e_per_adu: Option<f64>,
    pub read_noise_e: Option<f64>,
    pub saturation_adu: Option<f64>,
    pub ra_deg: Option<f64>,
    pub dec_deg: Option<f64>,
    pub object: Option<String>,
    pub filter: Option<String>,
    pub telescope: Option<String>,
    pub scale_arcsec_per_px: Option<f64>,
    /// The header's date keys are not read (not a key of `[instrument]`): the run's `[input]
    /// epoch` wins over any header date, even an unreadable one.
    #[serde(skip)]
    pub ignore_header_date: bool,
}

/// A frame as read: pixels, the full header and the typed metadata.
#[derive(Debug, Clone)]
pub struct Frame {
    pub image: Image,
    pub header: Header,
    pub meta: FrameMeta,
}

/// Reads a frame's pixels and metadata (see [`read_image`] for `hdu`).
pub fn read_frame(
    path: &Path,
    hdu: Option<HduSelector>,
    overrides: &MetaOverrides,
) -> Result<Frame, Error> {
    let (image, header) = read_image(path, hdu)?;
    let meta = FrameMeta::from_header(path, image.width, image.height, &header, overrides)?;
    Ok(Frame {
        image,
        header,
        meta,
    })
}

impl FrameMeta {
    pub fn from_header(
        path: &Path,
        width: usize,
        height: usize,
        h: &Header,
        o: &MetaOverrides,
    ) -> Result<FrameMeta, Error> {
        let bad = |key: &str, value: String, reason: String| Error::BadKeyword {
            path: path.to_path_buf(),
            key: key.to_string(),
            value,
            reason,
        };
        let date_obs_utc = match &o.date_obs_utc {
            Some(s) => Some(match time::parse_epoch(s).map(time::EpochText::utc) {
                Ok(Some(t)) => t,
                Ok(None) => {
                    let why = "a Julian year gives no exposure start: write a UTC date and time";
                    return Err(bad("date_obs_utc (override)", s.clone(), why.into()));
                }
                Err(e) => return Err(bad("date_obs_utc (override)", s.clone(), e.reason)),
            }),
            None if o.ignore_header_date => None,
            None => header_date_utc(h).map_err(|(k, v, r)| bad(&k, v, r))?,
        };
        let exptime_s = pick(o.exptime_s, h, &["EXPTIME", "EXPOSURE"], 0.0, path)?;
        // DATE-AVG / MJD-AVG give the mid-exposure itself; a date override replaces them too.
        let mid_direct = if o.date_obs_utc.is_some() || o.ignore_header_date {
            None
        } else {
            header_mid_utc(h).map_err(|(k, v, r)| bad(&k, v, r))?
        };
        let mid_utc = mid_direct.or_else(|| {
            date_obs_utc.map(|t| t + time::duration_from_s(exptime_s.unwrap_or(0.0) / 2.0))
        });
        let mid_tt = mid_utc.and_then(time::utc_to_tt);
        let epoch_tt_jyear = mid_tt.map(|t| time::julian_epoch(time::julian_date(t)));
        // A celestial WCS this program cannot use (Galactic, an unknown projection) leaves the
        // frame without one, said in `wcs_unused`: it is reduced in pixels, not refused.
        let (wcs, wcs_unused) = match Wcs::from_header(h) {
            Ok(w) => (w, None),
            Err(reason) => (None, Some(reason.to_string())),
        };
        let centre = wcs
            .as_ref()
            .map(|w| w.pixel_to_world((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0));
        let (mut ra_deg, mut dec_deg) = match centre {
            Some((r, d)) if r.is_finite() && d.is_finite() => (Some(r), Some(d)),
            _ => header_pointing(h).map_err(|(k, v, r)| bad(&k, v, r))?,
        };
        if o.ra_deg.is_some() {
            ra_deg = o.ra_deg;
        }
        if o.dec_deg.is_some() {
            dec_deg = o.dec_deg;
        }
        let text = |ov: &Option<String>, key: &str| {
            ov.clone().or_else(|| {
                h.get_str(key)
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty())
            })
        };
        Ok(FrameMeta {
            path: path.to_path_buf(),
            width,
            height,
            date_obs_utc,
            exptime_s,
            mid_utc,
            mid_tt,
            epoch_tt_jyear,
            gain_e_per_adu: pick(
                o.gain_e_per_adu,
                h,
                &["GAIN", "EGAIN"],
                f64::MIN_POSITIVE,
                path,
            )?,
            read_noise_e: pick(o.read_noise_e, h, &["RDNOISE", "READNOIS"], 0.0, path)?,
            saturation_adu: pick(
                o.saturation_adu,
                h,
                &["SATURATE", "SATLEVEL"],
                f64::MIN,
                path,
            )?,
            ra_deg,
            dec_deg,
            object: text(&o.object, "OBJECT"),
            filter: text(&o.filter, "FILTER"),
            telescope: text(&o.telescope, "TELESCOP"),
            scale_arcsec_per_px: o
                .scale_arcsec_per_px
                .or_else(|| wcs.as_ref().map(Wcs::scale_arcsec_per_px)),
            wcs,
            wcs_unused,
        })
    }
}

/// The override, else the first of `keys` present; values below `min` are errors. A string
/// value that reads as a number is accepted ('NaN' means absent).
fn pick(
    ov: Option<f64>,
    h: &Header,
    keys: &[&str],
    min: f64,
    path: &Path,
) -> Result<Option<f64>, Error> {
    if ov.is_some() {
        return Ok(ov);
    }
    for &k in keys {
        let Some(v) = h.get(k) else { continue };
        let err = |reason: &str| Error::BadKeyword {
            path: path.to_path_buf(),
            key: k.to_string(),
            value: value_text(v),
            reason: reason.to_string(),
        };
        let x = match v {
            CardValue::Float(x) => *x,
            CardValue::Int(i) => *i as f64,
            CardValue::Str(s) => match s.trim().parse::<f64>() {
                Ok(x) => x,
                Err(_) => return Err(err("not a number")),
            },
            CardValue::Bool(_) => return Err(err("not a number")),
        };
        if x.is_nan() {
            continue;
        }
        if !x.is_finite() || x < min {
            return Err(err(if min > 0.0 {
                "must be positive"
            } else {
                "out of range"
            }));
        }
        return Ok(Some(x));
    }
    Ok(None)
}

fn value_text(v: &CardValue) -> String {
    match v {
        CardValue::Str(s) => s.clone(),
        CardValue::Float(x) => x.to_string(),
        CardValue::Int(i) => i.to_string(),
        CardValue::Bool(b) => if *b { "T" } else { "F" }.to_string(),
    }
}

type KeyErr = (String, String, String);

/// Exposure start in UTC from DATE-OBS (+ TIME-OBS or UT when DATE-OBS has no time), else
/// MJD-OBS, else the 2MASS pair UT_DATE (yymmdd) + UT. TIMESYS TT/TAI/GPS/TDB is converted.
fn header_date_utc(h: &Header) -> Result<Option<NaiveDateTime>, KeyErr> {
    let err = |k: &str, v: &str, r: String| (k.to_string(), v.to_string(), r);
    let time_of_day = |date: chrono::NaiveDate| -> Result<NaiveDateTime, KeyErr> {
        for key in ["TIME-OBS", "UT", "UTSTART", "UT-START"] {
            if let Some(v) = h.get_str(key) {
                let t = time::parse_time_of_day(v).map_err(|e| err(key, v, e.to_string()))?;
                return Ok(date.and_time(t));
            }
        }
        // A bare date with an MJD-OBS of the same day: the MJD carries the time of day.
        if let Some(t) = mjd_card(h, "MJD-OBS")?.filter(|t| t.date() == date) {
            return Ok(t);
        }
        // A bare date alone: midnight, up to a day (2.7e-3 yr) early.
        Ok(date.and_hms_opt(0, 0, 0).unwrap_or_default())
    };
    let raw = if let Some(v) = h.get("DATE-OBS") {
        let CardValue::Str(s) = v else {
            return Err(err("DATE-OBS", &value_text(v), "not a string".into()));
        };
        Some(
            match time::parse_fits_date(s).map_err(|e| err("DATE-OBS", s, e.to_string()))? {
                FitsDate::DateTime(t) => t,
                FitsDate::Date(d) => time_of_day(d)?,
            },
        )
    } else if let Some(t) = mjd_card(h, "MJD-OBS")? {
        Some(t)
    } else if let Some(v) = h.get_str("UT_DATE") {
        let d = time::parse_yymmdd(v).map_err(|e| err("UT_DATE", v, e.to_string()))?;
        Some(time_of_day(d)?)
    } else {
        None
    };
    match raw {
        Some(t) => in_utc(h, t).map(Some),
        None => Ok(None),
    }
}

/// An instant given as a Modified Julian Date card (MJD-OBS, MJD-AVG); `None` when absent.
fn mjd_card(h: &Header, key: &str) -> Result<Option<NaiveDateTime>, KeyErr> {
    let Some(v) = h.get(key) else {
        return Ok(None);
    };
    let mjd = match v {
        CardValue::Float(x) => *x,
        CardValue::Int(i) => *i as f64,
        _ => f64::NAN,
    };
    time::from_mjd(mjd)
        .map(Some)
        .ok_or_else(|| (key.to_string(), value_text(v), "not an MJD".to_string()))
}

/// Mid-exposure given directly: DATE-AVG (a full ISO instant), else MJD-AVG (FITS standard 4.0
/// section 9.2.1), on the TIMESYS scale like DATE-OBS.
fn header_mid_utc(h: &Header) -> Result<Option<NaiveDateTime>, KeyErr> {
    let err = |k: &str, v: &str, r: String| (k.to_string(), v.to_string(), r);
    let raw = if let Some(v) = h.get("DATE-AVG") {
        let CardValue::Str(s) = v else {
            return Err(err("DATE-AVG", &value_text(v), "not a string".into()));
        };
        match time::parse_fits_date(s).map_err(|e| err("DATE-AVG", s, e.to_string()))? {
            FitsDate::DateTime(t) => Some(t),
            FitsDate::Date(_) => {
                return Err(err(
                    "DATE-AVG",
                    s,
                    "a mid-exposure needs a time of day".into(),
                ));
            }
        }
    } else {
        mjd_card(h, "MJD-AVG")?
    };
    match raw {
        Some(t) => in_utc(h, t).map(Some),
        None => Ok(None),
    }
}

/// A header instant `t` read on the TIMESYS scale, as UTC.
fn in_utc(h: &Header, t: NaiveDateTime) -> Result<NaiveDateTime, KeyErr> {
    let err = |k: &str, v: &str, r: String| (k.to_string(), v.to_string(), r);
    let sys = h
        .get_str("TIMESYS")
        .unwrap_or("UTC")
        .trim()
        .to_ascii_uppercase();
    // TT/TAI/GPS instants to UTC: TAI-UTC taken at the instant itself (exact except within a
    // minute of a leap second).
    let to_utc = |offset_from_tai_s: f64| -> Result<NaiveDateTime, KeyErr> {
        let dat = time::tai_minus_utc_s(t)
            .ok_or_else(|| err("TIMESYS", &sys, "no TAI before 1961".into()))?;
        Ok(t - time::duration_from_s(dat + offset_from_tai_s))
    };
    match sys.as_str() {
        "UTC" | "UT" | "UT1" | "GMT" | "" => Ok(t),
        // TDB differs from TT by < 2 ms. Before 1961 TT - UT is Delta T (ET on old plates).
        "TT" | "TDT" | "ET" | "TDB" => match time::tt_minus_utc_s(t) {
            Some(d) if time::tai_minus_utc_s(t).is_none() => Ok(t - time::duration_from_s(d)),
            _ => to_utc(time::TT_MINUS_TAI_S),
        },
        "TAI" | "IAT" => to_utc(0.0),
        "GPS" => to_utc(-19.0),
        other => Err(err(
            "TIMESYS",
            other,
            "time scale not supported (UTC, TT, TAI, GPS, TDB)".into(),
        )),
    }
}

/// RA/DEC, else OBJCTRA/OBJCTDEC: numbers in degrees, strings in degrees or sexagesimal
/// (RA in hours, Dec in degrees).
fn header_pointing(h: &Header) -> Result<(Option<f64>, Option<f64>), KeyErr> {
    for (rk, dk) in [("RA", "DEC"), ("OBJCTRA", "OBJCTDEC")] {
        if let (Some(r), Some(d)) = (h.get(rk), h.get(dk)) {
            let ra = angle(r, true).map_err(|e| (rk.to_string(), value_text(r), e.to_string()))?;
            let dec =
                angle(d, false).map_err(|e| (dk.to_string(), value_text(d), e.to_string()))?;
            if !(0.0..360.0).contains(&ra) {
                return Err((rk.into(), value_text(r), "RA outside [0, 360) deg".into()));
            }
            if !(-90.0..=90.0).contains(&dec) {
                return Err((dk.into(), value_text(d), "Dec outside [-90, 90] deg".into()));
            }
            return Ok((Some(ra), Some(dec)));
        }
    }
    Ok((None, None))
}

/// Degrees from a number (degrees) or a string: `hh:mm:ss.s` / `hh mm ss.s` (RA, hours),
/// `[+-]dd:mm:ss.s` (Dec, degrees), or a plain decimal string (degrees).
pub fn angle(v: &CardValue, is_ra: bool) -> Result<f64, Error> {
    match v {
        CardValue::Float(x) => Ok(*x),
        CardValue::Int(i) => Ok(*i as f64),
        CardValue::Bool(_) => Err(Error::value("not an angle")),
        CardValue::Str(s) => parse_sexagesimal(s, is_ra),
    }
}

pub fn parse_sexagesimal(s: &str, is_ra: bool) -> Result<f64, Error> {
    let t = s.trim();
    let fields: Vec<&str> = t
        .split(|c: char| c == ':' || c.is_whitespace() || "hmsd'\"".contains(c))
        .filter(|f| !f.is_empty())
        .collect();
    if fields.is_empty() {
        return Err(Error::value("empty angle"));
    }
    if fields.len() == 1 {
        return fields[0]
            .parse::<f64>()
            .map_err(|_| Error::value("not an angle"));
    }
    if fields.len() > 3 {
        return Err(Error::value("expected at most three fields"));
    }
    // The sign belongs to the whole angle: '-00:30:00' is minus half a degree.
    let negative = t.starts_with('-');
    let mut value = 0.0;
    for (k, f) in fields.iter().enumerate() {
        let x: f64 = f
            .trim_start_matches(['+', '-'])
            .parse()
            .map_err(|_| Error::value(format!("{f:?} is not a number")))?;
        if k > 0 && !(0.0..60.0).contains(&x) {
            return Err(Error::value(format!("{f:?} is not below 60")));
        }
        value += x / 60f64.powi(k as i32);
    }
    if negative {
        value = -value;
    }
    Ok(if is_ra { value * 15.0 } else { value })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::header::Card;

    fn meta(cards: Vec<Card>) -> Result<FrameMeta, Error> {
        FrameMeta::from_header(
            Path::new("night1/f001.fits"),
            100,
            80,
            &Header::from_cards(cards),
            &MetaOverrides::default(),
        )
    }

    fn dt(s: &str) -> NaiveDateTime {
        NaiveDateTime::parse_from_str(s, "%Y-%m-%dT%H:%M:%S%.f").unwrap()
    }

    #[test]
    fn mid_exposure_in_utc_and_tt() {
        let m = meta(vec![
            Card::str("DATE-OBS", "2011-02-24T11:59:00", ""),
            Card::float("EXPTIME", 120.0, ""),
        ])
        .unwrap();
        assert_eq!(m.mid_utc, Some(dt("2011-02-24T12:00:00")));
        assert_eq!(m.mid_tt, Some(dt("2011-02-24T12:01:06.184")));
        // JD_TT = 2455617.0 + 66.184/86400; J = 2000 + (JD_TT - 2451545)/365.25.
        let jd = 2_455_617.0 + 66.184 / 86_400.0;
        let j = 2000.0 + (jd - 2_451_545.0) / 365.25;
        assert!((m.epoch_tt_jyear.unwrap() - j).abs() < 1e-11);
    }

    #[test]
    fn date_forms_with_time_keywords() {
        let m = meta(vec![
            Card::str("DATE-OBS", "24/02/98", ""),
            Card::str("TIME-OBS", "03:04:05.5", ""),
            Card::int("EXPOSURE", 10, ""),
        ])
        .unwrap();
        assert_eq!(m.date_obs_utc, Some(dt("1998-02-24T03:04:05.5")));
        assert_eq!(m.mid_utc, Some(dt("1998-02-24T03:04:10.5")));
        let m = meta(vec![
            Card::str("DATE-OBS", "24/02/1998", ""),
            Card::str("UT", "03:04:05", ""),
        ])
        .unwrap();
        assert_eq!(m.date_obs_utc, Some(dt("1998-02-24T03:04:05")));
        assert_eq!(m.mid_utc, m.date_obs_utc);
        let m = meta(vec![Card::str("DATE-OBS", "1998-02-24", "")]).unwrap();
        assert_eq!(m.date_obs_utc, Some(dt("1998-02-24T00:00:00")));
        let m = meta(vec![Card::float("MJD-OBS", 58070.25, "")]).unwrap();
        assert_eq!(m.date_obs_utc, Some(dt("2017-11-13T06:00:00")));
        // A date-only DATE-OBS takes its time of day from an MJD-OBS of the same day, and not
        // from one of another day.
        let m = meta(vec![
            Card::str("DATE-OBS", "2017-11-13", ""),
            Card::float("MJD-OBS", 58070.25, ""),
        ])
        .unwrap();
        assert_eq!(m.date_obs_utc, Some(dt("2017-11-13T06:00:00")));
        let m = meta(vec![
            Card::str("DATE-OBS", "2017-11-14", ""),
            Card::float("MJD-OBS", 58070.25, ""),
        ])
        .unwrap();
        assert_eq!(m.date_obs_utc, Some(dt("2017-11-14T00:00:00")));
        let m = meta(vec![
            Card::str("DATE-OBS", "2011-02-24T12:01:06.184", ""),
            Card::str("TIMESYS", "TT", ""),
        ])
        .unwrap();
        assert_eq!(m.date_obs_utc, Some(dt("2011-02-24T12:00:00")));
    }

    #[test]
    fn bad_date_names_file_key_and_value() {
        let e = meta(vec![Card::str("DATE-OBS", "2011-02-30T12:00:00", "")]).unwrap_err();
        let s = e.to_string();
        eprintln!("{s}");
        assert!(
            s.contains("f001.fits") && s.contains("DATE-OBS") && s.contains("2011-02-30T12:00:00"),
            "{s}"
        );
        let e = meta(vec![
            Card::str("DATE-OBS", "2011-02-24", ""),
            Card::str("TIME-OBS", "noon", ""),
        ])
        .unwrap_err();
        assert!(
            e.to_string().contains("TIME-OBS") && e.to_string().contains("noon"),
            "{e}"
        );
        let e = meta(vec![Card::str("EXPTIME", "long", "")]).unwrap_err();
        assert!(e.to_string().contains("EXPTIME"), "{e}");
    }

    #[test]
    fn instrument_pointing_and_overrides() {
        let cards = vec![
            Card::str("DATE-OBS", "2015-04-24T16:00:00", ""),
            Card::float("GAIN", 1.5, ""),
            Card::float("READNOIS", 7.0, ""),
            Card::float("SATLEVEL", 60000.0, ""),
            Card::str("OBJCTRA", "06 08 54.0", ""),
            Card::str("OBJCTDEC", "-00 30 00", ""),
            Card::str("OBJECT", "M35  ", ""),
            Card::str("FILTER", "R", ""),
            Card::str("TELESCOP", "1m", ""),
        ];
        let m = meta(cards.clone()).unwrap();
        assert_eq!(
            (m.gain_e_per_adu, m.read_noise_e, m.saturation_adu),
            (Some(1.5), Some(7.0), Some(60000.0))
        );
        assert!((m.ra_deg.unwrap() - 92.225).abs() < 1e-12);
        assert!((m.dec_deg.unwrap() + 0.5).abs() < 1e-12);
        assert_eq!(m.object.as_deref(), Some("M35"));
        assert_eq!(m.exptime_s, None);
        assert_eq!(m.wcs, None);
        let o: MetaOverrides = toml::from_str(
            "gain_e_per_adu = 2.0\nra_deg = 10.0\ndate_obs_utc = \"2015-04-25T01:00:00\"\nscale_arcsec_per_px = 0.58",
        )
        .unwrap();
        let m = FrameMeta::from_header(Path::new("x.fits"), 10, 10, &Header::from_cards(cards), &o)
            .unwrap();
        assert_eq!(m.gain_e_per_adu, Some(2.0));
        assert_eq!(m.ra_deg, Some(10.0));
        assert!((m.dec_deg.unwrap() + 0.5).abs() < 1e-12);
        assert_eq!(m.date_obs_utc, Some(dt("2015-04-25T01:00:00")));
        assert_eq!(m.scale_arcsec_per_px, Some(0.58));
        let e = toml::from_str::<MetaOverrides>("gain = 2.0").unwrap_err();
        assert!(e.to_string().contains("gain"), "{e}");
    }

    #[test]
    fn sexagesimal_forms() {
        assert!((parse_sexagesimal("08:01:17.760", true).unwrap() - 120.324).abs() < 1e-12);
        assert!((parse_sexagesimal("+05:09:03.600", false).unwrap() - 5.151).abs() < 1e-12);
        assert!((parse_sexagesimal("-00:30:00", false).unwrap() + 0.5).abs() < 1e-12);
        assert!((parse_sexagesimal("120.5", true).unwrap() - 120.5).abs() < 1e-12);
        assert!(parse_sexagesimal("12:75:00", true).is_err());
    }
}

#[cfg(test)]
mod tests_epoch {
    use super::*;
    use crate::image::header::Card;

    /// DATE-AVG and MJD-AVG are the mid-exposure itself, not a start to add EXPTIME/2 to.
    #[test]
    fn date_avg_and_mjd_avg_give_the_mid_exposure() {
        let path = Path::new("f.fits");
        let m = |cards: Vec<Card>| {
            FrameMeta::from_header(
                path,
                10,
                10,
                &Header::from_cards(cards),
                &MetaOverrides::default(),
            )
        };
        let start = Card::str("DATE-OBS", "2011-02-24T11:59:00", "");
        let exp = Card::float("EXPTIME", 120.0, "");
        let a = m(vec![
            start.clone(),
            exp.clone(),
            Card::str("DATE-AVG", "2011-02-24T12:00:05", ""),
        ])
        .unwrap();
        assert_eq!(a.date_obs_utc.unwrap().format("%T").to_string(), "11:59:00");
        assert_eq!(a.mid_utc.unwrap().format("%T").to_string(), "12:00:05");
        // MJD 55616.5 = 2011-02-24T12:00:00.
        let b = m(vec![
            start.clone(),
            exp.clone(),
            Card::float("MJD-AVG", 55_616.5, ""),
        ])
        .unwrap();
        assert_eq!(
            b.mid_utc.unwrap().format("%F %T").to_string(),
            "2011-02-24 12:00:00"
        );
        let e = m(vec![start, exp, Card::str("DATE-AVG", "2011-02-24", "")]).unwrap_err();
        assert!(e.to_string().contains("DATE-AVG"), "{e}");
    }

    /// `[input] epoch` ignores the header's date keys: an unreadable DATE-OBS does not stop the
    /// frame; without it the error names the file, the key and the value on one line.
    #[test]
    fn ignored_header_date_is_not_read() {
        let h = Header::from_cards(vec![
            Card::str("DATE-OBS", "31/02/51", ""),
            Card::float("EXPTIME", 60.0, ""),
        ]);
        let path = Path::new("plates/p1.fits");
        let e = FrameMeta::from_header(path, 10, 10, &h, &MetaOverrides::default()).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("p1.fits") && s.contains("DATE-OBS") && s.contains("31/02/51"),
            "{s}"
        );
        assert!(!s.contains('\n'));
        let o = MetaOverrides {
            date_obs_utc: Some("1951-11-29T02:00:00".into()),
            ignore_header_date: true,
            ..Default::default()
        };
        let m = FrameMeta::from_header(path, 10, 10, &h, &o).unwrap();
        let t = chrono::NaiveDate::from_ymd_opt(1951, 11, 29)
            .unwrap()
            .and_hms_opt(2, 0, 30)
            .unwrap();
        assert_eq!(m.mid_utc, Some(t));
        // Delta T 29.82 s at 1951.875 (src/image/time.rs): TT = 02:00:59.82.
        let tt = m.mid_tt.unwrap();
        let dt = (tt - t).num_nanoseconds().unwrap() as f64 * 1e-9;
        assert!((dt - 29.820_625).abs() < 1e-6, "{dt}");
        let o = MetaOverrides {
            ignore_header_date: true,
            ..Default::default()
        };
        assert_eq!(
            FrameMeta::from_header(path, 10, 10, &h, &o)
                .unwrap()
                .date_obs_utc,
            None
        );
        // UT-START carries the time of a date-only DATE-OBS.
        let h = Header::from_cards(vec![
            Card::str("DATE-OBS", "29/11/51", ""),
            Card::str("UT-START", "21:30:00", ""),
        ]);
        let m = FrameMeta::from_header(path, 10, 10, &h, &MetaOverrides::default()).unwrap();
        assert_eq!(
            m.date_obs_utc.unwrap().format("%F %T").to_string(),
            "1951-11-29 21:30:00"
        );
        assert!((m.epoch_tt_jyear.unwrap() - 1951.910736).abs() < 1e-6);
    }
}
