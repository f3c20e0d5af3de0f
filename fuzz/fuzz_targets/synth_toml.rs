//! `sightline synth` configs: a typed error or a validated config.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = sightline::config::Config::from_toml(text, "fuzz.toml");
    }
});
