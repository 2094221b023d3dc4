//! Time scales (UTC -> TAI -> TT), Julian dates and epochs, and the date forms of FITS headers.
//!
//! Times are `chrono::NaiveDateTime` values labelled by their scale in the name (`_utc`, `_tt`);
//! chrono knows nothing of scales, so a TT time is a calendar reading of the TT clock.

use std::sync::OnceLock;

use super::error::Error;
use chrono::{Datelike, Duration, NaiveDate, NaiveDateTime, NaiveTime, Timelike};

/// TT - TAI, exactly (IAU 1991 definition of TT).
pub const TT_MINUS_TAI_S: f64 = 32.184;

/// JD of J2000.0 (2000-01-01T12:00:00 TT).
pub const JD_J2000: f64 = 2_451_545.0;

/// The leap-second table as compiled in: see `data/leap-seconds/README.md` for its source.
const LEAP_SECONDS_TXT: &str = include_str!("../../data/leap-seconds/tai-utc.txt");

/// The UTC dates (year, month; day 1, 00:00) from which TAI - UTC took each value, in seconds,
/// in date order. Before 1972 UTC had fractional "rubber" seconds: see [`RUBBER_SECONDS`].
fn leap_seconds() -> &'static [(i32, u32, f64)] {
    static TABLE: OnceLock<Vec<(i32, u32, f64)>> = OnceLock::new();
    TABLE.get_or_init(|| {
        parse_leap_seconds(LEAP_SECONDS_TXT)
            // The file is compiled in; a malformed line is a build defect, not a user error.
            .unwrap_or_else(|e| panic!("data/leap-seconds/tai-utc.txt: {e}"))
    })
}

/// Parses `year month seconds` lines; `#` starts a comment.
fn parse_leap_seconds(text: &str) -> Result<Vec<(i32, u32, f64)>, Error> {
    let mut table = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        let bad = || {
            Error::value(format!(
                "line {}: expected `year month seconds`, got {line:?}",
                n + 1
            ))
        };
        if f.len() != 3 {
            return Err(bad());
        }
        let y = f[0].parse::<i32>().map_err(|_| bad())?;
        let m = f[1].parse::<u32>().map_err(|_| bad())?;
        let s = f[2].parse::<f64>().map_err(|_| bad())?;
        if NaiveDate::from_ymd_opt(y, m, 1).is_none() {
            return Err(bad());
        }
        table.push((y, m, s));
    }
    if !table
        .windows(2)
        .all(|w| (w[0].0, w[0].1) < (w[1].0, w[1].1))
    {
        return Err(Error::value("steps are not in date order"));
    }
    Ok(table)
}

/// TAI - UTC from 1961 to 1972, when UTC's second was "rubber": USNO's tai-utc.dat
/// (maia.usno.navy.mil/ser7/tai-utc.dat) lines `YYYY MON 1 =JD ... TAI-UTC = A S + (MJD - B) X C S`
/// as (year, month, A, B, C), in date order (docs/method/catalogue.md#observation-epoch). SOFA's
/// iauDat has 1.4178180 s for 1961 January where USNO has 1.4228180 s; the 5 ms do not matter here.
const RUBBER_SECONDS: &[(i32, u32, f64, f64, f64)] = &[
    (1961, 1, 1.422_818_0, 37_300.0, 0.001_296),
    (1961, 8, 1.372_818_0, 37_300.0, 0.001_296),
    (1962, 1, 1.845_858_0, 37_665.0, 0.001_123_2),
    (1963, 11, 1.945_858_0, 37_665.0, 0.001_123_2),
    (1964, 1, 3.240_130_0, 38_761.0, 0.001_296),
    (1964, 4, 3.340_130_0, 38_761.0, 0.001_296),
    (1964, 9, 3.440_130_0, 38_761.0, 0.001_296),
    (1965, 1, 3.540_130_0, 38_761.0, 0.001_296),
    (1965, 3, 3.640_130_0, 38_761.0, 0.001_296),
    (1965, 7, 3.740_130_0, 38_761.0, 0.001_296),
    (1965, 9, 3.840_130_0, 38_761.0, 0.001_296),
    (1966, 1, 4.313_170_0, 39_126.0, 0.002_592),
    (1968, 2, 4.213_170_0, 39_126.0, 0.002_592),
];

