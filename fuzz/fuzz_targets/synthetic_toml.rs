//! `reproduce synthetic` configs: a typed error or a config that validates.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(cfg) = sightline_sim::SyntheticConfig::from_toml_str(text) {
            assert!(cfg.validate().is_ok(), "a parsed config must validate");
        }
    }
});
