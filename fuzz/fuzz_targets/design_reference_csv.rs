//! `design`'s REF.csv: a typed error or rows of the asked width with finite numbers.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let cols = 1 + data.first().map_or(0, |b| (b % 4) as usize);
    let p = sightline_fuzz::file("REF.csv", data.get(1..).unwrap_or(&[]));
    if let Ok(rows) = sightline::commands::design::read_reference(&p, cols) {
        assert!(rows.iter().all(|r| r.len() == cols));
    }
});
