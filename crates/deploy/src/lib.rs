//! Deploying controllers: exports the Python control ecosystem loads directly.
#![warn(missing_docs)]

pub mod export;

/// What can go wrong in this crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DeployError {
    /// Writing an `.npz` archive failed.
    #[error("writing the npz archive ({array}): {message}")]
    Npz {
        /// The array being written.
        array: String,
        /// The writer's message.
        message: String,
    },
}

impl DeployError {
    /// `true` when the error is the user's input (CLI exit code 2), `false` for a failure to
    /// write or compute (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, DeployError::Npz { .. })
    }
}
