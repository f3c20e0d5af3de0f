//! Sightline's front door: the library behind the `sightline` command.
//!
//! Everything a front end (the command line, a Python binding, a user's own program) needs to go
//! from a plant and perception data to a certified controller:
//!
//! - the synthesis config schema ([`config`]) and the built-in configs ([`presets`]);
//! - nominal and robust synthesis with their reports ([`synth::run_nominal`], [`robust::run`]);
//! - the controller files: FIR ([`synth::save_controller`], [`synth::load_controller`],
//!   validated by [`controller_file`]), state space ([`ss_file`]) and `.npz` ([`export`]);
//! - certificate specifications ([`spec`]), the `certify`, `audit` and `reduce` runs;
//! - the whole `design` pipeline ([`design::run`]: typed request in, a directory out);
//! - frames of the built-in street scene ([`render`]) and the Section 4.4 report ([`necessity`]);
//! - the synthesis and renderer benchmarks of `sightline bench` ([`mod@bench`]).
//!
//! Numerical outcomes are a [`Verdict`] returned with the result; an [`Error`] is bad input or
//! I/O and says its [`ErrorKind`], so a front end maps it (to an exit code, an exception class)
//! without matching nested variants. Nothing here prints results or exits.
//!
//! ```
//! use sightline_front::{config::Config, presets, synth, ErrorKind, Verdict};
//!
//! let mut cfg = Config::from_toml(presets::preset("paper-waypoint")?, "preset paper-waypoint")?;
//! cfg.synthesis.horizon = 20;
//! let (s, _report) = synth::run_nominal(&cfg)?;
//! assert_eq!(Verdict::of_status(s.status), Verdict::Ok);
//! let err = presets::preset("no-such-preset").unwrap_err();
//! assert_eq!(err.kind(), ErrorKind::BadInput);
//! # Ok::<(), sightline_front::Error>(())
//! ```

pub mod audit;
pub mod bench;
pub mod certify;
pub mod config;
pub mod controller_file;
pub mod design;
pub mod error;
pub mod export;
pub mod fsutil;
pub mod necessity;
pub mod presets;
pub mod reduce;
pub mod reference;
pub mod render;
pub mod robust;
pub mod spec;
pub mod ss_file;
pub mod synth;

pub use error::{CliError, Error, ErrorKind, Verdict};
