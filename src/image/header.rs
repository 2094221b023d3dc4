//! FITS header cards: typed values for writing and a read-only view of a whole header.

/// The value of one header keyword.
#[derive(Debug, Clone, PartialEq)]
pub enum CardValue {
    Str(String),
    Float(f64),
    Int(i64),
    Bool(bool),
}

/// One keyword card: `KEY = value / comment`. Keys are stored upper case.
#[derive(Debug, Clone, PartialEq)]
pub struct Card {
    pub key: String,
    pub value: CardValue,
    pub comment: String,
}

impl Card {
    pub fn new(key: &str, value: CardValue, comment: &str) -> Self {
        Card {
            key: key.trim().to_ascii_uppercase(),
            value,
            comment: comment.to_string(),
        }
    }
    pub fn str(key: &str, value: &str, comment: &str) -> Self {
        Self::new(key, CardValue::Str(value.to_string()), comment)
    }
    pub fn float(key: &str, value: f64, comment: &str) -> Self {
        Self::new(key, CardValue::Float(value), comment)
    }
    pub fn int(key: &str, value: i64, comment: &str) -> Self {
        Self::new(key, CardValue::Int(value), comment)
    }
    pub fn bool(key: &str, value: bool, comment: &str) -> Self {
        Self::new(key, CardValue::Bool(value), comment)
    }
}

/// Keywords that describe the HDU's layout (or its tile compression) rather than the observation.
/// They stay in [`Header::records`] but are left out of [`Header::cards`], so a header read from a
/// compressed file and from a plain one compare equal, and a header can be written back as is.
pub(crate) fn is_structural(key: &str) -> bool {
    const FIXED: &[&str] = &[
        "SIMPLE", "XTENSION", "BITPIX", "NAXIS", "EXTEND", "PCOUNT", "GCOUNT", "TFIELDS", "END",
        "CHECKSUM", "DATASUM", "ZIMAGE", "ZBITPIX", "ZNAXIS", "ZCMPTYPE", "ZTENSION", "ZPCOUNT",
        "ZGCOUNT", "ZQUANTIZ", "ZDITHER0", "ZSIMPLE", "ZEXTEND", "ZBLANK", "ZSCALE", "ZZERO",
        "ZHECKSUM", "ZDATASUM", "BZERO", "BSCALE", "BLANK",
    ];
    const INDEXED: &[&str] = &[
        "NAXIS", "TTYPE", "TFORM", "TUNIT", "TSCAL", "TZERO", "TNULL", "TDIM", "ZNAXIS", "ZTILE",
        "ZNAME", "ZVAL",
    ];
    if FIXED.contains(&key) {
        return true;
    }
    INDEXED.iter().any(|p| {
        key.strip_prefix(p)
            .is_some_and(|rest| !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()))
    })
}

/// A header as read from a file: the valued keyword cards in file order (structural keywords
/// left out), and every raw 80-character record (COMMENT, HISTORY and structural ones included).
///
/// When the image lives in an extension that inherits the primary header (INHERIT = T, or a
/// primary HDU without data), the primary's cards come first and the extension's after them;
/// lookups return the LAST card with a key, so the extension's value takes precedence.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Header {
    cards: Vec<Card>,
    records: Vec<String>,
    bzero: f64,
    bscale: f64,
    blank: Option<i64>,
    bitpix: i32,
}

impl Header {
    /// A header made of these cards (for tests and for callers building metadata by hand).
    pub fn from_cards(cards: Vec<Card>) -> Self {
        Header {
            cards,
            records: Vec::new(),
            bzero: 0.0,
            bscale: 1.0,
            blank: None,
            bitpix: -32,
        }
    }

    pub(crate) fn from_parts(
        cards: Vec<Card>,
        records: Vec<String>,
        bitpix: i32,
        bzero: f64,
        bscale: f64,
        blank: Option<i64>,
    ) -> Self {
        Header {
            cards,
            records,
            bzero,
            bscale,
            blank,
            bitpix,
        }
    }

    /// The valued cards, in file order (primary first when inherited).
    pub fn cards(&self) -> &[Card] {
        &self.cards
    }

    /// Every 80-character record of the header(s), as stored in the file.
    pub fn records(&self) -> &[String] {
        &self.records
    }

    /// The value of `key` (case-insensitive); the last card wins.
    pub fn get(&self, key: &str) -> Option<&CardValue> {
        let key = key.trim().to_ascii_uppercase();
        self.cards
            .iter()
            .rev()
            .find(|c| c.key == key)
            .map(|c| &c.value)
    }

