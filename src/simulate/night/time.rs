//! Observation times: ISO dates to the Julian epoch in TT (docs/method/catalogue.md).

use chrono::{NaiveDateTime, TimeDelta};

/// Leap seconds (TAI - UTC) from the given UTC dates on (IERS Bulletin C); 32 s before 1999.
const LEAP: [(i32, u32, i32); 6] = [
    (1999, 1, 32),
    (2006, 1, 33),
    (2009, 1, 34),
    (2012, 7, 35),
    (2015, 7, 36),
    (2017, 1, 37),
];

/// Parses `YYYY-MM-DDThh:mm:ss[.fff]` (a bare date means midnight).
pub fn parse_utc(s: &str) -> Option<NaiveDateTime> {
    let s = s.trim();
    NaiveDateTime::parse_from_str(s, "%Y-%m-%dT%H:%M:%S%.f")
        .ok()
        .or_else(|| {
            chrono::NaiveDate::parse_from_str(s, "%Y-%m-%d")
                .ok()
                .and_then(|d| d.and_hms_opt(0, 0, 0))
        })
}

/// FITS DATE-OBS form with milliseconds.
pub fn format_utc(t: NaiveDateTime) -> String {
    t.format("%Y-%m-%dT%H:%M:%S%.3f").to_string()
}

/// `t` plus `seconds`, to the microsecond.
pub fn add_seconds(t: NaiveDateTime, seconds: f64) -> NaiveDateTime {
    t + TimeDelta::microseconds((seconds * 1e6).round() as i64)
}

/// TT - UTC (s) at a UTC time: 32.184 s + leap seconds.
pub fn tt_minus_utc(t: NaiveDateTime) -> f64 {
    use chrono::Datelike;
    let ym = (t.year(), t.month());
    let leap = LEAP
        .iter()
        .rev()
        .find(|&&(y, m, _)| ym >= (y, m))
        .map_or(32, |l| l.2);
    32.184 + leap as f64
}

/// Julian epoch (TT) of a UTC time: J = 2000 + (JD_TT - 2451545) / 365.25.
pub fn julian_epoch_tt(t: NaiveDateTime) -> f64 {
    let unix = t.and_utc().timestamp() as f64 + t.and_utc().timestamp_subsec_micros() as f64 * 1e-6;
    let jd_tt = (unix + tt_minus_utc(t)) / 86400.0 + 2_440_587.5;
    2000.0 + (jd_tt - 2_451_545.0) / 365.25
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn j2000_and_leap_seconds() {
        // J2000.0 = 2000-01-01T12:00:00 TT = 11:58:55.816 UTC.
        let t = parse_utc("2000-01-01T11:58:55.816").unwrap();
        assert!((julian_epoch_tt(t) - 2000.0).abs() < 1e-10);
        assert_eq!(tt_minus_utc(parse_utc("2011-02-24").unwrap()), 66.184);
        assert_eq!(
            tt_minus_utc(parse_utc("2020-06-01T00:00:00").unwrap()),
            69.184
        );
        let t = parse_utc("2011-02-24T12:30:00.250").unwrap();
        assert_eq!(format_utc(add_seconds(t, 60.5)), "2011-02-24T12:31:00.750");
        assert!(parse_utc("24/02/2011").is_none());
    }
}
