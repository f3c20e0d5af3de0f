//! Exit codes of the `sightline` binary (documented in the README).

/// Success.
pub const OK: i32 = 0;
/// An unexpected failure: an output file could not be written, an internal error.
pub const FAILURE: i32 = 1;
/// Bad input: unreadable or invalid config, bad arguments, invalid values.
pub const BAD_INPUT: i32 = 2;
/// The specification is infeasible (no controller meets it); the diagnosis says what to change.
pub const INFEASIBLE: i32 = 3;
/// The solver did not reach the requested accuracy (iteration/time limit, numerical trouble,
/// or the post-solve verification failed).
pub const NOT_SOLVED: i32 = 4;
/// `certify`: the robustness condition of Theorem 4.1 does not hold.
pub const NOT_CERTIFIED: i32 = 5;
/// `audit`: a sequence inside the assumptions broke a certified bound (a bug in the
/// certificate).
pub const VIOLATION: i32 = 6;

use sightline_front::{ErrorKind, Verdict};

/// The exit code of an error, by its kind.
pub fn of_error(kind: ErrorKind) -> i32 {
    match kind {
        ErrorKind::BadInput => BAD_INPUT,
        ErrorKind::Infeasible => INFEASIBLE,
        ErrorKind::NotSolved => NOT_SOLVED,
        ErrorKind::NotCertified => NOT_CERTIFIED,
        _ => FAILURE,
    }
}

/// The exit code of a completed run.
pub fn of_verdict(verdict: Verdict) -> i32 {
    match verdict {
        Verdict::Ok => OK,
        Verdict::Infeasible => INFEASIBLE,
        Verdict::NotSolved => NOT_SOLVED,
        Verdict::NotCertified => NOT_CERTIFIED,
        Verdict::Violation => VIOLATION,
        _ => FAILURE,
    }
}
