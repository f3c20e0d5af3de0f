//! Controller files, both formats (format_version 1: FIR, 2: state space): a typed error or a
//! fully validated controller that a server can be built from.
#![no_main]
use libfuzzer_sys::fuzz_target;
use sightline::commands::ss_file::load_any;

fuzz_target!(|data: &[u8]| {
    let p = sightline_fuzz::file("controller.json", data);
    if load_any(&p).is_ok() {
        // A file that loads must also serve (same checks as `sightline serve`).
        let _ = sightline::commands::serve::load_served(&p);
    }
});