/// TAI - UTC in seconds at a UTC instant: the leap-second table from 1972, the rubber-second
/// formulas from 1961; `None` before 1961-01-01 (UTC did not exist).
pub fn tai_minus_utc_s(utc: NaiveDateTime) -> Option<f64> {
    let d = utc.date();
    let starts = |y: i32, m: u32| NaiveDate::from_ymd_opt(y, m, 1).is_some_and(|s| d >= s);
    if let Some(&(_, _, s)) = leap_seconds().iter().rev().find(|&&(y, m, _)| starts(y, m)) {
        return Some(s);
    }
    RUBBER_SECONDS
        .iter()
        .rev()
        .find(|&&(y, m, ..)| starts(y, m))
        .map(|&(_, _, a, b, c)| a + (julian_date(utc) - 2_400_000.5 - b) * c)
}

/// First year of the Delta T polynomials: earlier dates are refused.
pub const DELTA_T_FIRST_YEAR: i32 = 1800;

/// Delta T = TT - UT1 in seconds before 1961, from the polynomials of Espenak & Meeus (2006),
/// "Five Millennium Canon of Solar Eclipses", NASA TP-2006-214141, section "Polynomial
/// expressions for Delta T", at the decimal year y = year + (month - 0.5) / 12 as they define
/// it. They fit the measured Delta T to better than a second over 1800-1961; `None` before 1800.
pub fn delta_t_s(year: i32, month: u32) -> Option<f64> {
    let y = year as f64 + (month as f64 - 0.5) / 12.0;
    Some(if year < DELTA_T_FIRST_YEAR {
        return None;
    } else if y < 1860.0 {
        let t = y - 1800.0;
        13.72 - 0.332447 * t + 0.0068612 * t.powi(2) + 0.0041116 * t.powi(3)
            - 0.00037436 * t.powi(4)
            + 0.0000121272 * t.powi(5)
            - 0.0000001699 * t.powi(6)
            + 0.000000000875 * t.powi(7)
    } else if y < 1900.0 {
        let t = y - 1860.0;
        7.62 + 0.5737 * t - 0.251754 * t.powi(2) + 0.01680668 * t.powi(3) - 0.0004473624 * t.powi(4)
            + t.powi(5) / 233_174.0
    } else if y < 1920.0 {
        let t = y - 1900.0;
        -2.79 + 1.494119 * t - 0.0598939 * t.powi(2) + 0.0061966 * t.powi(3) - 0.000197 * t.powi(4)
    } else if y < 1941.0 {
        let t = y - 1920.0;
        21.20 + 0.84493 * t - 0.076100 * t.powi(2) + 0.0020936 * t.powi(3)
    } else {
        let t = y - 1950.0;
        29.07 + 0.407 * t - t.powi(2) / 233.0 + t.powi(3) / 2547.0
    })
}

/// TT - UTC in seconds: TAI - UTC + 32.184 s from 1961; before, a header's UT is taken as UT1
/// (UT1 - UT2 < 0.05 s, and the time signals kept UT within about 0.1 s) and TT - UT = Delta T.
/// `None` before 1800.
pub fn tt_minus_utc_s(utc: NaiveDateTime) -> Option<f64> {
    match tai_minus_utc_s(utc) {
        Some(s) => Some(s + TT_MINUS_TAI_S),
        None => delta_t_s(utc.year(), utc.month()),
    }
}

/// The TT reading at a UTC instant; `None` before 1800.
pub fn utc_to_tt(utc: NaiveDateTime) -> Option<NaiveDateTime> {
    let dt = tt_minus_utc_s(utc)?;
    Some(utc + duration_from_s(dt))
}

/// A chrono duration from seconds, to the nanosecond.
pub fn duration_from_s(s: f64) -> Duration {
    Duration::nanoseconds((s * 1e9).round() as i64)
}

