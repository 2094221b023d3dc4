use std::path::PathBuf;

/// Everything that can go wrong reading a reference catalogue. Every variant names the file,
/// except `KdTree`, which concerns the search structure built over any point set.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("catalogue {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A value that cannot be read; `at` is e.g. "line 57 (data row 55)" or "row 12".
    #[error("catalogue {path}: {at}, column '{column}': {message}")]
    Value {
        path: PathBuf,
        at: String,
        column: String,
        message: String,
    },
    /// A row whose shape is wrong (wrong field count, broken quoting, truncated record).
    #[error("catalogue {path}: {at}: {message}")]
    Row {
        path: PathBuf,
        at: String,
        message: String,
    },
    #[error(
        "catalogue {path}: no column for {field} (looked for {looked_for}); name it in the column mapping"
    )]
    MissingColumn {
        path: PathBuf,
        field: &'static str,
        looked_for: String,
    },
    #[error("catalogue {path}: column '{column}' has unit '{unit}', expected {expected}")]
    Unit {
        path: PathBuf,
        column: String,
        unit: String,
        expected: &'static str,
    },
    /// Header or structure problems: bad ECSV/YAML header, FITS without a table, VOTable without TABLE...
    #[error("catalogue {path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error(
        "catalogue {path}: {at}: no reference epoch (no ref_epoch value, no epoch declared in the file); \
         set data_release = \"dr2\" | \"edr3\" | \"dr3\" or ref_epoch_jyear in the catalogue parameters"
    )]
    NoEpoch { path: PathBuf, at: String },
    #[error("catalogue {path}: invalid parameters: {message}")]
    Params { path: PathBuf, message: String },
    #[error("k-d tree")]
    KdTree(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// A syntax error of the XML tokenizer, a VOTable stream or an ECSV header, found before the
/// file is known: the reader reports it as `Error::Format` with the path.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub(crate) struct Syntax(pub(crate) String);

impl Syntax {
    pub(crate) fn new(message: impl Into<String>) -> Self {
        Syntax(message.into())
    }
}
