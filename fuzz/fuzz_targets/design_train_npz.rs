//! `design`'s TRAIN.npz, with the shipped SYSTEM.toml: a typed error (SAMPLES.npz is missing,
//! so a TRAIN.npz that parses and validates ends there, before any solve).
#![no_main]
use libfuzzer_sys::fuzz_target;
use sightline::commands::design::{run, DesignArgs};

const SYSTEM: &str = include_str!("../../examples/design/SYSTEM.toml");

fuzz_target!(|data: &[u8]| {
    let dir = sightline_fuzz::scratch();
    let system = sightline_fuzz::file("SYSTEM-shipped.toml", SYSTEM.as_bytes());
    let train = sightline_fuzz::file("TRAIN.npz", data);
    let args = DesignArgs {
        system,
        data: train,
        samples: Some(dir.join("no-such-SAMPLES.npz")),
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
    assert!(
        run(&args).is_err(),
        "no SAMPLES.npz: the run cannot succeed"
    );
});