/// The Julian date of a calendar reading, in the same time scale as the reading.
/// Computed from whole days and the fraction separately; f64 resolution near JD 2.45e6 is ~40 us.
pub fn julian_date(t: NaiveDateTime) -> f64 {
    let days = (t.date() - NaiveDate::from_ymd_opt(2000, 1, 1).unwrap_or_default()).num_days();
    // Leap-second readings (second 60) are counted within the day they belong to.
    let secs = t.num_seconds_from_midnight() as f64 + t.nanosecond() as f64 * 1e-9;
    (JD_J2000 - 0.5 + days as f64) + secs / 86_400.0
}

/// Julian epoch J = 2000 + (JD_TT - 2451545) / 365.25 (docs/method/catalogue.md#observation-epoch).
pub fn julian_epoch(jd_tt: f64) -> f64 {
    2000.0 + (jd_tt - JD_J2000) / 365.25
}

/// The calendar reading of an MJD (MJD = JD - 2400000.5), same time scale.
pub fn from_mjd(mjd: f64) -> Option<NaiveDateTime> {
    if !mjd.is_finite() || mjd.abs() > 1e7 {
        return None;
    }
    let base = NaiveDate::from_ymd_opt(1858, 11, 17)?.and_hms_opt(0, 0, 0)?;
    let day = mjd.floor();
    Some(base + Duration::days(day as i64) + duration_from_s((mjd - day) * 86_400.0))
}

/// A header date: either a full instant or a calendar date whose time of day comes elsewhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitsDate {
    DateTime(NaiveDateTime),
    Date(NaiveDate),
}

/// Parses the forms of DATE-OBS met in practice:
/// `YYYY-MM-DD`, `YYYY-MM-DDThh:mm:ss[.fff...]` (also with a blank instead of `T`, with or
/// without seconds, with a trailing `Z`), the pre-2000 FITS form `DD/MM/YY` (19YY, FITS
/// standard 4.0 section 9.1.1) and `DD/MM/YYYY`.
pub fn parse_fits_date(value: &str) -> Result<FitsDate, Error> {
    let v = value.trim();
    let v = v.strip_suffix('Z').unwrap_or(v);
    if v.is_empty() {
        return Err(Error::value("empty date"));
    }
    if v.contains('/') {
        let parts: Vec<&str> = v.split('/').collect();
        if parts.len() != 3 {
            return Err(Error::value("expected DD/MM/YY or DD/MM/YYYY"));
        }
        let num = |s: &str| {
            s.trim()
                .parse::<u32>()
                .map_err(|_| Error::value(format!("{s:?} is not a number")))
        };
        let (d, m, y) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
        let year = match parts[2].trim().len() {
            2 => 1900 + y as i32,
            4 => y as i32,
            _ => return Err(Error::value("the year must have 2 or 4 digits")),
        };
        return NaiveDate::from_ymd_opt(year, m, d)
            .map(FitsDate::Date)
            .ok_or_else(|| Error::value(format!("no such date {d}/{m}/{year}")));
    }
    let (date_part, time_part) = match v.find(['T', ' ']) {
        Some(k) => (&v[..k], Some(v[k + 1..].trim())),
        None => (v, None),
    };
    // chrono's %Y takes 1-4 digits: "51-11-29" would be the year 51, not a date to reduce.
    if date_part.split('-').next().is_none_or(|y| y.len() != 4) {
        return Err(Error::value(format!(
            "date {date_part:?}: the year must have 4 digits (YYYY-MM-DD, or DD/MM/YY)"
        )));
    }
    let date = NaiveDate::parse_from_str(date_part, "%Y-%m-%d")
        .map_err(|e| Error::value(format!("date {date_part:?}: {e}")))?;
    if date.year() < DELTA_T_FIRST_YEAR {
        return Err(Error::value(format!(
            "date {date_part:?}: before {DELTA_T_FIRST_YEAR}, where no TT - UT is known"
        )));
    }
    match time_part {
        None | Some("") => Ok(FitsDate::Date(date)),
        Some(t) => Ok(FitsDate::DateTime(date.and_time(parse_time_of_day(t)?))),
    }
}

