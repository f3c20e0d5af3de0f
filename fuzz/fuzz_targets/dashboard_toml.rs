//! `reproduce dashboard` configs: a typed error or a config that validates.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = sightline_sim::dashboard::DashboardConfig::from_toml_str(text);
    }
});
