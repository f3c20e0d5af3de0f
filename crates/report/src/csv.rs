//! Numeric columns written to and read from CSV.
//!
//! Format: one header line of column names, then one line per row, comma separated, `\n` line
//! ends. Numbers are written with Rust's shortest round-trip representation (`{:?}` of `f64`,
//! e.g. `0.1`, `1e-7`, `NaN`, `inf`), so reading a file back gives bit-identical values; Python's
//! `float()` and numpy read the same strings. Names containing `,`, `"` or line breaks are quoted
//! as in RFC 4180.

use std::path::Path;

use crate::atomic::write_atomic;
use crate::ReportError;

/// Renders named columns of equal length as CSV text.
pub fn csv_string(header: &[&str], columns: &[&[f64]]) -> Result<String, ReportError> {
    if header.is_empty() {
        return Err(ReportError::Empty {
            what: "CSV header".into(),
            needs: "column",
        });
    }
    if header.len() != columns.len() {
        return Err(ReportError::LengthMismatch {
            series: "CSV".into(),
            field: "columns",
            reference: "header",
            expected: header.len(),
            got: columns.len(),
        });
    }
    let n = columns[0].len();
    for (name, col) in header.iter().zip(columns) {
        if col.len() != n {
            return Err(ReportError::LengthMismatch {
                series: (*name).to_string(),
                field: "column",
                reference: "first column",
                expected: n,
                got: col.len(),
            });
        }
    }
    let mut out = header
        .iter()
        .map(|h| quote(h))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for i in 0..n {
        for (j, col) in columns.iter().enumerate() {
            if j > 0 {
                out.push(',');
            }
            out.push_str(&format!("{:?}", col[i]));
        }
        out.push('\n');
    }
    Ok(out)
}

/// Writes named columns of equal length to `path` as CSV, atomically.
pub fn write_csv(
    path: impl AsRef<Path>,
    header: &[&str],
    columns: &[&[f64]],
) -> Result<(), ReportError> {
    write_atomic(path, csv_string(header, columns)?.as_bytes())
}

/// Numeric CSV data read back: column names and columns.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvData {
    /// Column names.
    pub header: Vec<String>,
    /// One vector per column.
    pub columns: Vec<Vec<f64>>,
}

/// Reads a file written by [`write_csv`] (header line, then numeric rows).
pub fn read_csv(path: impl AsRef<Path>) -> Result<CsvData, ReportError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(ReportError::io("read", path))?;
    parse_csv(&text).map_err(|(line, message)| ReportError::CsvParse {
        path: path.to_path_buf(),
        line,
        message,
    })
}

/// Parses CSV text with a header line and numeric rows; errors carry (1-based line, message).
fn parse_csv(text: &str) -> Result<CsvData, (usize, String)> {
    let mut lines = text.lines().enumerate();
    let (_, head) = lines
        .next()
        .ok_or((1, "file is empty; expected a header line".to_string()))?;
    let header = split_header(head).map_err(|m| (1, m))?;
    let mut columns = vec![Vec::new(); header.len()];
    for (i, line) in lines {
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != header.len() {
            return Err((
                i + 1,
                format!(
                    "{} fields, but the header has {}",
                    fields.len(),
                    header.len()
                ),
            ));
        }
        for (col, f) in columns.iter_mut().zip(fields) {
            let v = f
                .trim()
                .parse::<f64>()
                .map_err(|_| (i + 1, format!("{f:?} is not a number")))?;
            col.push(v);
        }
    }
    Ok(CsvData { header, columns })
}

fn quote(name: &str) -> String {
    if name.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", name.replace('"', "\"\""))
    } else {
        name.to_string()
    }
}

/// Splits a header line, honouring RFC 4180 quotes.
fn split_header(line: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut at_start = true;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    cur.push('"');
                    chars.next();
                } else {
                    quoted = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == '"' && at_start {
            quoted = true;
            at_start = false;
        } else if c == ',' {
            out.push(std::mem::take(&mut cur));
            at_start = true;
        } else {
            cur.push(c);
            at_start = false;
        }
    }
    if quoted {
        return Err("unterminated quoted column name".into());
    }
    out.push(cur);
    Ok(out)
}
