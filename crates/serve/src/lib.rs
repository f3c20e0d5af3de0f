//! Serve a controller to someone else's loop: a line-delimited JSON protocol over TCP (loopback)
//! or stdin/stdout.
//!
//! One JSON object per line in, one JSON object per line out, in order:
//!
//! | request | reply |
//! |---|---|
//! | `{"y": [y_0, .., y_{p-1}]}` | `{"u": [u_0, .., u_{m-1}], "k": k}` (`k`: index of this step, 0 after a reset) |
//! | `{"reset": true}` | `{"reset": true, "k": 0}` |
//! | `{"state": true}` | `{"state": {"k": k, "xi": [..]}}` (the controller state before step `k`) |
//! | `{"restore": {"k": k, "xi": [..]}}` | `{"restore": true, "k": k}` |
//! | anything else | `{"error": "...", "line": i}` (`i`: 1-based line number on the connection) |
//!
//! The controller is the state-space realisation `xi_{k+1} = A_K xi_k + B_K y_k`,
//! `u_k = C_K xi_k + D_K y_k`, `xi_0 = 0` ([`ServedController`]); every connection has its own
//! state. A two-degree-of-freedom controller (a controller file with a feedforward plan) applies
//! `u_k = u_ff(k) + K(y - q)(k)` instead, with `k` the step index of the reply (steps since the
//! connection's start or its last reset; a restored checkpoint's `k`): the client sends the raw
//! measurement `y` and starts its plant at the plan's start state. The messages are the same. Malformed lines, vectors of the wrong length, non-finite numbers and unknown keys get
//! an error reply on that line and change nothing; the connection and the server keep running.
//! See [`server`] for the transport and [`mod@bench`] for the throughput and ordering benchmark.
#![warn(missing_docs)]

pub mod affinity;
pub mod bench;
pub mod controller;
pub mod protocol;
pub mod server;

pub use controller::{ControllerState, ServedController};
pub use protocol::Session;
pub use server::{serve_stdio, Server};

/// What can go wrong when setting up a server.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServeError {
    /// The controller's matrices do not fit together.
    #[error("controller matrix {matrix} is {rows} x {cols}, expected {expected}")]
    Shape {
        /// `A_K`, `B_K`, `C_K` or `D_K`.
        matrix: &'static str,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
        /// What it should be.
        expected: String,
    },
    /// A controller matrix holds a non-finite value.
    #[error("controller matrix {matrix} has a non-finite entry at ({row}, {col})")]
    NonFinite {
        /// `A_K`, `B_K`, `C_K` or `D_K`.
        matrix: &'static str,
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// The listen address is not a loopback address.
    #[error("refusing to listen on {addr}: only loopback addresses (127.0.0.1, ::1) are served; the protocol has no authentication")]
    NotLoopback {
        /// The address given.
        addr: String,
    },
    /// Socket or stream I/O.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A benchmark reply disagreed with the local run of the same controller.
    #[error("benchmark client {client}, step {step}: {message}")]
    Mismatch {
        /// Client index.
        client: usize,
        /// Step index.
        step: u64,
        /// What differed.
        message: String,
    },
}