/// An epoch as a user writes one (`[input] epoch`, a frame table's epoch column).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EpochText {
    /// An ISO 8601 date or date-time, UTC; a bare date is midnight.
    Utc(NaiveDateTime),
    /// A Julian year (1800-2100), or a JD (> 2400000) converted to one.
    JulianYear(f64),
}

/// A user-written epoch that is none of the accepted forms.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{value:?}: {reason}")]
pub struct EpochError {
    pub value: String,
    pub reason: String,
}

/// The one parser of user-written epochs: an ISO 8601 UTC time (any DATE-OBS form), a Julian
/// year or a JD.
pub fn parse_epoch(s: &str) -> Result<EpochText, EpochError> {
    let err = |reason: String| EpochError {
        value: s.to_string(),
        reason,
    };
    if let Ok(v) = s.trim().parse::<f64>() {
        return if (f64::from(DELTA_T_FIRST_YEAR)..=2100.0).contains(&v) {
            Ok(EpochText::JulianYear(v))
        } else if v > 2_400_000.0 {
            Ok(EpochText::JulianYear(2000.0 + (v - 2_451_545.0) / 365.25))
        } else {
            Err(err(format!(
                "neither a Julian year ({DELTA_T_FIRST_YEAR}-2100) nor a JD"
            )))
        };
    }
    Ok(match parse_fits_date(s).map_err(|e| err(e.to_string()))? {
        FitsDate::DateTime(t) => EpochText::Utc(t),
        FitsDate::Date(d) => EpochText::Utc(d.and_hms_opt(0, 0, 0).unwrap_or_default()),
    })
}

impl EpochText {
    /// The instant, for a frame whose exposure start it gives; None for a bare Julian year.
    pub fn utc(self) -> Option<NaiveDateTime> {
        match self {
            EpochText::Utc(t) => Some(t),
            EpochText::JulianYear(_) => None,
        }
    }

    /// Julian year (TT) of the epoch: a UTC reading goes through [`utc_to_tt`] as a frame's
    /// DATE-OBS does; None before 1800 (no TT - UT there).
    pub fn julian_year_tt(self) -> Option<f64> {
        match self {
            EpochText::JulianYear(j) => Some(j),
            EpochText::Utc(t) => utc_to_tt(t).map(|tt| julian_epoch(julian_date(tt))),
        }
    }
}

/// Parses `hh:mm[:ss[.fff...]]` (TIME-OBS, UT, UTSTART). Fractions are kept to the nanosecond.
pub fn parse_time_of_day(value: &str) -> Result<NaiveTime, Error> {
    let v = value.trim();
    let fields: Vec<&str> = v.split(':').collect();
    if fields.len() < 2 || fields.len() > 3 {
        return Err(Error::value(format!("time {v:?}: expected hh:mm:ss")));
    }
    let int = |s: &str, what: &str| -> Result<u32, Error> {
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(Error::value(format!("time {v:?}: bad {what} {s:?}")));
        }
        s.parse::<u32>()
            .map_err(|_| Error::value(format!("time {v:?}: bad {what} {s:?}")))
    };
    let h = int(fields[0], "hour")?;
    let m = int(fields[1], "minute")?;
    let (s, ns) = match fields.get(2) {
        None => (0, 0),
        Some(sec) => {
            let (whole, frac) = match sec.split_once('.') {
                Some((w, f)) => (w, f),
                None => (*sec, ""),
            };
            let s = int(whole, "second")?;
            let ns = if frac.is_empty() {
                0
            } else {
                if !frac.bytes().all(|b| b.is_ascii_digit()) {
                    return Err(Error::value(format!("time {v:?}: bad fraction {frac:?}")));
                }
                let mut digits: String = frac.chars().take(9).collect();
                while digits.len() < 9 {
                    digits.push('0');
                }
                digits.parse::<u32>().unwrap_or(0)
            };
            (s, ns)
        }
    };
    if h > 23 || m > 59 || s > 60 {
        return Err(Error::value(format!("time {v:?}: out of range")));
    }
    // Second 60 (a leap second) is chrono's nanosecond >= 1e9 on second 59.
    let (s, ns) = if s == 60 {
        (59, ns + 1_000_000_000)
    } else {
        (s, ns)
    };
    NaiveTime::from_hms_nano_opt(h, m, s, ns)
        .ok_or_else(|| Error::value(format!("time {v:?}: out of range")))
}

