//! Errors of the front door, each with its [`ErrorKind`].
//!
//! Numerical outcomes (infeasible, not solved, not certified) are not errors: they are a
//! [`Verdict`] carried with the result. An error says what input was wrong (and how to fix it)
//! or which file could not be read or written; [`Error::kind`] tells a front end which of the
//! two it is, without matching nested variants.

/// The name the command line and older code use for [`Error`].
pub use Error as CliError;

/// What kind of failure an [`Error`] or a [`Verdict`] is: the classes a front end reports
/// (the `sightline` exit codes, the Python exception classes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// Bad input: an unreadable or invalid config or data file, an invalid value, a bad
    /// combination of options. The message names the offending value and the fix.
    BadInput,
    /// The specification is infeasible: no controller meets it.
    Infeasible,
    /// The solver did not reach the requested accuracy (iteration or time limit, numerical
    /// trouble, or the post-solve verification failed).
    NotSolved,
    /// No certificate can be given (Theorem 4.1's condition does not hold).
    NotCertified,
    /// An output could not be written, or an internal failure.
    Io,
}

/// The outcome of a run that completed: what a front end reports besides the results.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Verdict {
    /// Solved (and, where a certificate was asked for, certified).
    Ok,
    /// Infeasible (or unbounded): no controller meets the specification.
    Infeasible,
    /// The solver did not reach the requested accuracy.
    NotSolved,
    /// Solved, but the certificate does not hold.
    NotCertified,
    /// `audit` found a sequence that breaks a certified bound (the certificate is wrong).
    Violation,
}

impl Verdict {
    /// The verdict of a synthesis status: optimal, infeasible (or unbounded), or not solved.
    pub fn of_status(status: sightline_sls::SynthesisStatus) -> Self {
        use sightline_sls::SynthesisStatus;
        match status {
            SynthesisStatus::Optimal => Verdict::Ok,
            SynthesisStatus::Infeasible | SynthesisStatus::Unbounded => Verdict::Infeasible,
            _ => Verdict::NotSolved,
        }
    }
}

/// What can go wrong before or around a computation. Numerical outcomes are not errors.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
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
    /// No certificate can be given, for the stated reason (kind
    /// [`ErrorKind::NotCertified`], as `certify`'s "not certified").
    #[error("not certified: {reason}")]
    NotCertified {
        /// Why.
        reason: String,
    },
}

impl Error {
    /// The kind of this error: [`ErrorKind::Io`] for outputs that cannot be written,
    /// [`ErrorKind::NotCertified`] when no certificate can be given, [`ErrorKind::BadInput`]
    /// for everything else (unreadable or invalid inputs).
    pub fn kind(&self) -> ErrorKind {
        use sightline_report::ReportError;
        use sightline_sim::SimError;
        match self {
            Error::Write { .. } => ErrorKind::Io,
            Error::NotCertified { .. } => ErrorKind::NotCertified,
            // An output that cannot be written (README: exit code 1), not bad input.
            Error::Sim(SimError::Report(
                ReportError::Io { .. } | ReportError::NotADirectory { .. },
            ))
            | Error::Sim(SimError::Vision(sightline_vision::VisionError::Io { .. })) => {
                ErrorKind::Io
            }
            Error::Serve(sightline_serve::ServeError::Io { .. })
            | Error::Serve(sightline_serve::ServeError::Mismatch { .. }) => ErrorKind::Io,
            Error::Deploy(e) if !e.is_bad_input() => ErrorKind::Io,
            _ => ErrorKind::BadInput,
        }
    }

    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}
