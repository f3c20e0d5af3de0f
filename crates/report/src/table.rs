//! Tables written as Markdown (for people) and as JSON (for programs), from the same data.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::atomic::write_atomic;
use crate::ReportError;

/// One table cell.
///
/// In JSON a cell is the bare value (string, integer or number); non-finite floats become `null`
/// (JSON has no NaN or infinity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Cell {
    /// An integer (counts, indices, horizons).
    Int(i64),
    /// A real number.
    Float(f64),
    /// Text (names, statuses).
    Text(String),
}

impl From<&str> for Cell {
    fn from(s: &str) -> Self {
        Cell::Text(s.to_string())
    }
}
impl From<String> for Cell {
    fn from(s: String) -> Self {
        Cell::Text(s)
    }
}
impl From<f64> for Cell {
    fn from(v: f64) -> Self {
        Cell::Float(v)
    }
}
impl From<i64> for Cell {
    fn from(v: i64) -> Self {
        Cell::Int(v)
    }
}
impl From<usize> for Cell {
    fn from(v: usize) -> Self {
        // Saturate rather than wrap: no table in this project comes near 2^63 rows.
        Cell::Int(i64::try_from(v).unwrap_or(i64::MAX))
    }
}

/// A table: a header and rows of the same width.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Column names (with units, e.g. `"median error (m)"`).
    pub columns: Vec<String>,
    /// Rows, each with one cell per column.
    pub rows: Vec<Vec<Cell>>,
    /// Significant digits used for floats in Markdown; `None` prints the shortest representation
    /// that round-trips. JSON always carries the full value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub markdown_digits: Option<usize>,
}

impl Table {
    /// A table with the given header and no rows.
    pub fn new<S: Into<String>>(columns: impl IntoIterator<Item = S>) -> Self {
        Self {
            columns: columns.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
            markdown_digits: None,
        }
    }

    /// Sets the significant digits used for floats in Markdown (see [`Table::markdown_digits`]).
    pub fn with_markdown_digits(mut self, digits: usize) -> Self {
        self.markdown_digits = Some(digits.max(1));
        self
    }

    /// Appends a row; fails if its width differs from the header's.
    pub fn push_row(&mut self, row: Vec<Cell>) -> Result<(), ReportError> {
        if row.len() != self.columns.len() {
            return Err(ReportError::RowLength {
                row: self.rows.len(),
                expected: self.columns.len(),
                got: row.len(),
            });
        }
        self.rows.push(row);
        Ok(())
    }

    /// Checks every row's width (for tables built by filling the public fields).
    pub fn validate(&self) -> Result<(), ReportError> {
        if self.columns.is_empty() {
            return Err(ReportError::Empty {
                what: "table header".into(),
                needs: "column name",
            });
        }
        for (i, r) in self.rows.iter().enumerate() {
            if r.len() != self.columns.len() {
                return Err(ReportError::RowLength {
                    row: i,
                    expected: self.columns.len(),
                    got: r.len(),
                });
            }
        }
        Ok(())
    }

    /// The table as a GitHub-flavoured Markdown table (header, separator, one line per row;
    /// numbers right-aligned, `|` in text escaped).
    pub fn to_markdown(&self) -> Result<String, ReportError> {
        self.validate()?;
        let numeric: Vec<bool> = (0..self.columns.len())
            .map(|j| {
                !self.rows.is_empty()
                    && self
                        .rows
                        .iter()
                        .all(|r| matches!(r[j], Cell::Int(_) | Cell::Float(_)))
            })
            .collect();
        let mut out = String::new();
        out.push('|');
        for c in &self.columns {
            out.push_str(&format!(" {} |", escape_md(c)));
        }
        out.push_str("\n|");
        for &num in &numeric {
            out.push_str(if num { " ---: |" } else { " --- |" });
        }
        out.push('\n');
        for r in &self.rows {
            out.push('|');
            for c in r {
                out.push_str(&format!(" {} |", self.cell_markdown(c)));
            }
            out.push('\n');
        }
        Ok(out)
    }

    fn cell_markdown(&self, c: &Cell) -> String {
        match c {
            Cell::Int(v) => v.to_string(),
            Cell::Float(v) => match self.markdown_digits {
                Some(d) => format_significant(*v, d),
                None => format!("{v}"),
            },
            Cell::Text(s) => escape_md(s),
        }
    }

    /// The table as JSON: `{"columns": [...], "rows": [[...], ...]}`.
    pub fn to_json(&self) -> Result<serde_json::Value, ReportError> {
        self.validate()?;
        Ok(serde_json::json!({ "columns": self.columns, "rows": self.rows }))
    }

    /// Writes the Markdown form to `path` atomically.
    pub fn write_markdown(&self, path: impl AsRef<Path>) -> Result<(), ReportError> {
        write_atomic(path, self.to_markdown()?.as_bytes())
    }

    /// Writes the JSON form to `path` atomically (pretty-printed).
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<(), ReportError> {
        let path = path.as_ref();
        let mut text =
            serde_json::to_string_pretty(&self.to_json()?).map_err(|source| ReportError::Json {
                path: path.to_path_buf(),
                source,
            })?;
        text.push('\n');
        write_atomic(path, text.as_bytes())
    }

    /// Writes `STEM.md` and `STEM.json`; returns both paths.
    pub fn write_both(
        &self,
        path_stem: impl AsRef<Path>,
    ) -> Result<(std::path::PathBuf, std::path::PathBuf), ReportError> {
        let stem = path_stem.as_ref();
        let md = crate::atomic::with_suffix(stem, "md")?;
        let json = crate::atomic::with_suffix(stem, "json")?;
        self.write_markdown(&md)?;
        self.write_json(&json)?;
        Ok((md, json))
    }
}

/// Escapes characters that would break a Markdown table cell.
fn escape_md(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// `v` with `digits` significant digits: fixed notation for magnitudes in `[1e-3, 1e6)`,
/// scientific otherwise.
pub(crate) fn format_significant(v: f64, digits: usize) -> String {
    let digits = digits.max(1);
    if !v.is_finite() || v == 0.0 {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor() as i32;
    if (-3..6).contains(&mag) {
        let decimals = (digits as i32 - 1 - mag).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.prec$e}", prec = digits - 1)
    }
}