/// The 2MASS form `yymmdd` of UT_DATE/ORDATE; two-digit years 50-99 are 19xx, 00-49 20xx.
pub fn parse_yymmdd(value: &str) -> Result<NaiveDate, Error> {
    let v = value.trim();
    if v.len() != 6 || !v.bytes().all(|b| b.is_ascii_digit()) {
        return Err(Error::value("expected yymmdd"));
    }
    let n = |a: usize| v[a..a + 2].parse::<u32>().unwrap_or(0);
    let yy = n(0) as i32;
    let year = if yy >= 50 { 1900 + yy } else { 2000 + yy };
    NaiveDate::from_ymd_opt(year, n(2), n(4))
        .ok_or_else(|| Error::value(format!("no such date {v}")))
}

#[cfg(test)]
mod tests {
    #[test]
    fn epochs_parse_as_utc_times_julian_years_or_jds() {
        use super::{EpochText, parse_epoch};
        // 2015-04-24T16:00 UTC = JD 2457137.1667 -> J2000 + 5592.1667 / 365.25 = J2015.31052
        let t = parse_epoch("2015-04-24T16:00:00Z").unwrap();
        assert!(matches!(t, EpochText::Utc(_)));
        // TT = UTC + 67.184 s in 2015: J2015.3105179 + 2.13e-6 yr.
        let tt = t.julian_year_tt().unwrap();
        assert!((tt - 2015.310520039).abs() < 1e-9, "{tt}");
        assert_eq!(parse_epoch("2015.31"), Ok(EpochText::JulianYear(2015.31)));
        let jd = parse_epoch("2457137.1667")
            .unwrap()
            .julian_year_tt()
            .unwrap();
        assert!((jd - 2015.31052).abs() < 1e-5);
        assert!(parse_epoch("1500").is_err());
        // A Julian year as far back as an ISO date reaches (Delta T from 1800).
        assert_eq!(parse_epoch("1895.3"), Ok(EpochText::JulianYear(1895.3)));
        // Before 1800 (no TT - UT) and a year that is not 4 digits are refused, not read as
        // the year 51 or 1750 and reduced without an epoch.
        for bad in ["1750-01-01", "51-11-29", "951-11-29T00:00:00"] {
            let e = parse_epoch(bad).unwrap_err().to_string();
            assert!(
                e.contains(bad) && (e.contains("1800") || e.contains("4 digits")),
                "{e}"
            );
        }
        assert!(
            parse_epoch("yesterday")
                .unwrap_err()
                .to_string()
                .contains("yesterday")
        );
        assert_eq!(
            parse_epoch("2015-04-24").unwrap().utc(),
            parse_epoch("2015-04-24T00:00").unwrap().utc()
        );
    }

    use super::*;

    fn dt(s: &str) -> NaiveDateTime {
        NaiveDateTime::parse_from_str(s, "%Y-%m-%dT%H:%M:%S%.f").unwrap()
    }

    #[test]
    fn leap_table_parses_to_the_known_steps() {
        // The table as it stood in the source before it moved to data/: a new Bulletin C step
        // is appended here too, so that an edit of the file is a deliberate one.
        const KNOWN: &[(i32, u32, f64)] = &[
            (1972, 1, 10.0),
            (1972, 7, 11.0),
            (1973, 1, 12.0),
            (1974, 1, 13.0),
            (1975, 1, 14.0),
            (1976, 1, 15.0),
            (1977, 1, 16.0),
            (1978, 1, 17.0),
            (1979, 1, 18.0),
            (1980, 1, 19.0),
            (1981, 7, 20.0),
            (1982, 7, 21.0),
            (1983, 7, 22.0),
            (1985, 7, 23.0),
            (1988, 1, 24.0),
            (1990, 1, 25.0),
            (1991, 1, 26.0),
            (1992, 7, 27.0),
            (1993, 7, 28.0),
            (1994, 7, 29.0),
            (1996, 1, 30.0),
            (1997, 7, 31.0),
            (1999, 1, 32.0),
            (2006, 1, 33.0),
            (2009, 1, 34.0),
            (2012, 7, 35.0),
            (2015, 7, 36.0),
            (2017, 1, 37.0),
        ];
        assert_eq!(leap_seconds(), KNOWN);
        assert!(parse_leap_seconds("1972 13 10").is_err());
        assert!(parse_leap_seconds("1972 1").is_err());
        assert!(parse_leap_seconds("1973 1 12\n1972 1 10").is_err());
    }

