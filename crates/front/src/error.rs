//! Errors of the command-line layer.

use crate::exit;

/// What can go wrong before or around a computation. Numerical outcomes are not errors.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CliError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A config file does not parse or has unknown keys.
    #[error("{path}: {message}")]
    Parse {
        /// The file (or `<preset NAME>`).
        path: String,
        /// The parser's message (it names the key and line).
        message: String,
    },
    /// A config value is invalid.
    #[error("invalid {field}: {message}")]
    Invalid {
        /// The offending field, as a TOML path (`system.b`, `robust.radius`, ...).
        field: String,
        /// What is wrong and what would fix it.
        message: String,
    },
    /// Invalid input to the synthesis layer.
    #[error(transparent)]
    Sls(#[from] sightline_sls::SlsError),
    /// Invalid input to the LTI layer.
    #[error(transparent)]
    Lti(#[from] sightline_lti::LtiError),
    /// Invalid input to the robust layer.
    #[error(transparent)]
    Robust(#[from] sightline_robust::RobustError),
    /// The synthetic experiment failed (bad config, existing results, I/O).
    #[error(transparent)]
    Sim(#[from] sightline_sim::SimError),
    /// Serving a controller failed (address, socket).
    #[error(transparent)]
    Serve(#[from] sightline_serve::ServeError),
    /// Exporting, designing or reducing a controller failed.
    #[error(transparent)]
    Deploy(#[from] sightline_deploy::DeployError),
    /// Command-line usage.
    #[error("{0}")]
    Usage(String),
    /// No certificate can be given, for the stated reason (exit code 5, as `certify`'s "not
    /// certified").
    #[error("not certified: {reason}")]
    NotCertified {
        /// Why.
        reason: String,
    },
}

impl CliError {
    /// Exit code for this error.
    pub fn exit_code(&self) -> i32 {
        use sightline_report::ReportError;
        use sightline_sim::SimError;
        match self {
            CliError::Write { .. } => exit::FAILURE,
            CliError::NotCertified { .. } => exit::NOT_CERTIFIED,
            // An output that cannot be written (README: exit code 1), not bad input.
            CliError::Sim(SimError::Report(
                ReportError::Io { .. } | ReportError::NotADirectory { .. },
            ))
            | CliError::Sim(SimError::Vision(sightline_vision::VisionError::Io { .. })) => {
                exit::FAILURE
            }
            CliError::Serve(sightline_serve::ServeError::Io { .. })
            | CliError::Serve(sightline_serve::ServeError::Mismatch { .. }) => exit::FAILURE,
            CliError::Deploy(e) if !e.is_bad_input() => exit::FAILURE,
            _ => exit::BAD_INPUT,
        }
    }

    /// Shorthand for [`CliError::Invalid`].
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        CliError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}
