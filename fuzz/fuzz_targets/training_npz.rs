//! `.npz` training datasets (`training_dataset.npz`): a typed error or a dataset.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = sightline_fuzz::file("training.npz", data);
    let _ = sightline_vision::PerceptionDataset::load_npz(&p);
});
