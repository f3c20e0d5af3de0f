//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong while writing figures, tables and manifests.
///
/// Every variant names the offending path, series or value and, where there is one, what would
/// fix it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// An I/O operation on `path` failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done ("create", "write", "rename", ...).
        op: &'static str,
        /// The file or directory involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The output directory already holds the results of an earlier run.
    #[error(
        "output directory {dir} already holds results (manifest.json); \
         pass --force to overwrite them or choose another directory"
    )]
    ResultsExist {
        /// The directory that holds `manifest.json`.
        dir: PathBuf,
    },
    /// A path that should be a directory is something else.
    #[error("{path} exists and is not a directory; choose another output directory")]
    NotADirectory {
        /// The offending path.
        path: PathBuf,
    },
    /// A destination path has no file name or no parent directory.
    #[error("invalid output path {path}: {reason}")]
    InvalidPath {
        /// The offending path.
        path: PathBuf,
        /// Why it cannot be used.
        reason: &'static str,
    },
    /// The plotting backend failed while drawing or saving `path`.
    #[error("plotting backend failed on {path}: {message}")]
    Plot {
        /// The figure file being drawn.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// The bundled font could not be registered with the plotting library.
    #[error("bundled font {name} could not be registered")]
    Font {
        /// Which font.
        name: &'static str,
    },
    /// Two arrays that must have the same length do not.
    #[error("series {series:?}: {field} has {got} values but {expected} were expected (the length of {reference})")]
    LengthMismatch {
        /// The series (or table / CSV column) label.
        series: String,
        /// The array that has the wrong length.
        field: &'static str,
        /// The array whose length sets the expectation.
        reference: &'static str,
        /// The expected length.
        expected: usize,
        /// The actual length.
        got: usize,
    },
    /// There is nothing to draw or write.
    #[error("{what} is empty; give at least one {needs}")]
    Empty {
        /// What is empty.
        what: String,
        /// What must be supplied.
        needs: &'static str,
    },
    /// A value that is drawn is NaN or infinite.
    #[error("series {series:?}: {field}[{index}] = {value} is not finite; remove or replace it before plotting")]
    NonFinite {
        /// The series label.
        series: String,
        /// The array holding the value.
        field: &'static str,
        /// Its index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A value on a logarithmic axis is zero or negative.
    #[error("series {series:?}: {field}[{index}] = {value} cannot be drawn on a log axis; use a linear axis or drop the value")]
    NonPositiveOnLogAxis {
        /// The series label.
        series: String,
        /// The array holding the value.
        field: &'static str,
        /// Its index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A quartile band is not ordered `lower <= median <= upper`.
    #[error("series {series:?}: at index {index} the band is not ordered (lower {lower}, median {median}, upper {upper})")]
    BandOrder {
        /// The series label.
        series: String,
        /// The index where the order fails.
        index: usize,
        /// Lower value.
        lower: f64,
        /// Median value.
        median: f64,
        /// Upper value.
        upper: f64,
    },
    /// A table row has the wrong number of cells.
    #[error("table row {row} has {got} cells but the header has {expected} columns")]
    RowLength {
        /// Row index (0-based, header excluded).
        row: usize,
        /// Number of header columns.
        expected: usize,
        /// Number of cells in the row.
        got: usize,
    },
    /// JSON (de)serialisation of `path` failed.
    #[error("JSON for {path}: {source}")]
    Json {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        source: serde_json::Error,
    },
    /// A CSV file could not be parsed.
    #[error("{path}, line {line}: {message}")]
    CsvParse {
        /// The file involved.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A file listed for the manifest lies outside the output directory.
    #[error(
        "{path} is not inside the output directory {dir}; the manifest lists only files of the run"
    )]
    OutsideOutputDir {
        /// The offending file.
        path: PathBuf,
        /// The output directory.
        dir: PathBuf,
    },
}

impl ReportError {
    /// Builds an [`ReportError::Io`] (used with `map_err`).
    pub(crate) fn io(
        op: &'static str,
        path: impl Into<PathBuf>,
    ) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| ReportError::Io { op, path, source }
    }
}
