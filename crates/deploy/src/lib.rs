//! Deploying controllers: exports the Python control ecosystem loads directly.
#![warn(missing_docs)]

pub mod export;
pub mod feedforward;
pub mod reduce;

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
    /// The controller's state matrix is not stable: its Gramians do not exist.
    #[error(
        "the controller is not stable: the {gramian} Gramian series did not converge after {doublings} \
         doublings (A_K^(2^j) does not decay); balanced truncation needs a controller with rho(A_K) < 1"
    )]
    Unstable {
        /// `controllability` or `observability`.
        gramian: &'static str,
        /// Doublings done.
        doublings: usize,
    },
    /// A controller matrix has a non-finite entry.
    #[error("controller matrix {matrix} has the entry {value}; every entry must be finite")]
    NonFinite {
        /// `A_K`, `B_K`, `C_K` or `D_K`.
        matrix: &'static str,
        /// The entry.
        value: f64,
    },
    /// A requested order above what the Hankel singular values support.
    #[error(
        "order {order} is too large: the controller (order {full}) has {max} Hankel singular values \
         above 1e-13 sigma_1; give --order at most {max}"
    )]
    OrderTooLarge {
        /// Requested.
        order: usize,
        /// Largest possible.
        max: usize,
        /// Order of the full controller.
        full: usize,
    },
    /// A setting out of range.
    #[error("{what} = {value} is not allowed: give a finite positive number")]
    InvalidSetting {
        /// The setting.
        what: String,
        /// Its value.
        value: f64,
    },
    /// A decomposition failed.
    #[error("{what} failed: {reason}")]
    Numerical {
        /// What was computed.
        what: String,
        /// Why it failed.
        reason: String,
    },
}

impl DeployError {
    /// `true` when the error is the user's input (CLI exit code 2), `false` for a failure to
    /// write or compute (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        !matches!(
            self,
            DeployError::Npz { .. } | DeployError::Numerical { .. }
        )
    }
}