    /// The card of `key` (value and comment).
    pub fn card(&self, key: &str) -> Option<&Card> {
        let key = key.trim().to_ascii_uppercase();
        self.cards.iter().rev().find(|c| c.key == key)
    }

    pub fn contains(&self, key: &str) -> bool {
        self.get(key).is_some()
    }

    /// A string value (trailing blanks removed, as FITS says they are not significant).
    /// Numbers and booleans are not converted: `None`.
    pub fn get_str(&self, key: &str) -> Option<&str> {
        match self.get(key)? {
            CardValue::Str(s) => Some(s.as_str()),
            _ => None,
        }
    }

    /// A numeric value; an integer card converts. Strings are not parsed: `None`.
    pub fn get_f64(&self, key: &str) -> Option<f64> {
        match self.get(key)? {
            CardValue::Float(v) => Some(*v),
            CardValue::Int(v) => Some(*v as f64),
            _ => None,
        }
    }

    /// An integer value; a float card with an integral value converts.
    pub fn get_i64(&self, key: &str) -> Option<i64> {
        match self.get(key)? {
            CardValue::Int(v) => Some(*v),
            CardValue::Float(v) if v.fract() == 0.0 && v.abs() < 9.0e15 => Some(*v as i64),
            _ => None,
        }
    }

    pub fn get_bool(&self, key: &str) -> Option<bool> {
        match self.get(key)? {
            CardValue::Bool(b) => Some(*b),
            _ => None,
        }
    }

    /// BITPIX of the image as stored (ZBITPIX for a tile-compressed image).
    pub fn bitpix(&self) -> i32 {
        self.bitpix
    }
    /// BZERO (0 when absent).
    pub fn bzero(&self) -> f64 {
        self.bzero
    }
    /// BSCALE (1 when absent).
    pub fn bscale(&self) -> f64 {
        self.bscale
    }
    /// BLANK of an integer image (ZBLANK for a compressed one), if any.
    pub fn blank(&self) -> Option<i64> {
        self.blank
    }
}

/// Parses the value field of a card as cfitsio returns it (`'text'`, `T`, `42`, `1.5D3`).
/// `None` for an empty (undefined) value. Complex values stay strings.
pub(crate) fn parse_value(raw: &str) -> Option<CardValue> {
    let v = raw.trim();
    if v.is_empty() {
        return None;
    }
    if let Some(inner) = v.strip_prefix('\'') {
        let inner = inner.strip_suffix('\'').unwrap_or(inner);
        return Some(CardValue::Str(
            inner.replace("''", "'").trim_end().to_string(),
        ));
    }
    match v {
        "T" => return Some(CardValue::Bool(true)),
        "F" => return Some(CardValue::Bool(false)),
        _ => {}
    }
    if let Ok(i) = v.trim_start_matches('+').parse::<i64>() {
        return Some(CardValue::Int(i));
    }
    let fortran = v.replace(['D', 'd'], "E");
    if let Ok(f) = fortran.parse::<f64>() {
        return Some(CardValue::Float(f));
    }
    Some(CardValue::Str(v.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_as_fits_writes_them() {
        assert_eq!(parse_value("'abc  '"), Some(CardValue::Str("abc".into())));
        assert_eq!(
            parse_value("'O''Neil'"),
            Some(CardValue::Str("O'Neil".into()))
        );
        assert_eq!(parse_value("T"), Some(CardValue::Bool(true)));
        assert_eq!(parse_value("-42"), Some(CardValue::Int(-42)));
        assert_eq!(parse_value("1.5D3"), Some(CardValue::Float(1500.0)));
        assert_eq!(parse_value("256."), Some(CardValue::Float(256.0)));
        assert_eq!(parse_value("  "), None);
    }

    #[test]
    fn last_card_wins_and_keys_are_case_insensitive() {
        let h = Header::from_cards(vec![
            Card::float("EXPTIME", 10.0, ""),
            Card::int("exptime", 20, ""),
        ]);
        assert_eq!(h.get_f64("ExpTime"), Some(20.0));
        assert_eq!(h.get_i64("EXPTIME"), Some(20));
        assert_eq!(h.get_str("EXPTIME"), None);
    }

    #[test]
    fn structural_keys_are_recognised() {
        assert!(is_structural("NAXIS2"));
        assert!(is_structural("ZTILE1"));
        assert!(is_structural("TFORM12"));
        assert!(!is_structural("NAXISX"));
        assert!(!is_structural("DATE-OBS"));
    }
}
