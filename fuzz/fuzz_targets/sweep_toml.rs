//! Sweep files: a typed error or a plan whose every cell config is built and validated
//! (`SweepPlan::load`, with the base config next to it).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = sightline_fuzz::file("sweep.toml", data);
    let _ = sightline_sim::sweep::SweepPlan::load(&p);
});