    #[test]
    fn tt_minus_utc_matches_the_leap_second_table() {
        // 2011: TAI - UTC = 34 s (since 2009-01-01), so TT - UTC = 66.184 s.
        let tt = utc_to_tt(dt("2011-02-24T12:00:00")).unwrap();
        assert_eq!(tt, dt("2011-02-24T12:01:06.184"));
        assert_eq!(tt_minus_utc_s(dt("2017-01-01T00:00:00")), Some(69.184));
        assert_eq!(tt_minus_utc_s(dt("2016-12-31T23:59:59")), Some(68.184));
        assert_eq!(tt_minus_utc_s(dt("1999-05-02T09:22:50")), Some(64.184));
        assert_eq!(tai_minus_utc_s(dt("1972-01-01T00:00:00")), Some(10.0));
        // 1971-12-31T23:59:59: the last rubber-second line, 4.2131700 + (41316.99999 - 39126)
        // x 0.002592 = 9.8924 s (UTC stepped by 0.107758 s to 10 s at the 1972 reform).
        let last = tai_minus_utc_s(dt("1971-12-31T23:59:59")).unwrap();
        assert!((last - 9.892_242).abs() < 1e-5, "{last}");
        // 1970-01-01T00:00:00, MJD 40587: 4.2131700 + 1461 x 0.002592 = 8.000082 s.
        let s = tai_minus_utc_s(dt("1970-01-01T00:00:00")).unwrap();
        assert!((s - 8.000_082).abs() < 1e-9, "{s}");
        // 1961-01-01T00:00:00, MJD 37300: the first line's 1.4228180 s.
        let s = tai_minus_utc_s(dt("1961-01-01T00:00:00")).unwrap();
        assert!((s - 1.422_818).abs() < 1e-9, "{s}");
        assert_eq!(tai_minus_utc_s(dt("1960-12-31T23:59:59")), None);
    }

    #[test]
    fn delta_t_before_1961_follows_the_measured_values() {
        // Measured Delta T (s) at January 1 of each year, Espenak & Meeus 2006 table 1 (from
        // Morrison & Stephenson 2004): the polynomials must stay within 1 s of them.
        for (year, measured) in [
            (1860, 7.9),
            (1880, -5.4),
            (1900, -2.8),
            (1910, 10.4),
            (1920, 21.2),
            (1930, 24.0),
            (1940, 24.3),
            (1950, 29.1),
            (1960, 33.2),
        ] {
            let d = delta_t_s(year, 1).unwrap();
            assert!((d - measured).abs() < 1.0, "{year}: {d} vs {measured}");
        }
        // Continuous into the rubber-second era: TT - UTC at 1961-01-01 from TAI - UTC
        // (1.4228 + 32.184 s) and from Delta T (33.5 s) agree within 0.2 s.
        let from_tai = tt_minus_utc_s(dt("1961-01-01T00:00:00")).unwrap();
        let from_dt = delta_t_s(1961, 1).unwrap();
        assert!((from_tai - from_dt).abs() < 0.2, "{from_tai} vs {from_dt}");
        assert_eq!(delta_t_s(1799, 12), None);
        assert_eq!(utc_to_tt(dt("1799-12-31T00:00:00")), None);
    }

