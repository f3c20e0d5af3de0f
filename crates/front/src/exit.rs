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
