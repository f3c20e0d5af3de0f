//! `design`'s SYSTEM.toml: a typed error (the data file is missing, so a SYSTEM.toml that
//! parses and validates ends there, before any solve).
#![no_main]
use libfuzzer_sys::fuzz_target;
use sightline::commands::design::{run, DesignArgs};

fuzz_target!(|data: &[u8]| {
    let dir = sightline_fuzz::scratch();
    let system = sightline_fuzz::file("SYSTEM.toml", data);
    let args = DesignArgs {
        system,
        data: dir.join("no-such-TRAIN.npz"),
        samples: None,
        reference: None,
        delta_ref: Some(0.1),
        r_ref: Some(0.1),
        radius: None,
        objective: None,
        horizon: None,
        out: dir.join("design-out"),
        force: true,
        command_line: vec![],
    };
    assert!(run(&args).is_err(), "no TRAIN.npz: the run cannot succeed");
});