    /// Issue 10: a plate dated "29/11/51" has epoch 1951.9. 1951-11-29T00:00 UTC is JD 2433979.5;
    /// Delta T at 1951 + 10.5/12 is 29.07 + 0.407 t - t^2/233 + t^3/2547 with t = 1.875, 29.8206 s;
    /// J = 2000 + (2433979.5 + 29.8206/86400 - 2451545)/365.25 = 1951.908283.
    #[test]
    fn the_old_date_form_of_1951_gives_its_epoch() {
        let d = match parse_fits_date("29/11/51").unwrap() {
            FitsDate::Date(d) => d,
            other => panic!("{other:?}"),
        };
        let t = d.and_hms_opt(0, 0, 0).unwrap();
        let dt_s = tt_minus_utc_s(t).unwrap();
        assert!((dt_s - 29.820_625).abs() < 1e-5, "{dt_s}");
        let j = julian_epoch(julian_date(utc_to_tt(t).unwrap()));
        assert!((j - 1951.908283).abs() < 1e-6, "{j}");
        assert!((j - 1951.9).abs() < 1e-2);
        let e = parse_epoch("1951-11-29").unwrap().julian_year_tt().unwrap();
        assert!((e - j).abs() < 1e-12);
        // 1968-06-15T12:00 UTC, rubber seconds: TAI - UTC = 4.2131700 + (40022.5 - 39126) x
        // 0.002592 = 6.536898 s.
        let s = tai_minus_utc_s(dt("1968-06-15T12:00:00")).unwrap();
        assert!((s - 6.536_898).abs() < 1e-6, "{s}");
    }

    #[test]
    fn julian_dates_and_epochs() {
        assert_eq!(julian_date(dt("2000-01-01T12:00:00")), JD_J2000);
        // MJD 58070.25254673 is DECam's MJD-OBS for DATE-OBS 2017-11-13T06:03:40.037227.
        let jd = julian_date(dt("2017-11-13T06:03:40.037227"));
        assert!((jd - 2_400_000.5 - 58070.25254673).abs() < 1e-8, "{jd}");
        // J2015.5 = JD 2457206.375 (Gaia DR2 reference epoch).
        assert!((julian_epoch(2_457_206.375) - 2015.5).abs() < 1e-12);
        let back = from_mjd(58070.25254673).unwrap();
        assert!((julian_date(back) - jd).abs() < 1e-8);
    }

    #[test]
    fn every_date_form_parses() {
        let full = |s: &str| match parse_fits_date(s).unwrap() {
            FitsDate::DateTime(t) => t,
            FitsDate::Date(d) => panic!("{s} gave date only {d}"),
        };
        let date = |s: &str| match parse_fits_date(s).unwrap() {
            FitsDate::Date(d) => d,
            FitsDate::DateTime(t) => panic!("{s} gave {t}"),
        };
        assert_eq!(full("2013-05-05T04:09:39"), dt("2013-05-05T04:09:39"));
        assert_eq!(
            full("2017-11-13T06:03:40.037227"),
            dt("2017-11-13T06:03:40.037227")
        );
        assert_eq!(full("2011-02-24T12:00:00.5Z"), dt("2011-02-24T12:00:00.5"));
        assert_eq!(full("2011-02-24 12:00"), dt("2011-02-24T12:00:00"));
        let d = NaiveDate::from_ymd_opt(1994, 3, 14).unwrap();
        assert_eq!(date("1994-03-14"), d);
        assert_eq!(date("14/03/94"), d);
        assert_eq!(date("14/03/1994"), d);
        assert_eq!(
            parse_yymmdd("990502").unwrap(),
            NaiveDate::from_ymd_opt(1999, 5, 2).unwrap()
        );
        assert_eq!(
            parse_time_of_day("09:22:50.09").unwrap(),
            NaiveTime::from_hms_milli_opt(9, 22, 50, 90).unwrap()
        );
        for bad in [
            "2011-13-01",
            "32/01/99",
            "yesterday",
            "2011-02-24T25:00:00",
            "1/2/345",
        ] {
            assert!(parse_fits_date(bad).is_err(), "{bad} accepted");
        }
        assert!(parse_time_of_day("12:3x:00").is_err());
    }
}
