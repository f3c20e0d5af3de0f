//! Figures, tables and run manifests from plain Sightline result data.
//!
//! This crate consumes plain data (vectors of numbers, labels, `serde_json::Value`) and depends on
//! no other Sightline crate. It writes:
//!
//! - figures as PNG and SVG ([`band_plot`], [`scatter_plot`], [`line_plot`]) with a bundled font,
//!   so they render without system fonts;
//! - tables as Markdown and JSON ([`Table`]) and numeric columns as CSV ([`write_csv`]);
//! - a run [`Manifest`] (tool, version, command line, configuration, seeds, start time, duration,
//!   and the size and SHA-256 digest of every file), written last.
//!
//! Every file is written to a temporary sibling and renamed into place ([`write_atomic`]), so an
//! interrupted run leaves complete files or none, and a directory with a `manifest.json` holds a
//! complete run; [`OutputDir::create`] refuses to reuse such a directory unless forced.
#![warn(missing_docs)]

pub mod atomic;
pub mod composite;
pub mod csv;
mod error;
pub mod heatmap;
pub mod manifest;
pub mod plot;
pub mod table;
mod text_raster;

pub use atomic::{write_atomic, OutputDir, MANIFEST_FILE};
pub use composite::{figure3_plot, ProfilePanel, TrackingPanel, TrackingSeries};
pub use csv::{read_csv, write_csv, CsvData};
pub use error::ReportError;
pub use manifest::{rfc3339_utc, sha256_hex, FileEntry, Manifest, RunInfo};
pub use plot::{
    band_plot, line_plot, scatter_plot, BandSeries, LineSeries, LineStyle, PlotFiles, ScatterSeries,
};
pub use table::{Cell, Table};
