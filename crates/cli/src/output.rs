//! The one print-or-JSON path of every subcommand.

use serde::Serialize;

/// Prints `value` as pretty JSON when `json` is set, else the human-readable `text` of it.
pub fn emit<T: Serialize + ?Sized>(json: bool, value: &T, text: impl FnOnce(&T) -> String) {
    if json {
        println!("{}", to_json(value));
    } else {
        print!("{}", text(value));
    }
}

/// `value` as pretty JSON (every report type serialises: plain data, string keys).
pub fn to_json<T: Serialize + ?Sized>(value: &T) -> String {
    serde_json::to_string_pretty(value).expect("reports serialise to JSON")
}
